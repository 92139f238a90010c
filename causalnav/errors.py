"""Errors caused by the user's input: the command line reports each as one line, without a traceback.

Importable from every layer (it imports nothing of causalnav). Each layer raises the most
specific class it has (``ConfigError`` for configs, ``DatasetError`` for data files,
``RenderingUnavailable`` for OpenGL); :class:`UserError` is for everything else a user
can fix, such as a bad flag.
"""

from __future__ import annotations


class UserError(Exception):
    """An error caused by the user's input, reported without a traceback."""
