"""The discretiser: positions to cells, continuous rollouts to ``(s, a, s', r)``, and the Monte Carlo lifted model.

Lifting rule (macro-steps, :func:`lift_macro_steps`): a record's ``s`` is the cell
containing the robot's position when the macro-action is issued, ``a`` the macro-action,
``s'`` the cell containing the position at the end of the settle phase, ``r`` the payout
of the task rules at ``s'``. "Containing" means ``round(position / cell_size)``: the
cell whose centre is nearest, which is the cell the robot is in (its centre cannot enter
a wall cell, the radius being under half a cell). A macro-step whose end lies more than
``centre_tolerance`` from that centre is *off-centre*: the next macro-step does not start
exactly where the lifted model assumes, and :func:`off_centre_rate` reports how often.

Continuous paths (:func:`lift_path`): a record each time the robot's cell changes,
``s`` the cell left, ``s'`` the cell entered, ``a`` the direction of the move (a jump over
several cells within one control step, a corner included, is split into moves to neighbours through
free cells, along x whenever the rest of the way allows it), ``r`` the sum of the rewards
since ``s`` was entered; the time spent in a cell without leaving it is not a record.

The Monte Carlo lifted model (:func:`estimate_lifted_model`) is ground truth for
validation only (coverage, ``V*``, the demonstrator's planning); it is never shown to a learner.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from causalnav.sim.task import ArenaTask
from causalnav.tabular.arena import ACTION_DELTAS, N_ACTIONS, Arena, cells_of  # noqa: F401  (cells_of: imported from here by the envs)
from causalnav.tabular.demonstrator import Transitions
from causalnav.tabular.model import ContextualMDP
from causalnav.tabular.scenario import Scenario


def _check_cell_size(cell_size: float) -> float:
    """``cell_size`` as a float, or a ValueError: zero divided a position into cell -2**63, a negative one mirrored it."""
    if not (isinstance(cell_size, numbers.Real) and not isinstance(cell_size, bool) and cell_size > 0 and math.isfinite(cell_size)):
        raise ValueError(f"cell_size must be a positive finite number (metres per cell), got {cell_size!r}")
    return float(cell_size)


def _check_positions(position: np.ndarray, name: str) -> np.ndarray:
    """``position`` as a float array (N, 2) (one position (2,) becomes (1, 2)), or a ValueError naming ``name``.

    A non-finite position has no cell: NaN cast to the integer -2**63, which the path lifter then walked cell by cell.
    """
    pos = np.atleast_2d(np.asarray(position, dtype=float))
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"{name} must be positions of shape (N, 2), got shape {np.shape(position)}")
    bad = ~np.isfinite(pos).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{i}] = {pos[i].tolist()} is not finite: a position must be finite numbers (metres)")
    return pos


def _extent(arena: Arena, cell_size: float) -> str:
    """The arena's extent in words, for messages."""
    lo = -cell_size / 2
    return (f"its cells [0, 0] to [{arena.width - 1}, {arena.height - 1}] (cell_size {cell_size:g} m) span x from {lo:g} to "
            f"{(arena.width - 0.5) * cell_size:g} m and y from {lo:g} to {(arena.height - 0.5) * cell_size:g} m")


def _on_map(cells: np.ndarray, arena: Arena) -> np.ndarray:
    """Whether each cell (rows of ``[x, y]``, floats) lies within the arena's rectangle, shape (N,); NaN is not."""
    with np.errstate(invalid="ignore"):
        return (cells[:, 0] >= 0) & (cells[:, 0] < arena.width) & (cells[:, 1] >= 0) & (cells[:, 1] < arena.height)


def _state_indices(arena: Arena, pos: np.ndarray, cs: float) -> tuple[np.ndarray, np.ndarray]:
    """``(cells as floats (N, 2), state index or -1 outside every free cell (N,))`` of checked positions.

    The cells stay floats until known to lie on the map: a position far outside would overflow the integer cast.
    """
    cells = np.round(pos / cs)  # the rule of cells_of
    grid = np.full((arena.width, arena.height), -1, dtype=int)
    for i, (x, y) in enumerate(arena.cells):
        grid[x, y] = i
    inside = _on_map(cells, arena)  # a NaN (simulated positions are not checked) is outside
    out = np.full(len(cells), -1, dtype=int)
    ic = cells[inside].astype(int)
    out[inside] = grid[ic[:, 0], ic[:, 1]]
    return cells, out


def _cell_text(cell: np.ndarray) -> list:
    return [int(v) if abs(v) < 2**53 else float(v) for v in cell]


def states_of(arena: Arena, position: np.ndarray, cell_size: float) -> np.ndarray:
    """State index of the cell containing each position, shape (N,).

    Args:
        position: shape (N, 2) or (2,), metres.
        cell_size: metres, positive.

    Raises:
        ValueError: a bad ``cell_size``, a position that is not finite, or a position outside every free cell
            (the robot left the arena).
    """
    cs = _check_cell_size(cell_size)
    pos = _check_positions(position, "position")
    cells, out = _state_indices(arena, pos, cs)
    if (out < 0).any():
        i = int(np.flatnonzero(out < 0)[0])
        raise ValueError(f"position {pos[i].tolist()} lies in no free cell (cell {_cell_text(cells[i])}): the robot left the arena")
    return out


def simulated_states_of(arena: Arena, position: np.ndarray, cell_size: float) -> np.ndarray:
    """:func:`states_of` for positions the simulator produced, where one in no free cell is the physics' failure.

    Raises:
        SimulationError: the robot passed through a wall (:func:`causalnav.sim.physics.passed_through_wall`).
        ValueError: a bad ``cell_size``.
    """
    cs = _check_cell_size(cell_size)
    pos = np.atleast_2d(np.asarray(position, dtype=float))
    _, out = _state_indices(arena, pos, cs)
    if (out < 0).any():
        from causalnav.sim.physics import passed_through_wall

        raise passed_through_wall(pos[int(np.flatnonzero(out < 0)[0])])
    return out


def centre_offset(position: np.ndarray, cell_size: float) -> np.ndarray:
    """Distance from each position to its cell's centre, metres, shape (N,)."""
    p = np.atleast_2d(position)
    return np.linalg.norm(p - np.round(p / cell_size) * cell_size, axis=1)


def off_centre_rate(end_positions: np.ndarray, cell_size: float, tolerance: float) -> float:
    """Fraction of macro-steps that end further than ``tolerance`` from their cell's centre."""
    if len(end_positions) == 0:
        return 0.0
    return float(np.mean(centre_offset(end_positions, cell_size) > tolerance))


def _check_length(name: str, value, n: int, what: str) -> np.ndarray:
    a = np.asarray(value)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), one entry per {what}, got shape {a.shape}")
    return a


def _check_whole(name: str, a: np.ndarray) -> np.ndarray:
    """``a`` as ints, or a ValueError: the int cast truncated 0.5 to 0 and NaN to -2**63."""
    f = a.astype(float)
    with np.errstate(invalid="ignore"):
        bad = ~(np.isfinite(f) & (f == np.round(f)) & (np.abs(f) < 2.0**53))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{i}] = {a[i].item()!r} is not a whole number (within +-2**53)")
    return f.astype(int)


def lift_macro_steps(arena: Arena, cell_size: float, start: np.ndarray, action: np.ndarray, end: np.ndarray, reward: np.ndarray, episode: np.ndarray | None = None) -> Transitions:
    """Macro-steps to context-free records (the module's lifting rule).

    Args:
        start, end: positions, shape (N, 2). action: 0-based (``0..3``, paper action minus 1), shape (N,).
        reward: shape (N,). episode: shape (N,), whole numbers; default -1 (none).

    Raises:
        ValueError: lengths that disagree, an action outside ``0..3``, a bad ``cell_size``, or a position that
            is not finite or lies in no free cell (naming the argument).
    """
    cs = _check_cell_size(cell_size)
    act = np.asarray(action)
    if act.ndim != 1:
        raise ValueError(f"action must have shape (N,), one macro-action per step, got shape {act.shape}")
    n = len(act)
    act = _check_whole("action", act)
    if n and ((act < 0) | (act >= N_ACTIONS)).any():
        i = int(np.flatnonzero((act < 0) | (act >= N_ACTIONS))[0])
        raise ValueError(f"action[{i}] = {act[i]} is not a macro-action: actions are 0-based, 0..{N_ACTIONS - 1} (paper action minus 1)")
    st = np.asarray(start, dtype=float).reshape(-1, 2) if n == 0 and np.size(start) == 0 else _check_positions(start, "start")
    en = np.asarray(end, dtype=float).reshape(-1, 2) if n == 0 and np.size(end) == 0 else _check_positions(end, "end")
    for name, a in (("start", st), ("end", en)):
        if len(a) != n:
            raise ValueError(f"{name} has {len(a)} positions and action {n} entries: lengths must agree, one of each per macro-step")
    rew = _check_length("reward", reward, n, "macro-step").astype(float)
    ep = np.full(n, -1, dtype=int) if episode is None else _check_whole("episode", _check_length("episode", episode, n, "macro-step"))
    return Transitions(
        state=states_of(arena, st, cs) if n else np.zeros(0, int),
        action=act,
        next_state=states_of(arena, en, cs) if n else np.zeros(0, int),
        reward=rew,
        episode=ep,
    )


_DIR_TO_ACTION = {d: a - 1 for a, d in ACTION_DELTAS.items()}


def _cells_between(arena: Arena, a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells a jump from ``a`` to ``b`` within one control step passed through, one neighbour at a time.

    The route steps only towards ``b`` and only through free cells (the robot cannot have been in a
    wall), along x whenever the rest of the way can still be done so, else along y: x first, then y
    for a clear L, and a staircase where both L-shaped routes meet a wall. A slow control rate or a
    fast robot can carry it over several cells in one step: every cell in between is a record of its
    own, so that each record is a move to a neighbour, as the tabular model's actions are. Where no
    such route exists (the path crossed a wall) the route is x first, and the moves into and out of
    the wall cells give no records.
    """
    step = (1 if b[0] >= a[0] else -1, 1 if b[1] >= a[1] else -1)
    xs = range(a[0], b[0] + step[0], step[0])
    ys = range(a[1], b[1] + step[1], step[1])
    # reaches[c]: from cell c, b can be reached by steps towards it through free cells (b itself counts as free).
    reaches: dict[tuple[int, int], bool] = {}
    for x in reversed(xs):
        for y in reversed(ys):
            c = (x, y)
            if c == b:
                reaches[c] = True
            elif c != a and not arena.is_free(c):
                reaches[c] = False
            else:
                reaches[c] = reaches.get((x + step[0], y), False) or reaches.get((x, y + step[1]), False)
    cells, here = [a], a
    while here != b:
        along_x = (here[0] + step[0], here[1])
        if here[0] != b[0] and (reaches[along_x] or not reaches[here]):
            here = along_x
        else:
            here = (here[0], here[1] + step[1])
        cells.append(here)
    return cells


def lift_path(arena: Arena, cell_size: float, positions: np.ndarray, rewards: np.ndarray) -> Transitions:
    """A continuous path to records, one per change of cell (the module's rule).

    Args:
        positions: shape (T + 1, 2), the position before and after each control step.
        rewards: shape (T,), the reward of each control step.

    Raises:
        ValueError: a bad ``cell_size``, lengths that disagree, or a position that is not finite or lies outside
            the arena's cells (naming its index, the position and the arena's extent), all before any record is made.
    """
    cs = _check_cell_size(cell_size)
    pos = _check_positions(positions, "positions")
    rew = np.asarray(rewards, dtype=float)
    if len(pos) == 0:
        raise ValueError("positions must hold T + 1 positions for T rewards, got none")
    if rew.shape != (len(pos) - 1,):
        raise ValueError(f"rewards must have shape ({len(pos) - 1},), one per control step of the {len(pos)} positions "
                         f"(T + 1 positions, T rewards), got shape {rew.shape}")
    # Outside the arena the route between two cells would be walked cell by cell (a far-off position took 20 s and
    # made records of cells the robot was never in); a position there is not a path in this arena.
    c = np.round(pos / cs)  # the rule of cells_of, kept as floats until known to lie on the map
    outside = ~_on_map(c, arena)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(f"positions[{i}] = {pos[i].tolist()} lies outside the arena: {_extent(arena, cs)}")
    cells = c.astype(int)
    recs: list[tuple[int, int, int, float]] = []
    acc = 0.0
    for t in range(len(rew)):
        acc += float(rew[t])
        a, b = cells[t], cells[t + 1]
        if (a == b).all():
            continue
        path = _cells_between(arena, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])))
        for c0, c1 in zip(path[:-1], path[1:]):  # neighbours, one step apart (the route's)
            if not (arena.is_free(c0) and arena.is_free(c1)):
                continue
            recs.append((arena.state_index(c0), _DIR_TO_ACTION[(c1[0] - c0[0], c1[1] - c0[1])], arena.state_index(c1), acc))
            acc = 0.0
    arr = np.array(recs, dtype=float).reshape(-1, 4)
    return Transitions(state=arr[:, 0].astype(int), action=arr[:, 1].astype(int), next_state=arr[:, 2].astype(int), reward=arr[:, 3], episode=np.full(len(arr), -1, dtype=int))


@dataclass(frozen=True)
class LiftedModel:
    """The Monte Carlo estimate of the lifted per-context model.

    Attributes:
        scenario: the scenario with ``model`` replaced by the lifted one (ground truth).
        counts: shape (U, S, A, S), rollouts from ``s`` under ``u`` and ``a`` ending in ``s'``.
        rollouts: rollouts per (u, s, a).
        off_centre_rate: fraction of all rollouts that ended off-centre.
        calm_landing_rate: over rollouts from cells without wind, the fraction that ended in
            the designed cell (the neighbour, or ``s`` when a wall blocks the move).
    """

    scenario: Scenario
    counts: np.ndarray
    rollouts: int
    off_centre_rate: float
    calm_landing_rate: float

    @property
    def model(self) -> ContextualMDP:
        return self.scenario.model


def estimate_lifted_model(task: ArenaTask, stepper, *, rollouts: int, rng: np.random.Generator, progress=None) -> LiftedModel:
    """Monte Carlo estimate of ``P(s' | s, a, u)`` by batched macro-steps from every cell centre.

    Rewards are not sampled: given the lifted ``s'``, the payout law is the task rule's
    exact Bernoulli (:meth:`ArenaTask.reward_law`), so only the physics is estimated.

    Args:
        stepper: a :class:`causalnav.sim.macro.BatchStepper` on the task's arena.
        rollouts: per (u, s, a), from the cell's centre at rest.
        progress: optional ``callback(done, total)`` per context.
    """
    arena = task.arena
    cs = task.config.cell_size
    U, S, A = task.n_contexts, arena.n_states, 4
    free = [s for s in range(S) if not task.is_goal(s)]
    counts = np.zeros((U, S, A, S))
    calm_hits = calm_total = off = total = 0
    for u in range(U):
        s_idx = np.repeat(np.array(free), A * rollouts)
        a_idx = np.tile(np.repeat(np.arange(A), rollouts), len(free))
        cells = np.array(arena.cells, dtype=float)[s_idx]
        start = cells * cs
        deltas = np.array([ACTION_DELTAS[a] for a in (1, 2, 3, 4)], dtype=float)
        target = (cells + deltas[a_idx]) * cs
        br, gu = task.forces_batch(rng, np.full(len(s_idx), u), cells)
        end, _, _ = stepper.step(start, np.zeros_like(start), target, br, gu)
        s2 = simulated_states_of(arena, end, cs)
        np.add.at(counts, (u, s_idx, a_idx, s2), 1.0)
        off += int((centre_offset(end, cs) > task.config.centre_tolerance).sum())
        total += len(s_idx)
        windy = np.array([arena.cell_of(s) in task.wind_of for s in range(S)])
        calm = ~windy[s_idx]
        move = np.array([[arena.state_index(arena.move(arena.cell_of(s), a + 1)) for a in range(A)] for s in range(S)])
        designed = move[s_idx, a_idx]
        calm_hits += int((s2 == designed)[calm].sum())
        calm_total += int(calm.sum())
        if progress is not None:
            progress(u + 1, U)
    return LiftedModel(
        scenario=lifted_scenario(task, counts),
        counts=counts,
        rollouts=rollouts,
        off_centre_rate=off / max(total, 1),
        calm_landing_rate=calm_hits / max(calm_total, 1),
    )


def lifted_scenario(task: ArenaTask, counts: np.ndarray) -> Scenario:
    """The :class:`Scenario` whose model has the empirical kernel ``counts`` and the task's payout laws."""
    sc = task.scenario
    arena = task.arena
    U, S, A, _ = counts.shape
    values = sorted({sc.step_reward, 0.0} | {g.reward for g in sc.goals} | {g.miss_reward for g in sc.goals})
    vidx = {v: j for j, v in enumerate(values)}
    P = np.zeros((U, S, A, S))
    reward_probs = np.zeros((U, S, A, S, len(values)))
    absorbing = np.zeros(S, dtype=bool)
    for s in range(S):
        if task.is_goal(s):
            absorbing[s] = True
            P[:, s, :, s] = 1.0
            reward_probs[:, s, :, s, vidx[0.0]] = 1.0
            continue
        n = counts[:, s].sum(-1, keepdims=True)
        P[:, s] = counts[:, s] / np.maximum(n, 1.0)
        for u in range(U):
            for s2 in range(S):
                for v, p in task.reward_law(u, s2).items():
                    reward_probs[u, s, :, s2, vidx[v]] += p
    start = np.zeros(S)
    start[arena.state_index(arena.start)] = 1.0
    model = ContextualMDP(
        P=P, reward_values=np.asarray(values, dtype=float), reward_probs=reward_probs,
        rho=np.asarray(sc.context_prior, dtype=float), start=start, gamma=sc.gamma,
        absorbing=absorbing, timing=sc.context_timing,
    )
    return Scenario(config=sc, arena=arena, model=model, goal_states=tuple(sorted(task.goal_of)))


def bounds_coverage(model: ContextualMDP, intervals, arena: Arena, *, tol: float = 1e-9) -> dict:
    """How many non-goal ``(s, a)`` pairs have their interventional truth inside the bounds.

    A pair is covered when ``r_lo <= E[r | s, do(a)] <= r_hi`` and
    ``p_lo <= P(s' | s, do(a)) <= p_hi`` for every ``s'``, the truth being the
    prior-weighted lifted model.

    Returns:
        ``{"pairs": int, "covered": int, "uncovered": [[x, y, action], ...]}`` (paper actions).
    """
    P_bar, r_bar = model.marginal()
    ok_r = (intervals.r_lo - tol <= r_bar) & (r_bar <= intervals.r_hi + tol)
    ok_p = ((intervals.p_lo - tol <= P_bar) & (P_bar <= intervals.p_hi + tol)).all(-1)
    ok = ok_r & ok_p
    live = ~model.absorbing
    bad = np.argwhere(~ok & live[:, None])
    return {"pairs": int(live.sum() * model.n_actions), "covered": int((ok & live[:, None]).sum()), "uncovered": [[*map(int, arena.cell_of(s)), int(a) + 1] for s, a in bad]}
