"""The demonstrator dataset file: context-free ``(s, a, s', r)`` records as CSV, validated on load.

A user can write this file from their own robot's logs. Format (UTF-8 CSV, optionally
with a byte-order mark, LF or CRLF line ends, or gzip-compressed; a header line; a line
starting with ``#`` is a comment, in any encoding)::

    x,y,action,next_x,next_y,reward[,episode][,t][,terminated][,truncated]

- ``x, y``: the cell ``[x, y]`` the record starts in (whole numbers, a free cell of the arena; with
  ``cell_size`` given, positions in metres instead, lifted to the cell ``round(position / cell_size)``);
- ``action``: the paper's numbering, 1 up, 2 right, 3 down, 4 left;
- ``next_x, next_y``: the cell after the move;
- ``reward``: a finite number of the config's reward alphabet (step reward, goal payouts, 0);
- ``episode``, ``t`` (optional): the demonstrator episode (-1: an independent sample) and
  step (a whole number >= 0), kept for reference;
- ``terminated``, ``truncated`` (optional, ``0``/``1`` or ``true``/``false``): as in Gymnasium
  and Minari, the record's next cell is terminal (a goal or another absorbing state), or
  the episode was cut after it by a time limit.

Numbers are plain ASCII decimals (``-1``, ``0.5``, ``1e-3``); Python's looser spellings
(``0_2``, full-width digits) are rejected rather than silently read as something else.

There is deliberately no context column: the learner never sees the context. A file
with a column that is not listed above is rejected, so a context column cannot slip in.

Checks against the config (:func:`validate_records`, shared with the Minari loader):
every reward lies in the alphabet; no record starts in a terminal state (the config's
goals and ``scenario.terminal`` cells, and every cell a record marks ``terminated``); a
record entering a config-terminal cell does not say ``terminated = 0``; every transition
lies inside the declared support (:mod:`causalnav.tabular.support`). Loading is
all-or-nothing: any bad row raises :class:`DatasetError` naming the file, the line
(counting every physical line, the header included, from 1) and the field, and returns nothing.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
import warnings
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from causalnav.atomicio import atomic_write_bytes, atomic_write_text
from causalnav.errors import InputWarning
from causalnav.tabular.arena import N_ACTIONS, Arena, cells_of
from causalnav.tabular.demonstrator import Transitions
from causalnav.tabular.support import SupportError, check_support, terminal_states

REQUIRED = ("x", "y", "action", "next_x", "next_y", "reward")
OPTIONAL = ("episode", "t", "terminated", "truncated")

#: A record is a handful of short numbers; a longer line is not a record (and would make csv fail).
MAX_LINE_CHARS = 1000
#: Decompressed size limit of a gzipped dataset.
MAX_GZIP_BYTES = 2 * 1024**3

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}
_TRUE, _FALSE = {"1", "true"}, {"0", "false"}
_WHOLE = re.compile(r"[ \t]*[+-]?[0-9]+[ \t]*")
# A line of a joined column that is not one whole number written as such ("2", not "2.0").
_NOT_WHOLE_LINE = re.compile(r"^(?![ \t]*[+-]?[0-9]+[ \t]*$)", re.M)
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
# A line of a joined column that is not one plain number (surrounded by blanks at most).
_NOT_A_NUMBER_LINE = re.compile(r"^(?![ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*$)", re.M)


class DatasetError(ValueError):
    """A dataset that cannot be read as context-free demonstrator records of the config's world."""


def _int_field(value: str, where: str, name: str) -> int:
    if not _NUMBER.fullmatch(value):
        raise DatasetError(f"{where}: field {name!r} is {value!r}, not a whole number")
    f = float(value)
    if not math.isfinite(f) or f != int(f):
        raise DatasetError(f"{where}: field {name!r} is {value!r}, not a whole number")
    return int(f)


POSITION_FIELDS = ("x", "y", "next_x", "next_y")


def _position_field(value: str, where: str, name: str, cell_size: float | None) -> int:
    """The cell of a position field: the whole number itself, or with ``cell_size`` the metres' cell ``round(value / cell_size)``."""
    if cell_size is None:
        if _NUMBER.fullmatch(value) and math.isfinite(float(value)) and float(value) != int(float(value)):
            raise DatasetError(f"{where}: field {name!r} is {value!r}, not a whole number (cells are whole numbers; "
                               "if your log holds positions in metres, give the metres per cell: causalnav bounds ... --cell-size M)")
        return _int_field(value, where, name)
    if not _NUMBER.fullmatch(value) or not math.isfinite(float(value)):
        raise DatasetError(f"{where}: field {name!r} is {value!r}, not a position in metres")
    return int(cells_of(float(value), cell_size))


def _reward_field(value: str, where: str) -> float:
    if value.lower() in _NON_FINITE:
        raise DatasetError(f"{where}: field 'reward' is {value!r}; rewards must be finite")
    if not _NUMBER.fullmatch(value):
        raise DatasetError(f"{where}: field 'reward' is {value!r}, not a number")
    r = float(value)
    if not math.isfinite(r):
        raise DatasetError(f"{where}: field 'reward' is {value!r}; rewards must be finite")
    return r


def _bool_field(value: str, where: str, name: str) -> bool:
    v = value.lower()
    if v in _TRUE:
        return True
    if v in _FALSE:
        return False
    raise DatasetError(f"{where}: field {name!r} is {value!r}; write 0 or 1 (or false / true)")


def _read_bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as fh:
                data = fh.read(MAX_GZIP_BYTES + 1)
        except (OSError, EOFError, zlib.error) as exc:
            raise DatasetError(f"{path}: looks gzip-compressed but cannot be decompressed ({exc}); is the file complete?") from None
        if len(data) > MAX_GZIP_BYTES:
            raise DatasetError(f"{path}: decompresses to more than {MAX_GZIP_BYTES} bytes; split the dataset")
    return data


def _data_lines(path: Path) -> list[tuple[int, str]]:
    """``(line number, text)`` of every non-blank, non-comment line, decoded as UTF-8."""
    data = _read_bytes(path)
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise DatasetError(f"{path}: the file is UTF-16 or UTF-32; save it as UTF-8 (CSV UTF-8 in a spreadsheet's save dialog)")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a UTF-8 byte-order mark, as spreadsheets write
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None and "\x00" not in text:
        # The common case, at C speed; the same line breaks as bytes.splitlines (\n, \r\n, \r).
        out = [(i + 1, ln) for i, ln in enumerate(_LINE_BREAK.split(text)) if ln.strip() and not ln.lstrip().startswith("#")]
        if not out or max(len(ln) for _, ln in out) <= MAX_LINE_CHARS:
            return out
    out = []
    for i, raw in enumerate(data.splitlines()):
        stripped = raw.strip()
        if not stripped or stripped.startswith(b"#"):
            continue  # a comment may be in any encoding: it is never read
        where = f"{path}: line {i + 1}"
        if b"\x00" in raw:
            raise DatasetError(f"{where} contains NUL bytes: the file is binary, or UTF-16 without a byte-order mark; save it as UTF-8 CSV")
        try:
            line = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DatasetError(f"{where}: byte 0x{raw[exc.start]:02x} is not UTF-8; save the file as UTF-8") from None
        if len(line) > MAX_LINE_CHARS:
            raise DatasetError(f"{where} is {len(line)} characters long; a record is a few short numbers (limit {MAX_LINE_CHARS})")
        out.append((i + 1, line))
    return out


def _fields(text: str, where: str) -> list[str]:
    try:
        return [f.strip() for f in next(csv.reader([text]))]
    except (csv.Error, StopIteration) as exc:
        raise DatasetError(f"{where}: not a CSV line ({exc})") from None


def _check_declaration_shapes(arena: Arena, terminal: np.ndarray | None, support: np.ndarray | None) -> None:
    """The config's declarations must fit the arena (a caller's mistake, named before any record is read).

    Raises:
        ValueError: ``terminal`` is not (S,) or ``support`` neither (S, S) nor (S, A, S).
    """
    S = arena.n_states
    if terminal is not None and np.shape(terminal) != (S,):
        raise ValueError(f"terminal has shape {np.shape(terminal)}, but the arena has {S} states: give one flag per state, shape ({S},)")
    if support is not None and np.shape(support) not in ((S, S), (S, N_ACTIONS, S)):
        raise ValueError(f"support has shape {np.shape(support)}, but the arena has {S} states and {N_ACTIONS} actions: give "
                         f"shape ({S}, {S}) or ({S}, {N_ACTIONS}, {S}) (causalnav.tabular.support.support_mask builds it)")


def load_dataset(
    path: str | Path,
    arena: Arena,
    *,
    reward_values: np.ndarray | None = None,
    terminal: np.ndarray | None = None,
    support: np.ndarray | None = None,
    support_radius: np.ndarray | int | None = None,
    ignore_columns: Sequence[str] = (),
    cell_size: float | None = None,
) -> Transitions:
    """Read and validate a dataset file against an arena (and, when given, the config's declarations).

    Args:
        path: the CSV file (plain or gzipped).
        arena: the arena whose cells the records refer to.
        reward_values: the reward alphabet, shape (R,); every reward must be one of these.
        terminal: the config's terminal states (goals, ``scenario.terminal``), shape (S,) bool.
        support: the declared transition support, shape (S, S) or (S, A, S) bool
            (:func:`causalnav.tabular.support.support_mask`).
        support_radius: the radius ``support`` was built from, for the error message.
        ignore_columns: columns of the file that are not read at all (a log's timestamp, an index column),
            named as in the header; each must be in the header and none may be a record's own column.
        cell_size: if given, ``x, y, next_x, next_y`` are positions in metres, lifted to the cell
            ``round(position / cell_size)`` as the simulator's discretiser lifts them (cell ``[i, j]``
            is centred on ``(i, j) * cell_size``); by default they are cells (whole numbers).

    Returns:
        The records; ``terminated`` is filled from the column, or else from ``terminal``
        (the next state is terminal); ``truncated`` from its column, else ``None``.

    Raises:
        DatasetError: a missing, unreadable or non-UTF-8 file, an empty file, a wrong header,
            a malformed, NaN or out-of-range field, a cell that is a wall or outside the
            arena, or a record that breaks one of the checks of :func:`validate_records`.
    """
    _check_declaration_shapes(arena, terminal, support)
    path = Path(path)
    if path.is_dir():
        raise DatasetError(f"{path} is a directory, not a dataset file (a Minari dataset folder has data/metadata.json)")
    if not path.is_file():
        raise DatasetError(f"dataset file {path} does not exist")
    lines = _data_lines(path)
    if not lines:
        raise DatasetError(f"{path}: the file is empty; expected a header {','.join(REQUIRED)} and one record per line")
    header_line, header_text = lines[0]
    # Column names are matched without regard to case ("X" is x); a context column stays refused whatever its case.
    header = [name.lower() for name in _fields(header_text, f"{path}: line {header_line}")]
    ignored = {name.strip().lower() for name in ignore_columns}
    own = sorted(ignored & set(REQUIRED + OPTIONAL))
    if own:
        raise DatasetError(f"{path}: column {own[0]!r} cannot be ignored: it is one of the record's own columns "
                           f"({', '.join(REQUIRED)}, optionally {', '.join(OPTIONAL)})")
    absent = sorted(ignored - set(header))
    if absent:
        what = f"no column {absent[0]!r}" if len(absent) == 1 else f"no columns {', '.join(map(repr, absent))}"
        raise DatasetError(f"{path}: the header on line {header_line} has {what} to ignore; it has {', '.join(map(repr, header))}")
    missing = [c for c in REQUIRED if c not in header]
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL and c not in ignored]
    if unknown:
        named = [c for c in unknown if c]
        parts = [] if not named else [
            (f"unknown column {named[0]!r}" if len(named) == 1 else f"unknown columns {', '.join(map(repr, named))}")
            + f" on line {header_line} (the first line must be the header)"]
        if "" in unknown:
            parts.append(f"an empty column name on line {header_line} (a trailing comma, or an index column written by pandas: "
                         "remove it, e.g. with pandas' to_csv(index=False), or leave it unread: causalnav bounds ... --ignore-columns '', "
                         "ignore_columns=[''] from Python)")
        what = "; ".join(parts)
        if len(header) == 1 and (";" in header[0] or "\t" in header[0]):
            what += "; the header is one field: the file's separator is not a comma (write it with commas)"
        raise DatasetError(
            f"{path}: {what}; columns are {', '.join(REQUIRED)} and optionally {', '.join(OPTIONAL)} (no context column: the "
            "learner must not see it); a column of your log that is no part of a record (a timestamp) can be left unread with "
            "ignore_columns (causalnav bounds --ignore-columns NAME,...)"
        )
    if missing:
        raise DatasetError(f"{path}: the header on line {header_line} lacks column(s) {', '.join(missing)}; expected {','.join(REQUIRED)}")
    if len(set(header)) != len(header):
        twice = sorted({c for c in header if header.count(c) > 1})
        raise DatasetError(f"{path}: the header on line {header_line} repeats column(s) {', '.join(map(repr, twice))} "
                           "(names are read without regard to case)")
    if len(lines) == 1:
        raise DatasetError(f"{path}: the file has a header but no records")
    line_of = np.array([ln for ln, _ in lines[1:]])
    if cell_size is not None and not (math.isfinite(cell_size) and cell_size > 0):
        raise DatasetError(f"cell_size must be a positive number of metres, got {cell_size}")
    parsed = _parse_fast_in_chunks(header, [t for _, t in lines[1:]], arena, cell_size)
    if parsed is None:
        # Something is off: the row-by-row reader finds the first bad field and names it.
        parsed = _parse_slow(path, header, lines[1:], arena, cell_size)
    state, action, next_state, reward, episode, terminated, truncated, written_as_cells = parsed
    if written_as_cells and cell_size != 1.0:
        _warn_cells_read_as_metres(path, arena, cell_size)
    if terminated is None and terminal is not None:
        terminated = np.asarray(terminal, dtype=bool)[next_state]
    recs = Transitions(state=state, action=action, next_state=next_state, reward=reward, episode=episode, terminated=terminated, truncated=truncated)
    validate_records(
        recs, arena, reward_values=reward_values, terminal=terminal, support=support, support_radius=support_radius,
        where=lambda i: f"{path}: line {line_of[i]}", terminated_given="terminated" in header,
    )
    return recs


def _parse_slow(path: Path, header: list[str], lines: list[tuple[int, str]], arena: Arena, cell_size: float | None = None):
    """Row by row, raising :class:`DatasetError` at the first bad field (naming the line and the field).

    Returns the columns as :func:`_parse_fast` does, and whether the positions are :func:`_written_as_cells`.
    """
    col = {c: header.index(c) for c in header}
    n = len(lines)
    state = np.empty(n, dtype=int)
    action = np.empty(n, dtype=int)
    next_state = np.empty(n, dtype=int)
    reward = np.empty(n)
    episode = np.full(n, -1, dtype=int)
    terminated = np.zeros(n, dtype=bool) if "terminated" in col else None
    truncated = np.zeros(n, dtype=bool) if "truncated" in col else None
    as_cells = cell_size is not None
    for k, (line, row_text) in enumerate(lines):
        where = f"{path}: line {line}"
        row = _fields(row_text, where)
        if len(row) != len(header):
            raise DatasetError(f"{where} has {len(row)} fields but the header has {len(header)}")
        get = lambda name: row[col[name]]  # noqa: E731
        x, y, nx, ny = (_position_field(get(c), where, c, cell_size) for c in POSITION_FIELDS)
        a = _int_field(get("action"), where, "action")
        if not 1 <= a <= 4:
            raise DatasetError(f"{where}: field 'action' is {a}; actions are 1 up, 2 right, 3 down, 4 left")
        r = _reward_field(get("reward"), where)
        for fx, fy, (cx, cy) in ((x, y, ("x", "y")), (nx, ny, ("next_x", "next_y"))):
            if not arena.is_free((fx, fy)):
                extent = (f"the {arena.width}x{arena.height} arena (cells [0, 0] to [{arena.width - 1}, {arena.height - 1}], "
                          "x to the right, y upwards)")
                hint = _convention_hint(header, lines, arena, cell_size)
                if cell_size is None:
                    raise DatasetError(f"{where}: fields {cx}, {cy} = [{fx}, {fy}] is not a free cell of {extent}{hint}")
                raise DatasetError(f"{where}: fields {cx}, {cy} = [{get(cx)}, {get(cy)}] m lie in cell [{fx}, {fy}] at {cell_size:g} m "
                                   f"per cell, which is not a free cell of {extent}{hint}")
        if as_cells:  # still every position so far a whole number within the arena's cells
            as_cells = all(_WHOLE.fullmatch(get(c)) and 0 <= float(get(c)) <= (arena.width if c.endswith("x") else arena.height) - 1
                           for c in POSITION_FIELDS)
        state[k] = arena.state_index((x, y))
        next_state[k] = arena.state_index((nx, ny))
        action[k] = a - 1
        reward[k] = r
        if "episode" in col:
            episode[k] = _int_field(get("episode"), where, "episode")
            if episode[k] < -1:
                raise DatasetError(f"{where}: field 'episode' is {episode[k]}; episodes are numbered from 0 (-1: an independent sample)")
        if "t" in col and _int_field(get("t"), where, "t") < 0:
            raise DatasetError(f"{where}: field 't' is {get('t')!r}; steps are numbered from 0")
        if terminated is not None:
            terminated[k] = _bool_field(get("terminated"), where, "terminated")
        if truncated is not None:
            truncated[k] = _bool_field(get("truncated"), where, "truncated")
    return state, action, next_state, reward, episode, terminated, truncated, (as_cells if cell_size is not None else None)


def _written_as_cells(xs: np.ndarray, ys: np.ndarray, arena: Arena) -> bool:
    """Whether positions ``xs``, ``ys`` (any shape, the same for both) all lie within the arena's cell range
    ``[0, width - 1] x [0, height - 1]``: with whole numbers, what a file of cells holds."""
    return bool(xs.size) and xs.min() >= 0 and ys.min() >= 0 and xs.max() <= arena.width - 1 and ys.max() <= arena.height - 1


def _warn_cells_read_as_metres(path: Path, arena: Arena, cell_size: float) -> None:
    """An :class:`~causalnav.errors.InputWarning` for positions read as metres that look like cells: every one a whole
    number within the arena's cell range (read at ``cell_size`` m per cell, such a file gives other cells, and may
    still fit the arena, so that nothing else would say so)."""
    warnings.warn(
        f"{path}: every x, y, next_x, next_y is a whole number within the arena's cells ([0, 0] to [{arena.width - 1}, "
        f"{arena.height - 1}]): if the file holds cells, not positions in metres, leave out --cell-size (read as metres at "
        f"{cell_size:g} m per cell, a 1 in the file is cell {int(cells_of(1.0, cell_size))})",
        InputWarning, stacklevel=3,
    )


def _convention_hint(header: list[str], lines: list[tuple[int, str]], arena: Arena, cell_size: float | None) -> str:
    """What a file whose records leave the free cells says about its coordinate convention: ``""``, or a clause to append.

    Called only to word an error, so it may read the whole file again. A file whose every record lies on free cells
    once its numbers are read as cells (a file of cells given ``cell_size``), once y is read downwards (the top row
    y = 0, as an image or a printed map numbers it), or once x and y are swapped, gets that named; a file with many
    records off the free cells gets the general hint.
    """
    col = [header.index(c) for c in POSITION_FIELDS]
    try:
        values = np.array([[float(row[c]) for c in col] for row in csv.reader(text for _, text in lines)])
    except (ValueError, IndexError, csv.Error):
        return ""  # a field that is not a number: the reader names it; no convention to diagnose
    if values.size == 0 or not np.isfinite(values).all():
        return ""
    cells = cells_of(values, cell_size) if cell_size is not None else np.round(values).astype(int)
    free = np.zeros((arena.width, arena.height), dtype=bool)
    for cx, cy in arena.cells:
        free[cx, cy] = True

    def off_free(xy: np.ndarray) -> np.ndarray:
        x, y = xy[:, 0], xy[:, 1]
        inside = (x >= 0) & (x < arena.width) & (y >= 0) & (y < arena.height)
        out = ~inside
        out[inside] = ~free[x[inside], y[inside]]
        return out

    def records_off(cells: np.ndarray, transform=lambda xy: xy) -> int:
        """How many records (rows of ``[x, y, next_x, next_y]`` cells) leave the free cells once ``transform`` maps them."""
        return int((off_free(transform(cells[:, :2])) | off_free(transform(cells[:, 2:]))).sum())

    n_off = records_off(cells)
    if cell_size is not None and (values == np.round(values)).all() and records_off(np.round(values).astype(int)) == 0:
        return f" ({_such_records(n_off)}; every record lies on free cells if its numbers are cells: leave out --cell-size)"
    flipped = lambda xy: np.stack([xy[:, 0], arena.height - 1 - xy[:, 1]], axis=1)  # noqa: E731
    if records_off(cells, flipped) == 0:
        return (f" ({_such_records(n_off)}; every record lies on free cells if y is read downwards: the arena's y grows "
                f"upwards, the map's bottom row is y = 0, so write y as {arena.height - 1} - y)")
    if records_off(cells, lambda xy: xy[:, ::-1]) == 0:
        return f" ({_such_records(n_off)}; every record lies on free cells if x and y are swapped: x is the column, to the right)"
    if n_off >= max(10, len(lines) // 10):
        return (f" ({_such_records(n_off)}: so many point at a coordinate convention other than the arena's: y grows upwards "
                "(the map's bottom row is y = 0), and positions in metres need the metres per cell, --cell-size M)")
    return ""


#: Records parsed at once by the fast reader: its rows of strings cost about 700 bytes a record while they live.
FAST_CHUNK = 100_000


def _parse_fast_in_chunks(header: list[str], texts: list[str], arena: Arena, cell_size: float | None = None):
    """:func:`_parse_fast` over blocks of :data:`FAST_CHUNK` lines, so that a large file's rows of strings never all
    live at once (10^6 records: about 780 MB at once against a tenth of it per block); ``None`` if any block is off."""
    parts = []
    for i in range(0, len(texts), FAST_CHUNK):
        part = _parse_fast(header, texts[i:i + FAST_CHUNK], arena, cell_size)
        if part is None:
            return None
        parts.append(part)
    *columns, as_cells = zip(*parts)
    return (*(None if cols[0] is None else np.concatenate(cols) for cols in columns),
            None if cell_size is None else all(as_cells))


def _parse_fast(header: list[str], texts: list[str], arena: Arena, cell_size: float | None = None):
    """Whole columns at once (csv and numpy at C speed); ``None`` as soon as anything is off, for :func:`_parse_slow` to name.

    Returns:
        ``(state, action, next_state, reward, episode, terminated, truncated, written_as_cells)``: the last, with
        ``cell_size`` only (else ``None``), whether every position is a whole number within the arena's cells.
    """
    try:
        rows = list(csv.reader(texts))
    except csv.Error:
        return None
    if len(rows) != len(texts) or set(map(len, rows)) != {len(header)}:
        return None
    cols = dict(zip(header, zip(*rows)))

    def numbers(name: str) -> np.ndarray | None:
        column = cols[name]
        if _NOT_A_NUMBER_LINE.search("\n".join(column)):
            return None
        v = np.array(column, dtype=float)
        return v if np.isfinite(v).all() else None

    def whole(name: str) -> np.ndarray | None:
        v = numbers(name)
        if v is None or (v != np.round(v)).any() or (np.abs(v) > 2**52).any():
            return None
        return v.astype(np.int64)

    def flags(name: str) -> np.ndarray | None:
        low = [f.strip().lower() for f in cols[name]]
        if not set(low) <= _TRUE | _FALSE:
            return None
        return np.array([f in _TRUE for f in low], dtype=bool)

    raw = {}  # with cell_size, the positions in metres

    def cells(name: str) -> np.ndarray | None:
        if cell_size is None:
            return whole(name)
        v = raw[name] = numbers(name)
        return None if v is None else cells_of(v, cell_size).astype(np.int64)

    x, y, nx, ny = (cells(c) for c in POSITION_FIELDS)
    a = whole("action")
    r = numbers("reward")
    if any(v is None for v in (x, y, nx, ny, a, r)) or (a < 1).any() or (a > 4).any():
        return None
    grid = np.full((arena.width, arena.height), -1, dtype=np.int64)
    for i, (cx, cy) in enumerate(arena.cells):
        grid[cx, cy] = i

    def states(cx: np.ndarray, cy: np.ndarray) -> np.ndarray | None:
        inside = (cx >= 0) & (cx < arena.width) & (cy >= 0) & (cy < arena.height)
        if not inside.all():
            return None
        st = grid[cx, cy]
        return None if (st < 0).any() else st

    s, s2 = states(x, y), states(nx, ny)
    if s is None or s2 is None:
        return None
    episode = np.full(len(rows), -1, dtype=np.int64)
    if "episode" in cols:
        episode = whole("episode")
        if episode is None or (episode < -1).any():
            return None
    if "t" in cols:
        t = whole("t")
        if t is None or (t < 0).any():
            return None
    terminated = flags("terminated") if "terminated" in cols else None
    truncated = flags("truncated") if "truncated" in cols else None
    if ("terminated" in cols and terminated is None) or ("truncated" in cols and truncated is None):
        return None
    as_cells = None
    if cell_size is not None:
        as_cells = (not any(_NOT_WHOLE_LINE.search("\n".join(cols[c])) for c in POSITION_FIELDS)
                    and _written_as_cells(np.stack([raw["x"], raw["next_x"]]), np.stack([raw["y"], raw["next_y"]]), arena))
    return s, a - 1, s2, r, episode, terminated, truncated, as_cells


def validate_records(
    recs: Transitions,
    arena: Arena,
    *,
    reward_values: np.ndarray | None = None,
    terminal: np.ndarray | None = None,
    support: np.ndarray | None = None,
    support_radius: np.ndarray | int | None = None,
    where: Callable[[int], str] | None = None,
    terminated_given: bool = True,
) -> None:
    """The checks of a dataset against the config's declarations (see the module docstring).

    Args:
        recs: records with 0-based indices in the arena's state order.
        where: ``callable(i) -> str`` locating record ``i`` in its source, for the messages.
        terminated_given: whether ``recs.terminated`` came from the data (else it was inferred,
            and is not checked against ``terminal``).

    Raises:
        DatasetError: naming the first offending record.
    """
    loc = where or (lambda i: f"record {i}")
    cell = lambda s: list(arena.cell_of(int(s)))  # noqa: E731
    if reward_values is not None and len(recs):
        values = np.asarray(reward_values, dtype=float)
        ok = np.isclose(recs.reward[:, None], values[None, :], rtol=1e-9, atol=1e-9).any(1)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise DatasetError(
                f"{loc(i)}: reward {float(recs.reward[i])!r} is not in the reward alphabet {values.tolist()} of the config "
                f"({_such_records(int((~ok).sum()))}); fix the record or the config's step_reward / goal rewards"
            )
    declared = np.zeros(arena.n_states, dtype=bool) if terminal is None else np.asarray(terminal, dtype=bool)
    term = recs.terminated if terminated_given else None
    marked = terminal_states(arena.n_states, None, recs.next_state, term)
    first_mark = {}
    if term is not None:
        for i in np.flatnonzero(term):
            first_mark.setdefault(int(recs.next_state[i]), int(i))
    starts = np.flatnonzero(declared[recs.state] | marked[recs.state])
    if starts.size:
        i = int(starts[0])
        s = int(recs.state[i])
        # A large share of such records is a convention fault (flipped y, another cell size), not a few stray rows.
        many = starts.size >= max(10, len(recs) // 10)
        hint = ("; so many records point at a coordinate convention other than the arena's: y grows upwards (the map's "
                "bottom row is y = 0), and positions must be lifted with the cell size of the robot's arena") if many else ""
        if declared[s]:
            raise DatasetError(
                f"{loc(i)}: the record starts in {cell(s)}, a terminal state of the config (a goal or scenario.terminal); an "
                f"episode ends there, so no record may start there ({_such_records(starts.size)}): drop them, or remove the "
                f"cell from the config's terminal cells{hint}"
            )
        marker = first_mark[s]
        by = ("says terminated = 1 on itself (it ends in its own cell)" if marker == i
              else f"is marked terminated by {loc(marker)} (which enters it with terminated = 1)")
        # The cells are the data's own, so no coordinate convention explains this: the flag's meaning does.
        raise DatasetError(
            f"{loc(i)}: the record starts in {cell(s)}, which {by}; terminated = 1 says the next cell is terminal (a goal: "
            f"no record starts there), so this is refused ({_such_records(starts.size)}). An episode cut by a time limit, "
            f"or ended for another reason in a cell that is not terminal, has terminated = 0 and truncated = 1 (old Gym's "
            f"done is not terminated): fix the flag at {loc(marker)} and the like; if {cell(s)} is terminal in your world, "
            f"drop the records that start there"
        )
    if term is not None:
        bad = np.flatnonzero((declared[recs.next_state] | marked[recs.next_state]) & ~term)
        if bad.size:
            i = int(bad[0])
            s2 = int(recs.next_state[i])
            why = "a terminal state of the config" if declared[s2] else f"a state {loc(first_mark[s2])} marks terminated"
            raise DatasetError(f"{loc(i)}: the record enters {cell(s2)}, {why}, but says terminated = 0; set it to 1 ({_such_records(bad.size)})")
    if support is not None:
        try:
            check_support(arena, recs.state, recs.action, recs.next_state, support, where=loc, radius=support_radius)
        except SupportError as exc:
            raise DatasetError(str(exc)) from None


def _such_records(n: int) -> str:
    """``"1 such record"`` or ``"n such records"``, for the messages that count the records sharing a fault."""
    return f"{n} such record" if n == 1 else f"{n} such records"


def write_dataset(path: str | Path, records: Transitions, arena: Arena) -> Path:
    """Write records atomically in the format above (with ``episode``, and ``terminated`` / ``truncated`` when known),
    gzip-compressed when ``path`` ends in ``.gz`` (with no time stamp, so the same records give the same bytes)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    flags = [(name, arr) for name, arr in (("terminated", records.terminated), ("truncated", records.truncated)) if arr is not None]
    w.writerow(REQUIRED + ("episode",) + tuple(name for name, _ in flags))
    cells = arena.cells
    for k, (s, a, s2, r, e) in enumerate(zip(records.state, records.action, records.next_state, records.reward, records.episode)):
        (x, y), (nx, ny) = cells[int(s)], cells[int(s2)]
        w.writerow([x, y, int(a) + 1, nx, ny, repr(float(r)), int(e), *(int(bool(arr[k])) for _, arr in flags)])
    if str(path).lower().endswith(".gz"):
        return atomic_write_bytes(path, gzip.compress(buf.getvalue().encode("utf-8"), mtime=0))
    return atomic_write_text(path, buf.getvalue())
