"""Errors caused by the user's input: the command line reports each as one line, without a traceback.

Importable from every layer (it imports nothing of causalnav). Each layer raises the most
specific class it has (``ConfigError`` for configs, ``DatasetError`` for data files,
``RenderingUnavailable`` for OpenGL); :class:`UserError` is for everything else a user
can fix, such as a bad flag.
"""

from __future__ import annotations


class UserError(Exception):
    """An error caused by the user's input, reported without a traceback."""


class InputWarning(UserWarning):
    """Input that is read as given but looks like a mistake (a file of cells read as metres, say).

    The command line prints it as one line, ``causalnav <command>: warning: ...``; from Python it is
    an ordinary warning, which ``warnings.simplefilter("error", InputWarning)`` turns into an error.
    """
