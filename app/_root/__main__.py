"""``python -m fiedler``: the ``fiedler`` command line."""

import sys

from fiedler.app.cli import main

sys.exit(main())
