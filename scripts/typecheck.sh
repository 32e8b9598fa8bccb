#!/usr/bin/env bash
# Type-check the public package (app/_root = fiedler) and examples/ with mypy.
# The package's folders are mapped (pyproject's package-dir) rather than laid out as
# fiedler/..., so mypy is given that layout as links in a temporary folder.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=${PYTHON:-$ROOT/.venv/bin/python}
TREE=$(mktemp -d)
trap 'rm -rf "$TREE"' EXIT
mkdir "$TREE/fiedler"
for f in app/_root/*.py app/_root/py.typed; do ln -s "$ROOT/$f" "$TREE/fiedler/"; done
for pair in core:core app:app widgets:widgets resources:resources; do
  ln -s "$ROOT/${pair%%:*}" "$TREE/fiedler/${pair##*:}"
done
cd "$TREE"
# the public modules are checked; the rest of the package is followed only for the types it gives them
"$PY" -m mypy --config-file "$ROOT/pyproject.toml" -p fiedler.api -p fiedler.mesh -m fiedler
cd "$ROOT"
MYPYPATH="$TREE" "$PY" -m mypy --config-file pyproject.toml examples
