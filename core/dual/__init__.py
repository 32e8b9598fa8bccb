"""Meshes from the tree (paper section 4): the patch complex, its dual triangulation,
clean-up, repair and vertex embedding."""
