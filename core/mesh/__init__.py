"""Geometry and topology of triangle meshes: primitives, operators, quality, test shapes."""
