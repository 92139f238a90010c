"""Scenario configuration (arena, goals, context-dependent cells) and the tabular model it builds.

A scenario is data: an ASCII map, goal payouts per context, and cells whose moves
slip per context. :func:`build_model` turns it into a :class:`ContextualMDP`.

Dynamics: a move goes to the neighbouring cell unless a wall or the border blocks it
(then the robot stays). Every step costs ``step_reward``; entering a goal instead pays
``reward`` with the goal's per-context hit probability and ``miss_reward`` otherwise.
Goals are absorbing: any action there stays, with reward 0.
"""

from __future__ import annotations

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
        U = len(self.context_prior)
        if U < 1 or abs(sum(self.context_prior) - 1.0) > 1e-9 or min(self.context_prior) < 0:
            raise ValueError(f"context_prior must be a probability vector, got {list(self.context_prior)}")
        for g in self.goals:
            if len(g.hit_probability) != U:
                raise ValueError(f"goal {g.label!r}: hit_probability has {len(g.hit_probability)} entries but there are {U} contexts")
            if not all(0 <= p <= 1 for p in g.hit_probability):
                raise ValueError(f"goal {g.label!r}: hit probabilities must lie in [0, 1]")
        for sl in self.slips:
            if len(sl.success_probability) != U:
                raise ValueError(f"slip at {list(sl.state)}: success_probability has {len(sl.success_probability)} entries but there are {U} contexts")
            if sl.action not in ACTION_DELTAS or sl.failure_action not in ACTION_DELTAS:
                raise ValueError(f"slip at {list(sl.state)}: actions are numbered 1-4")
            if not all(0 <= p <= 1 for p in sl.success_probability):
                raise ValueError(f"slip at {list(sl.state)}: probabilities must lie in [0, 1]")
        if self.context_names and len(self.context_names) != U:
            raise ValueError(f"context_names has {len(self.context_names)} entries but there are {U} contexts")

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
    goal_of: dict[int, GoalSpec] = {}
    for g in config.goals:
        for cell in arena.labelled(g.label):
            goal_of[arena.state_index(cell)] = g
    values = sorted({config.step_reward, 0.0} | {g.reward for g in config.goals} | {g.miss_reward for g in config.goals})
    vidx = {v: j for j, v in enumerate(values)}
    R = len(values)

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

    P = np.zeros((U, S, A, S))
    reward_probs = np.zeros((U, S, A, S, R))
    absorbing = np.zeros(S, dtype=bool)
    for s, cell in enumerate(arena.cells):
        if s in goal_of:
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
                    if g is None:
                        reward_probs[u, s, a, s2, vidx[config.step_reward]] = 1.0
                    else:
                        hit = g.hit_probability[u]
                        reward_probs[u, s, a, s2, vidx[g.reward]] += hit
                        reward_probs[u, s, a, s2, vidx[g.miss_reward]] += 1.0 - hit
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


def _slips_and_goals(config: ScenarioConfig, arena: Arena):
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
