#!/usr/bin/env bash
# Install everything (system libraries and .venv) and start the viewer on the
# bundled sample mesh (or on the mesh given as argument).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
  echo "viewer.sh: no display found (DISPLAY is not set); run it from a desktop session." >&2
  echo "viewer.sh: meanwhile, the command line works without one:" >&2
  .venv/bin/fiedler build "$(.venv/bin/python -c 'from fiedler.resources import sample_mesh_path; print(sample_mesh_path())')" \
    --levels 10 -o /tmp/fiedler-sample.npz && .venv/bin/fiedler info /tmp/fiedler-sample.npz
  exit 1
fi
exec .venv/bin/fiedler-viewer "$@"
