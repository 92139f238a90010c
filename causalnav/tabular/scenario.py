"""Scenario configuration (arena, goals, context-dependent cells) and the tabular model it builds.

A scenario is data: an ASCII map, goal payouts per context, and cells whose moves
slip per context. :func:`build_model` turns it into a :class:`ContextualMDP`.

Dynamics: a move goes to the neighbouring cell unless a wall or the border blocks it
(then the robot stays). Every step costs ``step_reward``; entering a goal instead pays
``reward`` with the goal's per-context hit probability and ``miss_reward`` otherwise.
Goals are absorbing: any action there stays, with reward 0; so are the extra
``terminal`` cells a config declares (entering one costs ``step_reward`` and ends the episode).

A :class:`ScenarioConfig` is validated when it is made: the map parses, every number is
finite, every goal, slip and terminal cell lies on a free cell, and every goal can be
reached from the start, so :func:`build_model` cannot fail on a config that loaded.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from causalnav.tabular.arena import ACTION_DELTAS, N_ACTIONS, Arena, MapError, parse_map
from causalnav.tabular.maze import MazeMap, generate_maze
from causalnav.tabular.model import ContextualMDP, value_iteration


@dataclass(frozen=True)
class GoalSpec:
    label: str
    """Map label of the goal cell(s), e.g. ``"R"``."""
    reward: float
    """Reward paid on entering the goal when it 'hits'."""
    hit_probability: tuple[float, ...]
    """Per context ``u``, the probability that entering pays ``reward``."""
    miss_reward: float = -1.0
    """Reward paid on entering when it does not hit."""
    name: str = ""
    """Display name (``"red"``, ``"green"``)."""

    def __post_init__(self) -> None:
        for key in ("reward", "miss_reward"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"goal {self.label!r}: {key} must be a finite number, got {getattr(self, key)}")
        if not all(0.0 <= p <= 1.0 for p in self.hit_probability):
            raise ValueError(f"goal {self.label!r}: hit probabilities must lie in [0, 1], got {list(self.hit_probability)}")


@dataclass(frozen=True)
class SlipSpec:
    state: tuple[int, int] | str
    """The cell ``[x, y]`` whose move depends on the context, or the map label of that one cell
    (``"1"``: a generated maze's first hidden-context cell)."""
    action: int
    """Paper action (1 up, 2 right, 3 down, 4 left) that slips."""
    success_probability: tuple[float, ...]
    """Per context, the probability the move goes as intended."""
    failure_action: int
    """The move made instead, otherwise (3 = the robot is pushed down)."""

    def __post_init__(self) -> None:
        if self.action not in ACTION_DELTAS or self.failure_action not in ACTION_DELTAS:
            raise ValueError(f"slip at {list(self.state)}: actions are numbered 1-4 (1 up, 2 right, 3 down, 4 left)")
        if not all(0.0 <= p <= 1.0 for p in self.success_probability):
            raise ValueError(f"slip at {list(self.state)}: probabilities must lie in [0, 1], got {list(self.success_probability)}")


#: The dense model has U x S x A x S x R reward entries; beyond this many it no longer fits comfortably in memory.
MAX_MODEL_ENTRIES = 50_000_000
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def reachable_from(arena: Arena, start: tuple[int, int], stop: set[int]) -> np.ndarray:
    """States reachable from ``start`` by the arena's moves without passing through a ``stop`` state, shape (S,)."""
    seen = np.zeros(arena.n_states, dtype=bool)
    s0 = arena.state_index(start)
    seen[s0] = True
    q = deque([s0])
    while q:
        s = q.popleft()
        if s in stop:
            continue  # absorbing: an episode ends there
        c = arena.cell_of(s)
        for a in ACTION_DELTAS:
            t = arena.state_index(arena.move(c, a))
            if not seen[t]:
                seen[t] = True
                q.append(t)
    return seen


@dataclass(frozen=True)
class ScenarioConfig:
    name: str
    """Scenario id, used in output names."""
    map: str | MazeMap
    """ASCII map, first line the top row (see :mod:`causalnav.tabular.arena`), or a generated maze
    ``{ generator = "maze", size = [W, H], seed = N }`` (see :mod:`causalnav.tabular.maze`), which
    is replaced by its ASCII map on load."""
    gamma: float
    """Discount factor."""
    context_prior: tuple[float, ...]
    """``rho(u)`` for ``u = 0, 1, ...``; the paper's u ~ Bernoulli(0.8) is ``[0.2, 0.8]``."""
    goals: tuple[GoalSpec, ...]
    """Goal cells and their payouts."""
    step_reward: float = -1.0
    """Reward of every move that does not enter a goal."""
    slips: tuple[SlipSpec, ...] = ()
    """Context-dependent moves."""
    context_timing: Literal["per_episode", "per_step"] = "per_episode"
    """When the hidden context is drawn (see ``ContextualMDP.timing``)."""
    context_names: tuple[str, ...] = ()
    """Optional names of the contexts, for display."""
    layout_note: str = ""
    """Why the map looks the way it does (the paper's figures are missing)."""
    terminal: tuple[tuple[int, int], ...] = ()
    """Extra terminal cells ``[x, y]`` besides the goals (a charger, a drop-off, a cliff): entering
    one costs ``step_reward`` and ends the episode; the model, the bounds and the dataset loader
    treat them as absorbing with value 0, and a record may not start in one."""

    map_source: MazeMap | None = None
    """The generator ``map`` came from (filled in on load when ``map`` is a generated maze)."""

    def __post_init__(self) -> None:
        # A generated map becomes plain data here, so every consumer sees an ASCII map and cells.
        if isinstance(self.map, MazeMap):
            object.__setattr__(self, "map_source", self.map)
            object.__setattr__(self, "map", generate_maze(self.map).text)
        if any(isinstance(sl.state, str) for sl in self.slips):
            arena = parse_map(self.map)
            object.__setattr__(self, "slips", tuple(replace(sl, state=labelled_cell(arena, sl.state, "slip")) if isinstance(sl.state, str) else sl
                                                    for sl in self.slips))
        if not _NAME_RE.fullmatch(self.name):
            raise ValueError(f"name {self.name!r} is used in file names: give letters, digits, '.', '_' or '-' (not starting with '.' or '-')")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must lie strictly between 0 and 1, got {self.gamma}")
        if not math.isfinite(self.step_reward):
            raise ValueError(f"step_reward must be a finite number, got {self.step_reward}")
        U = len(self.context_prior)
        prior_ok = U >= 1 and all(0.0 <= p <= 1.0 for p in self.context_prior) and abs(sum(self.context_prior) - 1.0) <= 1e-9
        if not prior_ok:
            raise ValueError(f"context_prior must be a probability vector (entries in [0, 1] summing to 1), got {list(self.context_prior)}")
        if not self.goals:
            raise ValueError("goals is empty: give at least one [[scenario.goals]] table (label, reward, hit_probability)")
        for g in self.goals:
            if len(g.hit_probability) != U:
                raise ValueError(f"goal {g.label!r}: hit_probability has {len(g.hit_probability)} entries but there are {U} contexts")
        labels = [g.label for g in self.goals]
        if len(set(labels)) != len(labels):
            raise ValueError(f"two goals share the label {next(x for x in labels if labels.count(x) > 1)!r}: give each goal its own map letter")
        for sl in self.slips:
            if len(sl.success_probability) != U:
                raise ValueError(f"slip at {list(sl.state)}: success_probability has {len(sl.success_probability)} entries but there are {U} contexts")
        if self.context_names and len(self.context_names) != U:
            raise ValueError(f"context_names has {len(self.context_names)} entries but there are {U} contexts")
        self._check_against_map()

    def _check_against_map(self) -> None:
        """The map parses and every cell the config names is a free cell of it; goals can be reached."""
        try:
            arena = parse_map(self.map)
        except ValueError as exc:
            raise ValueError(f"map: {exc}") from None
        goal_states: set[int] = set()
        for g in self.goals:
            try:
                goal_states.update(arena.state_index(c) for c in arena.labelled(g.label))
            except ValueError as exc:
                raise ValueError(f"goal {g.label!r}: {exc}") from None
        seen: set[tuple[tuple[int, int], int]] = set()
        for sl in self.slips:
            if not arena.is_free(tuple(sl.state)):
                raise ValueError(f"slip at {list(sl.state)}: not a free cell of the {arena.width}x{arena.height} map (a wall or outside)")
            if (tuple(sl.state), sl.action) in seen:
                raise ValueError(f"two slips are given for state {list(sl.state)}, action {sl.action}")
            seen.add((tuple(sl.state), sl.action))
        terminal: set[int] = set()
        for c in self.terminal:
            if not arena.is_free(tuple(c)):
                raise ValueError(f"terminal cell {list(c)}: not a free cell of the {arena.width}x{arena.height} map (a wall or outside)")
            if tuple(c) == arena.start:
                raise ValueError(f"terminal cell {list(c)} is the start cell: every episode would end before it begins")
            terminal.add(arena.state_index(c))
        reach = reachable_from(arena, arena.start, goal_states | terminal)
        for g in self.goals:
            for c in arena.labelled(g.label):
                if not reach[arena.state_index(c)]:
                    raise ValueError(
                        f"goal {g.label!r} at {list(c)} cannot be reached from the start {list(arena.start)} "
                        "(walls, other goals or terminal cells enclose it): open a path on the map or remove the goal"
                    )
        R = len({self.step_reward, 0.0} | {g.reward for g in self.goals} | {g.miss_reward for g in self.goals})
        entries = len(self.context_prior) * arena.n_states * N_ACTIONS * arena.n_states * R
        # Above DENSE_MAX_STATES build_model makes the successor-list model, whose size grows with S only.
        if entries > MAX_MODEL_ENTRIES and arena.n_states <= DENSE_MAX_STATES:
            raise ValueError(
                f"the map has {arena.n_states} free cells: the dense tabular model would hold {entries:.3g} reward entries "
                f"(contexts x S x A x S x rewards), over the limit {MAX_MODEL_ENTRIES:.0e}; use a smaller map or fewer contexts"
            )

    @property
    def n_contexts(self) -> int:
        return len(self.context_prior)

    def arena(self) -> Arena:
        return parse_map(self.map)


def labelled_cell(arena: Arena, label: str, what: str) -> tuple[int, int]:
    """The one cell carrying ``label``; raises ``ValueError`` if the map has none or several."""
    try:
        cells = arena.labelled(label)
    except MapError as exc:
        raise ValueError(f"{what} at {label!r}: {exc}") from None
    if len(cells) != 1:
        raise ValueError(f"{what} at {label!r}: the label marks {len(cells)} cells; give the cell as [x, y]")
    return cells[0]


@dataclass(frozen=True)
class Scenario:
    """A built scenario: its config, arena and model, kept together."""

    config: ScenarioConfig
    arena: Arena
    model: ContextualMDP
    goal_states: tuple[int, ...] = field(default=())

    def state(self, cell: tuple[int, int] | list[int]) -> int:
        return self.arena.state_index(cell)

    def cell(self, state: int) -> list[int]:
        return list(self.arena.cell_of(state))

    @property
    def start_state(self) -> int:
        return self.arena.state_index(self.arena.start)


#: Above this many free cells :func:`build_model` builds a :class:`~causalnav.tabular.sparse.SparseContextualMDP`
#: (successor lists): a dense 2,000-cell model would take about 1 GB.
DENSE_MAX_STATES = 2000


def build_model(config: ScenarioConfig, *, timing: str | None = None, sparse: bool | None = None) -> Scenario:
    """Build the contextual MDP of a scenario.

    Args:
        config: the scenario.
        timing: override of ``config.context_timing``.
        sparse: build the successor-list model (``SparseContextualMDP``); ``None``: when the
            arena has more than :data:`DENSE_MAX_STATES` free cells.

    Raises:
        ValueError: a goal label missing from the map, a slip on a wall cell, or two
            slips on the same move.
    """
    arena = config.arena()
    if sparse or (sparse is None and arena.n_states > DENSE_MAX_STATES):
        return _build_sparse(config, arena, timing)
    U, S, A = config.n_contexts, arena.n_states, N_ACTIONS
    goal_of, slip_of = _slips_and_goals(config, arena)
    terminal = {arena.state_index(c) for c in config.terminal}
    values = sorted({config.step_reward, 0.0} | {g.reward for g in config.goals} | {g.miss_reward for g in config.goals})
    vidx = {v: j for j, v in enumerate(values)}
    R = len(values)

    P = np.zeros((U, S, A, S))
    reward_probs = np.zeros((U, S, A, S, R))
    absorbing = np.zeros(S, dtype=bool)
    for s, cell in enumerate(arena.cells):
        if s in goal_of or s in terminal:
            absorbing[s] = True
            P[:, s, :, s] = 1.0
            reward_probs[:, s, :, s, vidx[0.0]] = 1.0
            continue
        for a in range(A):
            slip = slip_of.get((s, a))
            for u in range(U):
                if slip is None:
                    outcomes = [(arena.move(cell, a + 1), 1.0)]
                else:
                    p = slip.success_probability[u]
                    outcomes = [(arena.move(cell, a + 1), p), (arena.move(cell, slip.failure_action), 1.0 - p)]
                for nxt, p in outcomes:
                    if p == 0.0:
                        continue
                    s2 = arena.state_index(nxt)
                    P[u, s, a, s2] += p
                    g = goal_of.get(s2)
                    # Set, never accumulate: P(r | s, a, s', u) is one law per next state, and a slip whose
                    # failure move is its success move reaches the same s' twice.
                    row = reward_probs[u, s, a, s2]
                    row[:] = 0.0
                    if g is None:
                        row[vidx[config.step_reward]] = 1.0
                    else:
                        hit = g.hit_probability[u]
                        row[vidx[g.reward]] += hit  # += : reward and miss_reward may be one value
                        row[vidx[g.miss_reward]] += 1.0 - hit
    start = np.zeros(S)
    start[arena.state_index(arena.start)] = 1.0
    model = ContextualMDP(
        P=P,
        reward_values=np.asarray(values, dtype=float),
        reward_probs=reward_probs,
        rho=np.asarray(config.context_prior, dtype=float),
        start=start,
        gamma=config.gamma,
        absorbing=absorbing,
        timing=timing or config.context_timing,
    )
    return Scenario(config=config, arena=arena, model=model, goal_states=tuple(sorted(goal_of)))


def _slips_and_goals(config: ScenarioConfig, arena: Arena) -> tuple[dict[int, GoalSpec], dict[tuple[int, int], SlipSpec]]:
    """The goal at each goal state, and the slip of each ``(state, 0-based action)``; shared by both model builders."""
    goal_of: dict[int, GoalSpec] = {}
    for g in config.goals:
        for cell in arena.labelled(g.label):
            goal_of[arena.state_index(cell)] = g
    slip_of: dict[tuple[int, int], SlipSpec] = {}
    for sl in config.slips:
        try:
            s = arena.state_index(sl.state)
        except KeyError as exc:
            raise ValueError(f"slip: {exc.args[0]}") from None
        key = (s, sl.action - 1)
        if key in slip_of:
            raise ValueError(f"two slips are given for state {list(sl.state)}, action {sl.action}")
        slip_of[key] = sl
    return goal_of, slip_of


def _build_sparse(config: ScenarioConfig, arena: Arena, timing: str | None) -> Scenario:
    """:func:`build_model`'s dynamics on successor lists (the intended move first, then a slip's other cell)."""
    from causalnav.tabular.sparse import SparseContextualMDP

    U, S, A = config.n_contexts, arena.n_states, N_ACTIONS
    goal_of, slip_of = _slips_and_goals(config, arena)
    values = sorted({config.step_reward, 0.0} | {g.reward for g in config.goals} | {g.miss_reward for g in config.goals})
    vidx = {v: j for j, v in enumerate(values)}
    R = len(values)
    K = 2 if slip_of else 1
    cells = np.array(arena.cells)
    index = np.full((arena.width + 2, arena.height + 2), -1, dtype=np.int64)  # padded: the border reads -1
    index[cells[:, 0] + 1, cells[:, 1] + 1] = np.arange(S)
    own = np.arange(S)
    move = np.empty((S, A), dtype=np.int64)
    for a in range(A):
        dx, dy = ACTION_DELTAS[a + 1]
        target = index[cells[:, 0] + 1 + dx, cells[:, 1] + 1 + dy]
        move[:, a] = np.where(target >= 0, target, own)
    succ = np.repeat(move[:, :, None], K, axis=2)
    probs = np.zeros((U, S, A, K))
    probs[:, :, :, 0] = 1.0
    for (s, a), sl in slip_of.items():
        fail = move[s, sl.failure_action - 1]
        p = np.asarray(sl.success_probability, dtype=float)
        if fail == move[s, a]:
            continue  # both outcomes are one cell
        succ[s, a, 1] = fail
        probs[:, s, a, 0] = p
        probs[:, s, a, 1] = 1.0 - p
    goal_idx = np.array(sorted(goal_of), dtype=np.int64)
    absorbing = np.zeros(S, dtype=bool)
    absorbing[goal_idx] = True
    succ[goal_idx] = goal_idx[:, None, None]
    probs[:, goal_idx] = 0.0
    probs[:, goal_idx, :, 0] = 1.0
    reward_probs = np.zeros((U, S, A, K, R))
    reward_probs[..., vidx[config.step_reward]] = 1.0
    for g_state, g in goal_of.items():
        enters = succ == g_state  # (S, A, K)
        hit = np.asarray(g.hit_probability, dtype=float)
        reward_probs[:, enters] = 0.0
        reward_probs[:, enters, vidx[g.reward]] += hit[:, None]
        reward_probs[:, enters, vidx[g.miss_reward]] += 1.0 - hit[:, None]
    reward_probs[:, goal_idx] = 0.0
    reward_probs[:, goal_idx, :, :, vidx[0.0]] = 1.0
    start = np.zeros(S)
    start[arena.state_index(arena.start)] = 1.0
    model = SparseContextualMDP(succ=succ, probs=probs, reward_values=np.asarray(values, dtype=float), reward_probs=reward_probs,
                                rho=np.asarray(config.context_prior, dtype=float), start=start, gamma=config.gamma,
                                absorbing=absorbing, timing=timing or config.context_timing)
    return Scenario(config=config, arena=arena, model=model, goal_states=tuple(sorted(goal_of)))


def per_context_optimal_policies(model: ContextualMDP) -> np.ndarray:
    """Greedy optimal action per context from value iteration on each context's MDP, shape (U, S)."""
    from causalnav.tabular.sparse import SparseContextualMDP, per_context_optimal_policies_sparse

    if isinstance(model, SparseContextualMDP):
        return per_context_optimal_policies_sparse(model)
    r_u = model.expected_reward()
    return np.stack([value_iteration(model.P[u], r_u[u], model.gamma).policy for u in range(model.n_contexts)])
