"""Multiscale analysis on the tree (paper section 5): Haar wavelets, quadric-error and
feature-sensitive meshes, and the paper's noise model."""
