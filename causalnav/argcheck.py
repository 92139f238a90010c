"""Command-line values checked before any work: output paths, seeds, budgets and ``--delta``, each error naming the flag."""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path

from causalnav.errors import UserError

# Plain ASCII decimals only: Python's float() also takes "0_05" and full-width digits.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def _probe_writable(folder: Path, flag: str, value: str) -> None:
    """Create and remove a temporary file in ``folder``: the only test that holds for every user and file system."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".causalnav-probe-")
    except OSError as exc:
        raise UserError(f"{flag} {value}: cannot write in {folder} ({exc.strerror or exc}); choose a folder you can write to") from None
    os.close(fd)
    os.unlink(tmp)


def _existing_ancestor(p: Path, flag: str, value: str) -> Path:
    """The nearest existing folder at or above ``p`` (which ``mkdir(parents=True)`` would build under)."""
    a = p
    while not a.exists():
        if a.parent == a:
            break
        a = a.parent
    if not a.is_dir():
        raise UserError(f"{flag} {value} lies under {a}, which is a file, not a folder; choose another path")
    return a


def _nonempty(value: str | os.PathLike, flag: str) -> Path:
    text = os.fspath(value)
    if not text.strip():
        raise UserError(f"{flag} is empty; give a path")
    if "\x00" in text:
        raise UserError(f"{flag} contains a NUL character; give a plain path")
    return Path(text)


def out_file(value: str | os.PathLike | None, flag: str = "--out", example: str = "demo.csv") -> Path | None:
    """A file the command will write: not empty, not a folder, in a folder that exists or can be made and is writable."""
    if value is None:
        return None
    p = _nonempty(value, flag)
    if p.is_dir():
        raise UserError(f"{flag} {value} is a folder; give a file name, such as {p / example}")
    if str(value).endswith(("/", os.sep)):
        raise UserError(f"{flag} {value} ends with a path separator; give a file name, such as {p / example}")
    _probe_writable(_existing_ancestor(p.parent if str(p.parent) else Path("."), flag, str(value)), flag, str(value))
    return p


def report_file(value: str | os.PathLike | None, *, inputs: Sequence[str | os.PathLike] = (), key: str, flag: str = "--out",
                example: str = "report.json") -> Path | None:
    """A JSON report the command will write (:func:`out_file`), which replaces nothing but an earlier report.

    Args:
        inputs: files the command reads (a dataset): the report may not be one of them.
        key: a top-level key every report of this command has; an existing file without it is not one.

    Raises:
        UserError: ``value`` is one of ``inputs``, or an existing file that is not such a report.
    """
    p = out_file(value, flag, example)
    if p is None or not p.exists():
        return p
    for given in inputs:
        if Path(given).exists() and p.resolve() == Path(given).resolve():
            raise UserError(f"{flag} {value} is the dataset this command reads; give another file for the report, such as {example}")
    try:
        earlier = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        earlier = None
    if not (isinstance(earlier, dict) and key in earlier):
        raise UserError(f"{flag} {value} exists and is not a report of this command, so it is not replaced; give a new file name "
                        f"(an earlier report is replaced), or move that file away")
    return p


def out_dir(value: str | os.PathLike | None, flag: str = "--out") -> Path | None:
    """A folder the command will write into (made if needed): not empty, not a file, writable."""
    if value is None:
        return None
    p = _nonempty(value, flag)
    if p.exists() and not p.is_dir():
        raise UserError(f"{flag} {value} is a file; the output must be a folder (rerunning with the same folder resumes)")
    _probe_writable(_existing_ancestor(p, flag, str(value)), flag, str(value))
    return p


def new_dataset_file(value: str | os.PathLike | None, flag: str = "--out") -> Path | None:
    """A CSV dataset the command will create (``.csv``, or ``.csv.gz`` compressed): absent, in a writable place."""
    p = out_file(value, flag)
    if p is None:
        return None
    if not p.name.lower().endswith((".csv", ".csv.gz")):
        raise UserError(f"{flag} {value}: a dataset is written as CSV; give a name ending in .csv, or .csv.gz for a "
                        "gzip-compressed one (or --format minari for a Minari dataset)")
    if p.exists():
        raise UserError(f"{flag} {value} exists; a dataset is never overwritten: remove it or choose another path")
    return p


def new_dir(value: str | os.PathLike | None, flag: str = "--out") -> Path | None:
    """A folder the command will create whole (a Minari dataset): absent or empty, in a writable place."""
    if value is not None and Path(value).exists() and not Path(value).is_dir():
        raise UserError(f"{flag} {value} is a file; a Minari dataset is a folder: give a new folder's path")
    p = out_dir(value, flag)
    if p is not None and p.is_dir() and any(p.iterdir()):
        raise UserError(f"{flag} {value} exists and is not empty; a dataset is never overwritten: remove it or choose another path")
    return p


def seed(value: int | None, flag: str = "--seed") -> int | None:
    if value is not None and value < 0:
        raise UserError(f"{flag} must be a whole number >= 0 (numpy seeds are non-negative), got {value}")
    return value


def positive(value: int | None, flag: str, cap: int | None = None) -> int | None:
    if value is None:
        return None
    if value < 1:
        raise UserError(f"{flag} must be a positive whole number, got {value}")
    if cap is not None and value > cap:
        raise UserError(f"{flag} = {value} is over the cap {cap}")
    return value


def delta(text: str | None, flag: str = "--delta") -> float | None | str:
    """``--delta``: a probability in (0, 1), or ``none`` for plug-in bounds; ``None`` when not given.

    Returns:
        the float, the string ``"none"``, or ``None``.
    """
    if text is None:
        return None
    if text.strip().lower() in ("none", "plug-in", "plugin"):
        return "none"
    if not _NUMBER.fullmatch(text.strip()):
        raise UserError(f"{flag} {text!r} is not a number; give a failure probability in (0, 1) such as 0.05, or 'none' for plug-in bounds")
    v = float(text)
    if not (math.isfinite(v) and 0.0 < v < 1.0):
        raise UserError(f"{flag} {text} must lie strictly between 0 and 1 (the bounds hold with probability >= 1 - delta), or be 'none' for plug-in bounds")
    return v
