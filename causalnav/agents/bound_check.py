"""Wrong bounds: a test of the causal bounds against the learner's own TD targets, and what a learner does when it fires.

The causal bounds are valid when the demonstrator's data describe the learner's world.
A false prior, a dataset from another arena or a behaviour floor set too high gives
bounds that exclude ``Q*``; a learner that clips, caps, eliminates or shapes by them is
then trapped. :class:`BoundMonitor` detects, from the learner's own experience, the
pairs whose bounds the data contradict, and widens them to the trivial bounds.

The test. At its ``i``-th visit of ``(s, a)`` a learner forms the TD target::

    T_i = r_i + gamma * W_i(s'_i)     (T_i = r_i when s'_i is terminal)

where ``W_i`` is the learner's own bootstrap value, clipped into ``[V_lo(s'), V_hi(s')]``
(``V_lo = max_a Q_lo``, ``V_hi = max_a Q_hi``). The causal bounds come from interval
value iteration over reward and transition intervals (:mod:`causalnav.bounds.value`), so
``Q_lo(s, a) = r_lo + gamma min_p p . V_lo`` and ``Q_hi(s, a) = r_hi + gamma max_p p . V_hi``.
When those intervals contain the learner's (context-marginal) model, the hypothesis H0,
every ``W`` between ``V_lo`` and ``V_hi`` gives::

    Q_lo(s, a) <= E[T_i | past] <= Q_hi(s, a)

so ``sum_i (T_i - Q_hi)`` is a supermartingale and ``sum_i (T_i - Q_lo)`` a submartingale,
with increments in an interval of known length ``R`` (the reward span plus ``gamma``
times the spread of the value bounds, terminal states counting as 0). By the
Azuma-Hoeffding inequality, after ``n`` visits::

    P(mean(T) - Q_hi >= rad) <= exp(-2 n rad^2 / R^2)

The test runs at visit counts growing geometrically (``first``, then each about
``growth`` times the last); the ``j``-th test of a pair and side uses
``delta_j = delta / (2 S A (j + 1)(j + 2))``, so under H0 the probability that any
test of any pair ever fires is at most ``delta`` (a union bound: the ``delta_j`` sum to
``delta / (2 S A)`` per pair and side). A fired test says: the mean target is below
``Q_lo(s, a)`` ("lower": the lower bound promised more than the world gives) or above
``Q_hi(s, a)`` ("upper").

What it needs: the per-visit outcomes of a pair drawn from the learner's model given the
past (true under per-step contexts, and in the paper's reward scenario, where the history
before a goal says nothing of the context); the bounds being interval-value-iteration
bounds (Bellman-consistent), not arbitrary intervals around ``Q*``: an interval that is
tighter than its successors' bounds imply can be flagged although it contains ``Q*``.
Widening such a pair costs information, not correctness.

What it cannot see: a pair the learner never takes. A too-low upper bound on the optimal
action repels an optimistic (UCB) learner and an eliminating one, so no data on it ever
arrives; only exploration (epsilon-greedy, or the learners' ``probe`` option) can
refute it.

When it fires, the contradicted side is widened to the trivial bound
(``r_min / (1 - gamma)`` or ``r_max / (1 - gamma)``), which every value satisfies, the
contradiction is recorded, and the learner moves its estimate of the pair to the mean
target if the wrong bound held it on the other side (:meth:`BoundMonitor.restart`). The monitor never touches the learner's table or random
stream: while it does not fire, a learner's curve is exactly what it was without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

LOWER, UPPER = 0, 1
SIDES = ("lower", "upper")


@dataclass(frozen=True)
class Contradiction:
    """A bound the learner's data contradict.

    Attributes:
        state, action: the pair (0-based indices).
        side: ``"lower"`` (the targets' mean lies below ``Q_lo``) or ``"upper"`` (above ``Q_hi``).
        step: the learner's update count (1-based) at which the test fired.
        visits: visits of the pair at that test.
        mean_target: the mean TD target over those visits.
        bound: the bound the mean contradicts (before widening).
        radius: the test's confidence radius; ``|mean_target - bound| > radius``.
        episode: 1-based episode in which it fired (filled in by :func:`causalnav.agents.train`; None before).
    """

    state: int
    action: int
    side: str
    step: int
    visits: int
    mean_target: float
    bound: float
    radius: float
    episode: int | None = None

    def as_record(self) -> dict:
        """Plain data (for JSON): every field."""
        return {"state": self.state, "action": self.action, "side": self.side, "episode": self.episode, "step": self.step,
                "visits": self.visits, "mean_target": self.mean_target, "bound": self.bound, "radius": self.radius}


class BoundMonitor:
    """The Azuma-Hoeffding test of the module docstring, for one learner.

    The monitor holds the bounds the learner uses (``lo``, ``hi``: lists of S lists of A
    floats, shared with the learner and widened in place) and the value bounds
    ``vlo[s] = max_a lo[s][a]``, ``vhi[s] = max_a hi[s][a]``, kept in step.

    Args:
        lo, hi: the learner's bound tables, widened in place when a test fires.
        gamma: discount factor.
        reward_range: ``(r_min, r_max)``.
        delta: the probability, under valid bounds, that any test ever fires.
        first: visits of a pair before its first test.
        growth: ratio between successive test points.
    """

    __slots__ = ("lo", "hi", "vlo", "vhi", "gamma", "n", "total", "next_check", "tests", "alive", "found",
                 "steps", "_range", "_log_base", "_trivial", "_w_min", "_w_max", "_growth", "_A")

    def __init__(self, lo: list[list[float]], hi: list[list[float]], *, gamma: float, reward_range: tuple[float, float],
                 delta: float = 0.01, first: int = 8, growth: float = 1.25) -> None:
        if not 0.0 < delta < 1.0:
            raise ValueError(f"the bound test's delta must lie in (0, 1), got {delta}")
        if first < 1 or not growth > 1.0:
            raise ValueError(f"the bound test needs first >= 1 and growth > 1, got {first} and {growth}")
        S, A = len(lo), len(lo[0])
        self.lo, self.hi, self.gamma = lo, hi, float(gamma)
        self.vlo = [max(row) for row in lo]
        self.vhi = [max(row) for row in hi]
        r_min, r_max = (float(x) for x in reward_range)
        # W is clipped into this a-priori range (terminal successors count 0), so R is fixed before any data.
        self._w_min = min(0.0, min(self.vlo))
        self._w_max = max(0.0, max(self.vhi))
        self._range = (r_max - r_min) + self.gamma * (self._w_max - self._w_min)
        self._trivial = (r_min / (1.0 - gamma), r_max / (1.0 - gamma))
        self._log_base = math.log(2.0 * S * A / delta)
        self._growth = float(growth)
        self._A = A
        self.n = [0] * (S * A)
        self.total = [0.0] * (S * A)
        self.next_check = [int(first)] * (S * A)
        self.tests = [0] * (S * A)
        # alive[i]: sides still tested at pair i (bit LOWER, bit UPPER).
        self.alive = [3] * (S * A)
        self.found: list[Contradiction] = []
        self.steps = 0

    def target(self, r: float, s2: int, w: float, terminated: bool) -> float:
        """``r + gamma * clip(w, V_lo(s2), V_hi(s2))`` (``r`` if terminal), the tested target."""
        if terminated:
            return r
        lo, hi = self.vlo[s2], self.vhi[s2]
        w = lo if w < lo else (hi if w > hi else w)
        w = self._w_min if w < self._w_min else (self._w_max if w > self._w_max else w)
        return r + self.gamma * w

    def observe(self, s: int, a: int, r: float, s2: int, w: float, terminated: bool) -> bool:
        """Record one visit of ``(s, a)`` (``w``: the learner's bootstrap value at ``s2``); True if a bound was widened."""
        self.steps += 1
        i = s * self._A + a
        n = self.n[i] + 1
        self.n[i] = n
        self.total[i] += self.target(r, s2, w, terminated)
        if n < self.next_check[i]:
            return False
        return self._test(s, a, i, n)

    def _test(self, s: int, a: int, i: int, n: int) -> bool:
        j = self.tests[i]
        self.tests[i] = j + 1
        self.next_check[i] = max(n + 1, int(math.ceil(n * self._growth)))
        alive = self.alive[i]
        if not alive:
            return False
        radius = self._range * math.sqrt((self._log_base + math.log((j + 1) * (j + 2))) / (2.0 * n))
        mean = self.total[i] / n
        fired = False
        if alive & (1 << LOWER) and mean < self.lo[s][a] - radius:
            self._widen(s, a, i, LOWER, n, mean, radius)
            fired = True
        if alive & (1 << UPPER) and mean > self.hi[s][a] + radius:
            self._widen(s, a, i, UPPER, n, mean, radius)
            fired = True
        return fired

    def _widen(self, s: int, a: int, i: int, side: int, n: int, mean: float, radius: float) -> None:
        table = self.lo if side == LOWER else self.hi
        self.found.append(Contradiction(state=s, action=a, side=SIDES[side], step=self.steps, visits=n, mean_target=mean,
                                        bound=table[s][a], radius=radius))
        # The trivial bound holds for every value; min / max keep a wildly wrong bound from moving inwards.
        table[s][a] = min(table[s][a], self._trivial[LOWER]) if side == LOWER else max(table[s][a], self._trivial[UPPER])
        self.alive[i] &= ~(1 << side)
        self.vlo[s] = max(self.lo[s])
        self.vhi[s] = max(self.hi[s])

    def contradictions(self) -> tuple[Contradiction, ...]:
        """Every contradiction found so far, in the order found."""
        return tuple(self.found)

    def restart(self, q: float) -> float:
        """The estimate a learner continues from after the last test fired, given its current one ``q``.

        The contradicted bound held the estimate on the wrong side of the data (a
        too-low cap kept it low, a too-high floor kept it high); the estimate moves to the
        pair's mean target, the learner's own evidence, if that is further out.
        """
        c = self.found[-1]
        return max(q, c.mean_target) if c.side == "upper" else min(q, c.mean_target)


def stamp_episodes(found: tuple[Contradiction, ...], lengths: np.ndarray) -> tuple[Contradiction, ...]:
    """Fill in each contradiction's 1-based episode from the episodes' step counts (shape (E,))."""
    if not found:
        return ()
    ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    return tuple(replace(c, episode=int(np.searchsorted(ends, c.step, side="left")) + 1) for c in found)


def contradictions_array(found: tuple[Contradiction, ...]) -> np.ndarray:
    """The contradictions as an int array of shape (k, 4): state, action, side (0 lower, 1 upper), episode (1-based)."""
    rows = [(c.state, c.action, SIDES.index(c.side), -1 if c.episode is None else c.episode) for c in found]
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


def contradictions_records(arr: np.ndarray, *, cell=None) -> list[dict]:
    """Plain data from :func:`contradictions_array`'s form: ``[{state, action, side, episode}, ...]``.

    Args:
        arr: shape (k, 4).
        cell: optional map from a state index to a readable name (e.g. the arena's ``[x, y]``).
    """
    arr = np.asarray(arr, dtype=np.int64).reshape(-1, 4)
    return [{"state": cell(int(s)) if cell is not None else int(s), "action": int(a), "side": SIDES[int(side)], "episode": int(ep)}
            for s, a, side, ep in arr]
