"""``python -m causalnav``: the command line."""

from causalnav.cli import entry

entry()
