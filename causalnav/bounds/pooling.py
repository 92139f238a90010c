"""Reward bounds pooled over the pairs that enter the same cell: prior knowledge that a payout belongs to the cell, not to the way in.

The assumption (``bounds.reward_by_entered_cell``): a move that leaves its cell is paid according
to the cell it enters and the hidden context only, ``r ~ P(r | s', u)`` for ``s' != s``, whatever
``s`` and ``a`` were (a goal pays the same from whichever side the robot comes in). Staying put
(a bump into a wall, a stalled climb) is not covered: it may pay otherwise.

Why it tightens the bounds: let ``(s, a)`` be a pair whose bounds make its arrival certain,
``P(c | s, do(a)) = 1`` for one cell ``c != s``. Then

    E[r | s, do(a)] = sum_u P(u) E[r | s' = c, u] =: rho(c),

the same number for every such pair entering ``c``. This uses ``P(u | s) = P(u)``: the causal
bounds bound the learner's ``E[r | s, do(a)]`` only when the context at a record is independent
of the state it was drawn at (a context redrawn every step, or independent (state, context)
samples; ``causalnav bounds`` warns on trajectories under one context per episode), and then
every pair's target has the same ``P(u)``. Each pair's interval contains ``rho(c)``, and so does
their intersection. A pair that observed few
demonstrator choices of ``a`` (a wide interval) borrows the narrow interval of a pair into the
same cell that the demonstrator took often: in the paper's reward scenario the red goal's
entry from ``[1, 4]`` goes from ``[0.012, 8.592]`` to the ``[0.54, 3.84]`` of its entry from
``[0, 3]``.

Validity: the intersection of intervals that all hold contains the truth; with finite-sample
intervals that hold together with probability ``1 - delta``, the pooled ones hold on the same
event, so no level is spent. Pairs whose arrival is uncertain keep their own interval (their
reward mixes several cells' payouts with a context-dependent weight).

An empty intersection means that the data contradict the assumption (or, for finite-sample
bounds, that the ``delta`` event failed): :class:`ContradictedPoolingError` names the cell and
the two pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.bounds.value import SuccessorIntervals

#: How close to 1 a lower transition bound must be for the arrival to count as certain, and how far two
#: intervals may miss each other by rounding alone (point-identified payouts computed along two paths).
CERTAIN_TOLERANCE = 1e-9


class ContradictedPoolingError(ValueError):
    """The reward intervals of two pairs entering the same cell do not overlap.

    Attributes:
        cell: the entered cell's state index.
        low_pair, high_pair: ``(s, a)`` of the pair with the highest lower bound and of the pair with
            the lowest upper bound.
        interval_low, interval_high: their intervals ``(lo, hi)``.
    """

    def __init__(self, cell: int, low_pair: tuple[int, int], interval_low: tuple[float, float],
                 high_pair: tuple[int, int], interval_high: tuple[float, float]) -> None:
        self.cell, self.low_pair, self.high_pair = cell, low_pair, high_pair
        self.interval_low, self.interval_high = interval_low, interval_high
        super().__init__(
            f"the rewards of moves into state {cell} cannot share one interval: (state {low_pair[0]}, action index {low_pair[1]}) "
            f"is bounded to [{interval_low[0]:.6g}, {interval_low[1]:.6g}] and (state {high_pair[0]}, action index "
            f"{high_pair[1]}) to [{interval_high[0]:.6g}, {interval_high[1]:.6g}], which do not overlap")


@dataclass(frozen=True)
class PooledRewards:
    """Reward intervals after pooling, and what was pooled.

    Attributes:
        r_lo, r_hi: shape (S, A), the pooled intervals (every other pair's unchanged).
        entered: shape (S, A) int, the cell a pair enters for certain, -1 where none does (uncertain
            arrival, a certain stay, a terminal state).
        narrowed: shape (S, A) bool, the pairs whose interval pooling made narrower.
    """

    r_lo: np.ndarray
    r_hi: np.ndarray
    entered: np.ndarray
    narrowed: np.ndarray


def certain_entries(p_lo: np.ndarray | SuccessorIntervals, *, terminal: np.ndarray | None = None) -> np.ndarray:
    """The cell each pair enters for certain under ``do(a)``, by its lower transition bound.

    Args:
        p_lo: lower transition bounds, dense shape (S, A, S), or a :class:`SuccessorIntervals`
            (its ``lo``, shape (S, A, K), on successor lists ``succ``).
        terminal: shape (S,) bool, absorbing states (never a pooled pair: they pay 0 by definition).

    Returns:
        shape (S, A) int: ``c`` where ``p_lo[s, a, c] >= 1`` (to :data:`CERTAIN_TOLERANCE`) and
        ``c != s``; -1 elsewhere.
    """
    if isinstance(p_lo, SuccessorIntervals):
        lo, succ = np.asarray(p_lo.lo, dtype=float), np.asarray(p_lo.succ)
    else:
        lo, succ = np.asarray(p_lo, dtype=float), None
        if lo.ndim != 3 or lo.shape[0] != lo.shape[2]:
            raise ValueError(f"p_lo must have shape (S, A, S), got {lo.shape}")
    S = lo.shape[0]
    certain = lo >= 1.0 - CERTAIN_TOLERANCE
    first = certain.argmax(axis=-1)  # the slot (dense: the state) of the certain arrival, where there is one
    if succ is not None:
        first = np.take_along_axis(succ, first[..., None], axis=-1)[..., 0]
    cell = np.where(certain.any(axis=-1), first, -1).astype(np.int64)
    cell[cell == np.arange(S)[:, None]] = -1  # a certain stay is not an entry
    if terminal is not None:
        cell[np.asarray(terminal, dtype=bool)] = -1
    return cell


def pool_entry_rewards(r_lo: np.ndarray, r_hi: np.ndarray, p_lo: np.ndarray | SuccessorIntervals, *,
                       terminal: np.ndarray | None = None) -> PooledRewards:
    """Intersect the reward intervals of the pairs that enter the same cell for certain.

    Args:
        r_lo, r_hi: shape (S, A), reward intervals (each containing ``E[r | s, do(a)]``).
        p_lo: lower transition bounds, dense (S, A, S) or :class:`SuccessorIntervals`.
        terminal: shape (S,) bool, absorbing states, left alone.

    Returns:
        :class:`PooledRewards`; every pair that enters cell ``c`` for certain gets
        ``[max lo, min hi]`` over those pairs.

    Raises:
        ContradictedPoolingError: two such pairs' intervals miss each other by more than rounding.
    """
    r_lo, r_hi = np.array(r_lo, dtype=float), np.array(r_hi, dtype=float)
    if r_lo.shape != r_hi.shape or r_lo.ndim != 2:
        raise ValueError(f"r_lo and r_hi must share a shape (S, A), got {r_lo.shape} and {r_hi.shape}")
    entered = certain_entries(p_lo, terminal=terminal)
    if entered.shape != r_lo.shape:
        raise ValueError(f"the transition bounds are for {entered.shape} pairs, the reward bounds for {r_lo.shape}")
    S = r_lo.shape[0]
    pooled = entered >= 0
    cells = entered[pooled]
    lo_of = np.full(S, -np.inf)
    hi_of = np.full(S, np.inf)
    np.maximum.at(lo_of, cells, r_lo[pooled])
    np.minimum.at(hi_of, cells, r_hi[pooled])
    empty = np.flatnonzero(lo_of > hi_of + CERTAIN_TOLERANCE * np.maximum(1.0, np.abs(hi_of)))
    if empty.size:
        c = int(empty[0])
        into = np.argwhere(entered == c)
        low = tuple(int(x) for x in into[np.argmax(r_lo[entered == c])])
        high = tuple(int(x) for x in into[np.argmin(r_hi[entered == c])])
        raise ContradictedPoolingError(c, low, (float(r_lo[low]), float(r_hi[low])), high, (float(r_lo[high]), float(r_hi[high])))
    # Intervals that miss each other by rounding only (one payout identified along two paths) keep both ends.
    lo_c, hi_c = np.minimum(lo_of, hi_of), np.maximum(lo_of, hi_of)
    new_lo, new_hi = r_lo.copy(), r_hi.copy()
    new_lo[pooled], new_hi[pooled] = lo_c[cells], hi_c[cells]
    narrowed = (new_hi - new_lo) < (r_hi - r_lo) - CERTAIN_TOLERANCE
    return PooledRewards(new_lo, new_hi, entered, narrowed)
