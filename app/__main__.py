"""``python -m fiedler.app``: start the desktop viewer (same as ``fiedler-viewer``)."""

import sys

from fiedler.app.viewer import main

sys.exit(main())
