"""Mesh files: one parser per format, writers, validation and repair, atomic writes."""
