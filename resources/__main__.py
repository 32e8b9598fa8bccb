"""``python -m fiedler.resources``: regenerate the bundled sample mesh."""

from fiedler.resources import write_sample_mesh

print(f"wrote {write_sample_mesh()}")
