"""The demonstrator dataset file: context-free ``(s, a, s', r)`` records as CSV, validated on load.

A user can write this file from their own robot's logs. Format (UTF-8 CSV, a header
line, ``#`` starts a comment line)::

    x,y,action,next_x,next_y,reward[,episode][,t]

- ``x, y``: the cell ``[x, y]`` the record starts in (whole numbers, a free cell of the arena);
- ``action``: the paper's numbering, 1 up, 2 right, 3 down, 4 left;
- ``next_x, next_y``: the cell after the move;
- ``reward``: a finite number;
- ``episode``, ``t`` (optional): the demonstrator episode and step, kept for reference.

There is deliberately no context column: the learner never sees the context. A file
with a column that is not listed above is rejected, so a context column cannot slip in.
Loading is all-or-nothing: any bad row raises :class:`DatasetError` naming the row
(counting the header as line 1) and the field, and returns nothing.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from causalnav.atomicio import atomic_write_text
from causalnav.tabular.arena import Arena
from causalnav.tabular.demonstrator import Transitions

REQUIRED = ("x", "y", "action", "next_x", "next_y", "reward")
OPTIONAL = ("episode", "t")


class DatasetError(ValueError):
    """A dataset file that cannot be read as context-free demonstrator records."""


def _int_field(value: str, line: int, name: str) -> int:
    try:
        f = float(value)
    except ValueError:
        raise DatasetError(f"line {line}: field {name!r} is {value!r}, not a whole number") from None
    if not math.isfinite(f) or f != int(f):
        raise DatasetError(f"line {line}: field {name!r} is {value!r}, not a whole number")
    return int(f)


def load_dataset(path: str | Path, arena: Arena, *, reward_values: np.ndarray | None = None) -> Transitions:
    """Read and validate a dataset file against an arena.

    Args:
        path: the CSV file.
        arena: the arena whose cells the records refer to.
        reward_values: if given, every reward must be one of these.

    Raises:
        DatasetError: a missing file, an empty file, a wrong header, a malformed, NaN or
            out-of-range field, or a cell that is a wall or outside the arena.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"dataset file {path} does not exist")
    text = path.read_text(encoding="utf-8")
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise DatasetError(f"{path}: the file is empty; expected a header {','.join(REQUIRED)} and one record per line")
    header_line, header_text = lines[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    missing = [c for c in REQUIRED if c not in header]
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
    if unknown:
        raise DatasetError(f"{path}: unknown column {unknown[0]!r} on line {header_line}; columns are {', '.join(REQUIRED)} and optionally {', '.join(OPTIONAL)} (no context column: the learner must not see it)")
    if missing:
        raise DatasetError(f"{path}: the header on line {header_line} lacks column(s) {', '.join(missing)}; expected {','.join(REQUIRED)}")
    if len(set(header)) != len(header):
        raise DatasetError(f"{path}: the header on line {header_line} repeats a column")
    if len(lines) == 1:
        raise DatasetError(f"{path}: the file has a header but no records")
    col = {c: header.index(c) for c in header}
    n = len(lines) - 1
    state = np.empty(n, dtype=int)
    action = np.empty(n, dtype=int)
    next_state = np.empty(n, dtype=int)
    reward = np.empty(n)
    episode = np.full(n, -1, dtype=int)
    values = None if reward_values is None else np.asarray(reward_values, dtype=float)
    for k, (line, row_text) in enumerate(lines[1:]):
        row = [f.strip() for f in next(csv.reader(io.StringIO(row_text)))]
        if len(row) != len(header):
            raise DatasetError(f"{path}: line {line} has {len(row)} fields but the header has {len(header)}")
        get = lambda name: row[col[name]]  # noqa: E731
        x, y = _int_field(get("x"), line, "x"), _int_field(get("y"), line, "y")
        nx, ny = _int_field(get("next_x"), line, "next_x"), _int_field(get("next_y"), line, "next_y")
        a = _int_field(get("action"), line, "action")
        if not 1 <= a <= 4:
            raise DatasetError(f"{path}: line {line}: field 'action' is {a}; actions are 1 up, 2 right, 3 down, 4 left")
        try:
            r = float(get("reward"))
        except ValueError:
            raise DatasetError(f"{path}: line {line}: field 'reward' is {get('reward')!r}, not a number") from None
        if not math.isfinite(r):
            raise DatasetError(f"{path}: line {line}: field 'reward' is {get('reward')!r}; rewards must be finite")
        if values is not None and not np.isclose(values, r).any():
            raise DatasetError(f"{path}: line {line}: reward {r} is not in the reward alphabet {values.tolist()}")
        for fx, fy, what in ((x, y, "x, y"), (nx, ny, "next_x, next_y")):
            if not arena.is_free((fx, fy)):
                raise DatasetError(f"{path}: line {line}: fields {what} = [{fx}, {fy}] is not a free cell of the {arena.width}x{arena.height} arena")
        state[k] = arena.state_index((x, y))
        next_state[k] = arena.state_index((nx, ny))
        action[k] = a - 1
        reward[k] = r
        if "episode" in col:
            episode[k] = _int_field(get("episode"), line, "episode")
    return Transitions(state=state, action=action, next_state=next_state, reward=reward, episode=episode)


def write_dataset(path: str | Path, records: Transitions, arena: Arena) -> Path:
    """Write records atomically in the format above (with the ``episode`` column)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(REQUIRED + ("episode",))
    for s, a, s2, r, e in zip(records.state, records.action, records.next_state, records.reward, records.episode):
        (x, y), (nx, ny) = arena.cell_of(s), arena.cell_of(s2)
        w.writerow([x, y, int(a) + 1, nx, ny, repr(float(r)), int(e)])
    return atomic_write_text(path, buf.getvalue())
