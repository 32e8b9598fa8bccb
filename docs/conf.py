"""Sphinx configuration of the API reference (``sphinx-build -W docs docs/_build/html``)."""

from __future__ import annotations

import fiedler

project = "Fiedler Tree Studio"
author = "The Fiedler Tree Studio developers"
copyright = "2026, " + author
release = version = fiedler.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode"]
# numpydoc-style docstrings (Parameters / Returns / Raises sections)
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_type_aliases = {"Signal": "fiedler.api.Signal", "SignalWhere": "fiedler.api.SignalWhere",
                        "AdaptiveBy": "fiedler.api.AdaptiveBy", "QuadricPoint": "fiedler.api.QuadricPoint",
                        "PatchLocation": "fiedler.mesh.PatchLocation", "MeshKind": "fiedler.mesh.MeshKind"}
autodoc_default_options = {"members": True, "show-inheritance": True}
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path: list[str] = []
