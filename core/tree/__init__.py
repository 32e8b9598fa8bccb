"""The Fiedler tree (paper section 3): the tree and its labels, the level-by-level build,
the exact cut, the Fiedler solves, the helper process and the tree file."""
