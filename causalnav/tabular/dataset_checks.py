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


def model_mismatches(recs: Transitions, P: np.ndarray, reward_values: np.ndarray, reward_probs: np.ndarray) -> ModelMismatches:
    """Count the records that the config's model never produces: a transition it never makes, a reward it never pays there.

    Args:
        recs: records with 0-based indices.
        P: the model's kernel, shape (U, S, A, S).
        reward_values: the alphabet, shape (R,), sorted.
        reward_probs: shape (U, S, A, S, R), ``P(r = reward_values[j] | s, a, s', u)``.

    Returns:
        The counts, the first record of each kind, and what the model pays at the first unpaid one.
    """
    s, a, s2 = recs.state, recs.action, recs.next_state
    reach = P[:, s, a, s2] > 0  # (U, N)
    possible = reach.any(0)
    j = np.searchsorted(reward_values, recs.reward)
    j = np.clip(j, 0, len(reward_values) - 1)
    # The loader matched every reward to the alphabet within 1e-9; take the nearer neighbour.
    lower = np.clip(j - 1, 0, len(reward_values) - 1)
    j = np.where(np.abs(reward_values[lower] - recs.reward) < np.abs(reward_values[j] - recs.reward), lower, j)
    paid = (reach & (reward_probs[:, s, a, s2, j] > 0)).any(0)
    unpaid = possible & ~paid
    first_impossible = int(np.flatnonzero(~possible)[0]) if (~possible).any() else -1
    first_unpaid = int(np.flatnonzero(unpaid)[0]) if unpaid.any() else -1
    paid_there: tuple[float, ...] = ()
    if first_unpaid >= 0:
        i = first_unpaid
        on = (P[:, s[i], a[i], s2[i], None] > 0) & (reward_probs[:, s[i], a[i], s2[i], :] > 0)  # (U, R)
        paid_there = tuple(float(v) for v in reward_values[on.any(0)])
    return ModelMismatches(impossible_moves=int((~possible).sum()), first_impossible=first_impossible,
                           unpaid_rewards=int(unpaid.sum()), first_unpaid=first_unpaid, paid_there=paid_there)


def is_trajectory_data(recs: Transitions) -> bool:
    """Whether some episode holds more than one record (trajectories, rather than independent samples, episode -1)."""
    ep = recs.episode[recs.episode >= 0]
    return bool(ep.size) and int(np.bincount(ep).max()) > 1
