"""Reusable Qt and pyvista widgets of Fiedler Tree Studio."""
