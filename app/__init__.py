"""The Fiedler Tree Studio desktop application and command line."""
