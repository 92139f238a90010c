"""Seeded maze arenas: a map source for scenarios of any size (``scenario.map = { generator = "maze", ... }``).

The generator returns an ASCII map in the format of :mod:`causalnav.tabular.arena`, so a
maze is an arena like any other (the tabular model, the MuJoCo walls, the recordings).

Layout. Rooms sit on the cells with even ``x`` and even ``y`` (``y = 0`` the bottom row);
a randomised depth-first search carves a spanning tree of passages between neighbouring
rooms (a perfect maze: one route between any two cells), then ``braid`` knocks a fraction
of the dead ends through to a neighbouring room, which makes loops, so that some places
can be reached by more than one route. An even width or height leaves the last column or
row as wall.

Placement (deterministic given the seed):

- the start ``S``: the room nearest the middle of the bottom row;
- the goals (labels ``goals``): dead ends in the upper half of the maze, the first the
  farthest from the start by the shortest route, each next one the dead end farthest from
  the start and from every goal already placed (so each sits at the end of its own branch);
- the hidden-context cells, labelled ``1``, ``2``, ...: on the shortest route from the start
  to goal ``i``, the last fork (a cell with three or more open sides) where the route climbs
  into the passage above, preferring forks that are not on the route to any other goal
  (failing a fork, the last cell where the route climbs). A context cell is where a slip
  (``[[scenario.slips]] state = "1"``, ``action = 1``, ``failure_action = 3``: a failed climb
  falls back a cell, or stays against a wall) or a gust (``[[mujoco.wind]] cell = "1"``,
  blowing down) makes the climb depend on the hidden context, and, being a fork, where a
  context-aware demonstrator may turn away instead: the corridor entrances of the paper's
  Fig. 5, whose confounded data mislead a naive model.

Every random draw comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class MazeMap:
    """A generated maze as the scenario's map (the ``[scenario.map]`` table)."""

    generator: Literal["maze"]
    """The map source; ``"maze"`` is the only generator."""
    size: tuple[int, int]
    """``[W, H]``: the arena's width and height in cells, walls included (each at least 5)."""
    seed: int = 0
    """Seed of the generator; the same seed and size give the same maze."""
    goals: tuple[str, ...] = ("R", "G")
    """Labels of the goal cells to place at dead ends (a scenario's goals refer to them)."""
    context_cells: int = 2
    """Hidden-context cells to place, labelled ``1``, ``2``, ...: cell ``i`` on the route to goal ``i``."""
    braid: float = 0.0
    """Fraction of the other dead ends opened into a neighbouring room (loops: alternative routes)."""

    def __post_init__(self) -> None:
        W, H = self.size
        if W < 5 or H < 5:
            raise ValueError(f"scenario.map.size must be at least [5, 5], got {list(self.size)}")
        if not self.goals:
            raise ValueError("scenario.map.goals must name at least one goal label")
        for g in self.goals:
            if len(g) != 1 or not g.isalpha() or g == "S":
                raise ValueError(f"scenario.map.goals: {g!r} is not a label; use one letter other than 'S' per goal")
        if len(set(self.goals)) != len(self.goals):
            raise ValueError("scenario.map.goals lists a label twice")
        if not 0 <= self.context_cells <= len(self.goals):
            raise ValueError(f"scenario.map.context_cells must lie in 0..{len(self.goals)} (one per goal route), got {self.context_cells}")
        if self.context_cells > 9:
            raise ValueError("scenario.map.context_cells must be at most 9 (labels 1-9)")
        if not 0.0 <= self.braid <= 1.0:
            raise ValueError(f"scenario.map.braid must lie in [0, 1], got {self.braid}")


class MazeError(ValueError):
    """A maze whose size cannot hold the requested goals or context cells."""


def _carve(nx: int, ny: int, rng: np.random.Generator) -> np.ndarray:
    """A perfect maze on an ``nx`` by ``ny`` lattice of rooms, as a free mask (2 ny - 1, 2 nx - 1) indexed [y, x]."""
    free = np.zeros((2 * ny - 1, 2 * nx - 1), dtype=bool)
    seen = np.zeros((ny, nx), dtype=bool)
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    stack = [start]
    seen[start[1], start[0]] = True
    free[2 * start[1], 2 * start[0]] = True
    steps = ((0, 1), (1, 0), (0, -1), (-1, 0))
    while stack:
        x, y = stack[-1]
        options = [(dx, dy) for dx, dy in steps if 0 <= x + dx < nx and 0 <= y + dy < ny and not seen[y + dy, x + dx]]
        if not options:
            stack.pop()
            continue
        dx, dy = options[int(rng.integers(len(options)))]
        free[2 * y + dy, 2 * x + dx] = True
        free[2 * (y + dy), 2 * (x + dx)] = True
        seen[y + dy, x + dx] = True
        stack.append((x + dx, y + dy))
    return free


def _neighbours(free: np.ndarray, x: int, y: int):
    H, W = free.shape
    for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        if 0 <= x + dx < W and 0 <= y + dy < H and free[y + dy, x + dx]:
            yield x + dx, y + dy


def _dead_ends(free: np.ndarray) -> list[tuple[int, int]]:
    return [(int(x), int(y)) for y, x in zip(*np.nonzero(free)) if sum(1 for _ in _neighbours(free, x, y)) == 1]


def _bfs(free: np.ndarray, source: tuple[int, int]) -> tuple[np.ndarray, dict[tuple[int, int], tuple[int, int]]]:
    """Shortest-route distances from ``source`` (-1 where unreachable) and each cell's predecessor."""
    dist = np.full(free.shape, -1, dtype=np.int64)
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    dist[source[1], source[0]] = 0
    queue = deque([source])
    while queue:
        x, y = queue.popleft()
        for nb in _neighbours(free, x, y):
            if dist[nb[1], nb[0]] < 0:
                dist[nb[1], nb[0]] = dist[y, x] + 1
                parent[nb] = (x, y)
                queue.append(nb)
    return dist, parent


def _route(parent: dict, source: tuple[int, int], target: tuple[int, int]) -> list[tuple[int, int]]:
    path = [target]
    while path[-1] != source:
        path.append(parent[path[-1]])
    return path[::-1]


@dataclass(frozen=True)
class GeneratedMaze:
    """A generated maze: its ASCII map and where things were placed.

    Attributes:
        text: the map (first line the top row).
        start: the start cell ``(x, y)``.
        goals: label -> goal cell.
        context_cells: the hidden-context cells, in label order (``1``, ``2``, ...).
        routes: label -> the shortest route from the start to that goal (cells).
    """

    text: str
    start: tuple[int, int]
    goals: dict[str, tuple[int, int]]
    context_cells: tuple[tuple[int, int], ...]
    routes: dict[str, list[tuple[int, int]]]


def generate_maze(spec: MazeMap) -> GeneratedMaze:
    """Generate the maze ``spec`` describes (see the module docstring).

    Raises:
        MazeError: not enough dead ends in the upper half for the goals, or no climbing
            passage on a goal's route for its context cell.
    """
    W, H = spec.size
    rng = np.random.default_rng(spec.seed)
    nx, ny = (W + 1) // 2, (H + 1) // 2
    free = np.zeros((H, W), dtype=bool)
    free[: 2 * ny - 1, : 2 * nx - 1] = _carve(nx, ny, rng)
    # The start first, so that braiding can leave the goals' dead ends alone.
    rooms_bottom = [(x, 0) for x in range(0, 2 * nx - 1, 2)]
    start = min(rooms_bottom, key=lambda c: (abs(c[0] - (W - 1) / 2), c[0]))
    dist, parent = _bfs(free, start)
    upper = [c for c in _dead_ends(free) if c[1] >= H // 2 and c != start]
    if len(upper) < len(spec.goals):
        raise MazeError(f"a {W}x{H} maze with seed {spec.seed} has {len(upper)} dead ends in its upper half, "
                        f"fewer than the {len(spec.goals)} goals; use a larger size or another seed")
    goals: dict[str, tuple[int, int]] = {}
    spread = dist.astype(float)
    for label in spec.goals:
        cand = [c for c in upper if c not in goals.values()]
        cell = max(cand, key=lambda c: (spread[c[1], c[0]], -c[0], -c[1]))
        goals[label] = cell
        d_goal, _ = _bfs(free, cell)
        spread = np.minimum(spread, d_goal)
    if spec.braid > 0:
        keep = set(goals.values()) | {start}
        ends = [c for c in _dead_ends(free) if c not in keep]
        order = rng.permutation(len(ends))
        for i in order[: int(round(spec.braid * len(ends)))]:
            x, y = ends[int(i)]
            if sum(1 for _ in _neighbours(free, x, y)) != 1:
                continue  # already opened by an earlier knock-through
            walls = [(dx, dy) for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0))
                     if 0 <= x + 2 * dx < 2 * nx - 1 and 0 <= y + 2 * dy < 2 * ny - 1 and not free[y + dy, x + dx]
                     and (x + 2 * dx, y + 2 * dy) not in keep]
            if walls:
                dx, dy = walls[int(rng.integers(len(walls)))]
                free[y + dy, x + dx] = True
        dist, parent = _bfs(free, start)
    routes = {label: _route(parent, start, cell) for label, cell in goals.items()}
    context: list[tuple[int, int]] = []
    labels = list(goals)
    for i in range(spec.context_cells):
        route = routes[labels[i]]
        others = {c for j, lab in enumerate(labels) if j != i for c in routes[lab]}
        climbs = [a for a, b in zip(route[:-1], route[1:]) if b == (a[0], a[1] + 1) and a != start and a not in context]
        forks = [c for c in climbs if sum(1 for _ in _neighbours(free, *c)) >= 3]
        own = [c for c in forks if c not in others]
        pick = own or forks or climbs
        if not pick:
            raise MazeError(f"the route to goal {labels[i]!r} never climbs, so it has no place for context cell {i + 1}; "
                            "use another seed or fewer context_cells")
        context.append(pick[-1])
    chars = np.where(free, ".", "#")
    chars[start[1], start[0]] = "S"
    for label, (x, y) in goals.items():
        chars[y, x] = label
    for k, (x, y) in enumerate(context):
        chars[y, x] = str(k + 1)
    text = "\n".join("".join(row) for row in chars[::-1])
    return GeneratedMaze(text=text, start=start, goals=goals, context_cells=tuple(context), routes=routes)
