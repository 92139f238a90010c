"""The error a user's input causes: the command line reports it as one line, without a traceback."""

from __future__ import annotations


class UserError(Exception):
    """An error caused by the user's input, reported without a traceback."""
