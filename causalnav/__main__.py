"""``python -m causalnav``: the command line."""

import sys

from causalnav.cli import main

sys.exit(main())
