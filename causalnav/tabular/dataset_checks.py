"""Plausibility checks of a dataset against the config's world: faults that load cleanly but make the bounds wrong.

:func:`causalnav.tabular.dataset.validate_records` refuses what cannot be a record of the
config's world. What it lets through can still be a record of another world, or of this
one described in other conventions, and then the bounds are silently about something else:

- **swapped action labels** (a robot whose "up" is image-y-down, an enum in another
  order): every record is one arena move, so the support check passes, but each per-action
  row bounds another action. :func:`action_direction_mismatches` compares, per action, the
  direction the records that moved went with the direction the action names, over all
  states together (per pair a slip can legitimately send most records elsewhere, as at the
  paper's ``[0, 2]``, so only the aggregate is telling);
- **another reward convention** (0 per step instead of -1): every value may lie in the
  alphabet, so the alphabet check passes, but the rewards are not the ones the config's
  model pays on those transitions. :func:`model_mismatches` counts the records whose
  transition the config's model never makes, and of the others those whose reward it never
  pays there (data from another arena show up in the first count);
- **trajectories under a per-episode context**: the causal bounds assume that the context
  at a record is independent of the state it was drawn at (a context redrawn every step, or
  independent (state, context) samples). Along trajectories with one context per episode the
  demonstrator's visits depend on the context, and the bounds then bound a mixture under the
  data's ``P(u | s)`` rather than ``P(. | s, do(a))`` under the prior, which they can exclude.
  :func:`is_trajectory_data` says whether the records came as trajectories.

These are warnings, not errors: a user's config may describe their world only roughly
(the bounds use the data, the alphabet and the support, not the config's probabilities).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.tabular.arena import ACTION_DELTAS, N_ACTIONS, Arena
from causalnav.tabular.demonstrator import Transitions

#: An action is checked once this many of its records moved (fewer say little about the labels).
MIN_MOVING_RECORDS = 20


@dataclass(frozen=True)
class DirectionMismatch:
    """An action whose records mostly moved in another direction than the one it names.

    Attributes:
        action: the action, 1-based (1 up, 2 right, 3 down, 4 left).
        moved: how many of its records ended in another cell than they started in.
        own_share: the share of those that moved in the action's own direction.
        likely: the direction (as the action that names it, 1-based) most of them moved in.
        likely_share: the share that moved that way.
    """

    action: int
    moved: int
    own_share: float
    likely: int
    likely_share: float


def action_direction_mismatches(recs: Transitions, arena: Arena, *, min_moving: int = MIN_MOVING_RECORDS) -> list[DirectionMismatch]:
    """The actions whose moving records went mostly (more than half) in another direction than the action's own.

    Args:
        recs: records with 0-based actions in the paper's order (0 up, 1 right, 2 down, 3 left).
        arena: the arena the state indices refer to.
        min_moving: actions with fewer moving records are not judged.

    Returns:
        One :class:`DirectionMismatch` per such action, in action order (empty when the labels fit the moves).
    """
    cells = np.asarray(arena.cells, dtype=np.int64)  # (S, 2)
    step = cells[recs.next_state] - cells[recs.state]  # (N, 2)
    moving = (step != 0).any(1)
    deltas = np.array([ACTION_DELTAS[a + 1] for a in range(N_ACTIONS)], dtype=np.int64)  # (A, 2)
    # The direction of each move, as the action naming it, or -1 for a move of more than one cell.
    direction = np.full(len(recs), -1, dtype=np.int64)
    for b in range(N_ACTIONS):
        direction[(step == deltas[b]).all(1)] = b
    found = []
    for a in range(N_ACTIONS):
        mine = moving & (recs.action == a)
        n = int(mine.sum())
        if n < min_moving:
            continue
        counts = np.bincount(direction[mine][direction[mine] >= 0], minlength=N_ACTIONS)
        own = counts[a] / n
        if own <= 0.5:
            likely = int(np.argmax(counts))
            found.append(DirectionMismatch(action=a + 1, moved=n, own_share=float(own), likely=likely + 1,
                                           likely_share=float(counts[likely] / n)))
    return found


@dataclass(frozen=True)
class ModelMismatches:
    """Records the config's model cannot have produced.

    Attributes:
        impossible_moves: records whose transition ``(s, a, s')`` has probability 0 under every context.
        first_impossible: the index of the first such record, or -1.
        unpaid_rewards: records whose transition is possible but whose reward the model never pays on it.
        first_unpaid: the index of the first such record, or -1.
        paid_there: the rewards the model pays on the first unpaid record's transition, sorted.
    """

    impossible_moves: int
    first_impossible: int
    unpaid_rewards: int
    first_unpaid: int
    paid_there: tuple[float, ...]


def model_mismatches(recs: Transitions, model) -> ModelMismatches:
    """Count the records that the config's model never produces: a transition it never makes, a reward it never pays there.

    Args:
        recs: records with 0-based indices; every reward one of ``model.reward_values`` (the loader checked that).
        model: a :class:`causalnav.tabular.model.ContextualMDP` (kernel ``P``, shape (U, S, A, S); ``reward_probs``
            (U, S, A, S, R)) or a :class:`causalnav.tabular.sparse.SparseContextualMDP` (successor lists ``succ``
            (S, A, K), ``probs`` (U, S, A, K), ``reward_probs`` (U, S, A, K, R)).

    Returns:
        The counts, the first record of each kind, and what the model pays at the first unpaid one.
    """
    s, a, s2 = recs.state, recs.action, recs.next_state
    values = np.asarray(model.reward_values, dtype=float)
    # The loader matched every reward to the alphabet within 1e-9: the nearest value is its index.
    j = np.abs(recs.reward[:, None] - values[None, :]).argmin(1)  # (N,)
    U = model.rho.shape[0]
    u = np.arange(U)[:, None, None]
    dense = hasattr(model, "P")
    if dense:
        slots = s2[None, :, None]  # the next state itself: one slot per record
        kernel = model.P
        on = np.ones((1, len(recs), 1), dtype=bool)
    else:
        K = model.succ.shape[2]
        slots = np.arange(K)[None, None, :]
        kernel = model.probs
        on = (model.succ[s, a] == s2[:, None])[None]  # (1, N, K): the slots that hold the record's next state
    # Gathered per record, (U, N, slots), without the reward axis (large datasets on large arenas).
    reach = (kernel[u, s[None, :, None], a[None, :, None], slots] > 0) & on
    paid = reach & (model.reward_probs[u, s[None, :, None], a[None, :, None], slots, j[None, :, None]] > 0)
    possible = reach.any((0, 2))
    unpaid = possible & ~paid.any((0, 2))
    first_impossible = int(np.flatnonzero(~possible)[0]) if (~possible).any() else -1
    first_unpaid = int(np.flatnonzero(unpaid)[0]) if unpaid.any() else -1
    paid_there: tuple[float, ...] = ()
    if first_unpaid >= 0:
        i = first_unpaid
        at = reach[:, i, :]  # (U, slots)
        rp = model.reward_probs[:, s[i], a[i]]  # (U, S or K, R)
        cols = np.full(at.shape[1], s2[i]) if dense else np.arange(at.shape[1])
        pays = (rp[:, cols, :] > 0) & at[:, :, None]  # (U, slots, R)
        paid_there = tuple(float(v) for v in values[pays.any((0, 1))])
    return ModelMismatches(impossible_moves=int((~possible).sum()), first_impossible=first_impossible,
                           unpaid_rewards=int(unpaid.sum()), first_unpaid=first_unpaid, paid_there=paid_there)


#: Consecutive records that chain (one's next cell is the next one's cell) in more than this share are trajectories.
CHAINED_SHARE = 0.5


def is_trajectory_data(recs: Transitions, terminal: np.ndarray | None = None) -> bool:
    """Whether the records are trajectories rather than independent samples.

    Either some episode holds more than one record, or (a log without an ``episode`` column, read as episode -1)
    consecutive records chain: one record's next cell is the next record's cell in more than half of the
    consecutive pairs. Independent samples of the shipped demonstrators chain in 0.6-5.6 % of pairs, their
    trajectories in 98-100 %.

    Args:
        recs: records in file order.
        terminal: shape (S,) bool, the config's terminal cells, where an episode ends (pairs after one are not counted).
    """
    ep = recs.episode[recs.episode >= 0]
    if ep.size and int(np.bincount(ep).max()) > 1:
        return True
    counted = np.ones(len(recs) - 1, dtype=bool) if terminal is None else ~np.asarray(terminal, dtype=bool)[recs.next_state[:-1]]
    if counted.sum() < 20:
        return False
    return bool((recs.next_state[:-1] == recs.state[1:])[counted].mean() > CHAINED_SHARE)
