"""Grid arenas from ASCII maps: cells, walls, labels and the deterministic moves between cells.

An arena is the shared geometry of the tabular model and the MuJoCo testbed: the
same map string builds the transition kernel in :mod:`causalnav.tabular.scenario`
and the wall boxes in :mod:`causalnav.sim`.

Map format (one string, one line per row, the **first line is the top row**,
``y = height - 1``; the last line is ``y = 0``):

- ``#`` a wall cell (not a state),
- ``.`` a free cell,
- ``S`` the start cell (free; exactly one),
- any other letter or digit: a free cell carrying that label (goals, windy cells, ...).

Cells are addressed ``[x, y]`` as in the paper, ``x`` to the right and ``y`` up.
Actions are numbered as in the paper: 1 up, 2 right, 3 down, 4 left; arrays in
this package index them ``0..3`` (``action_index = paper_action - 1``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

#: Paper action number -> (dx, dy).
ACTION_DELTAS: Mapping[int, tuple[int, int]] = {1: (0, 1), 2: (1, 0), 3: (0, -1), 4: (-1, 0)}
ACTION_NAMES: Mapping[int, str] = {1: "up", 2: "right", 3: "down", 4: "left"}
N_ACTIONS = 4

Cell = tuple[int, int]


def cells_of(position: np.ndarray, cell_size: float) -> np.ndarray:
    """Integer cell coordinates containing each position in metres, ``round(position / cell_size)``, the shape of ``position``.

    Cell ``[i, j]`` is centred on ``(i, j) * cell_size``: the rule by which the simulator's
    discretiser lifts the robot, and a CSV log of positions is read (:mod:`causalnav.tabular.dataset`).
    """
    return np.round(np.asarray(position) / cell_size).astype(int)


class MapError(ValueError):
    """An ASCII map that cannot describe an arena."""


@dataclass(frozen=True)
class Arena:
    """A rectangular grid of free and wall cells.

    Attributes:
        width: Number of columns (x runs ``0..width-1``).
        height: Number of rows (y runs ``0..height-1``).
        walls: Wall cells ``(x, y)``.
        labels: Label character -> the free cells carrying it.
        start: The start cell.
        cells: Free cells in state-index order (sorted by ``(y, x)``, bottom row first).
    """

    width: int
    height: int
    walls: frozenset[Cell]
    labels: Mapping[str, tuple[Cell, ...]]
    start: Cell
    cells: tuple[Cell, ...]
    _index: Mapping[Cell, int] = field(repr=False, compare=False, default_factory=dict)

    @property
    def n_states(self) -> int:
        return len(self.cells)

    def is_free(self, cell: Cell) -> bool:
        x, y = cell
        return 0 <= x < self.width and 0 <= y < self.height and (x, y) not in self.walls

    def state_index(self, cell: Cell | list[int] | np.ndarray) -> int:
        """Index of a free cell; raises ``KeyError`` naming the cell if it is a wall or outside."""
        key = (int(cell[0]), int(cell[1]))
        try:
            return self._index[key]
        except KeyError:
            raise KeyError(f"cell [{key[0]}, {key[1]}] is not a free cell of this {self.width}x{self.height} arena") from None

    def cell_of(self, state: int) -> Cell:
        return self.cells[int(state)]

    def move(self, cell: Cell, action: int) -> Cell:
        """The cell reached by paper action ``action`` (1-4); stays put when blocked by a wall or the border."""
        dx, dy = ACTION_DELTAS[action]
        target = (cell[0] + dx, cell[1] + dy)
        return target if self.is_free(target) else cell

    def labelled(self, label: str) -> tuple[Cell, ...]:
        if label not in self.labels:
            raise MapError(f"the map has no cell labelled {label!r}; labels present: {sorted(self.labels)}")
        return self.labels[label]

    def wall_mask(self) -> np.ndarray:
        """Boolean image of shape (height, width), ``mask[y, x]`` true on walls."""
        mask = np.zeros((self.height, self.width), dtype=bool)
        for x, y in self.walls:
            mask[y, x] = True
        return mask


def parse_map(text: str) -> Arena:
    """Build an :class:`Arena` from an ASCII map (see the module docstring).

    Raises:
        MapError: ragged rows, an unknown character, no or several ``S``, or no free cell.
    """
    rows = [line.strip() for line in text.strip("\n").splitlines() if line.strip()]
    if not rows:
        raise MapError("the map is empty: give one line per row, '#' for walls, '.' for free cells, 'S' for the start")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise MapError(f"map row {i + 1} has {len(row)} cells but the first row has {width}: every row must be as wide")
    height = len(rows)
    walls: set[Cell] = set()
    labels: dict[str, list[Cell]] = {}
    start: list[Cell] = []
    for i, row in enumerate(rows):
        y = height - 1 - i
        for x, ch in enumerate(row):
            if ch == "#":
                walls.add((x, y))
            elif ch == ".":
                continue
            elif ch == "S":
                start.append((x, y))
            elif ch.isalnum():
                labels.setdefault(ch, []).append((x, y))
            else:
                raise MapError(f"map row {i + 1}, column {x + 1}: unknown character {ch!r} (use '#', '.', 'S' or a letter)")
    if len(start) != 1:
        raise MapError(f"the map must mark exactly one start cell 'S', found {len(start)}")
    cells = tuple(sorted(((x, y) for y in range(height) for x in range(width) if (x, y) not in walls), key=lambda c: (c[1], c[0])))
    return Arena(
        width=width,
        height=height,
        walls=frozenset(walls),
        labels={k: tuple(v) for k, v in labels.items()},
        start=start[0],
        cells=cells,
        _index={c: i for i, c in enumerate(cells)},
    )
