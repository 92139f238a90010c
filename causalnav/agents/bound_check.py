"""Wrong bounds: a test of the causal bounds against the learner's own experience, and what a learner does when it fires.

The causal bounds are valid when the demonstrator's data describe the learner's world.
A false prior, a dataset from another arena or a behaviour floor set too high gives
bounds that exclude ``Q*``; a learner that clips, caps, eliminates or shapes by them can
then be trapped. :class:`BoundMonitor` detects, from the transitions the learner itself
sees, the pairs whose bounds the data contradict, and widens them to the trivial bounds.

The test. At its ``i``-th visit of ``(s, a)`` the learner sees ``(r_i, s'_i)`` and
bootstraps from its own value ``w_i`` at ``s'_i``. With ``V_lo(s) = max_a Q_lo(s, a)``
and ``V_hi(s) = max_a Q_hi(s, a)`` (every value 0 at a terminal ``s'``), three targets::

    Y_i = r_i + gamma * V_hi(s'_i)                          (bootstrapped from the upper bounds)
    Z_i = r_i + gamma * V_lo(s'_i)                          (bootstrapped from the lower bounds)
    T_i = r_i + gamma * clip(w_i, V_lo(s'_i), V_hi(s'_i))   (the learner's own, held in the value bounds)

When the bounds contain ``Q*`` and ``(r_i, s'_i)`` is drawn from the learner's model given
the past, ``E[Y_i | past] >= r(s, a) + gamma E V*(s') = Q*(s, a) >= Q_lo(s, a)`` and
``E[Z_i | past] <= Q_hi(s, a)``. When moreover the bounds are interval-value-iteration
bounds over reward and transition intervals that contain the learner's model (the causal
bounds, :mod:`causalnav.bounds.value`: ``Q_lo = r_lo + gamma min_p p . V_lo``,
``Q_hi = r_hi + gamma max_p p . V_hi``), any ``w`` between ``V_lo`` and ``V_hi`` gives
``Q_lo(s, a) <= E[T_i | past] <= Q_hi(s, a)``. Call both together H0. Under H0,
``sum_i (Q_lo - Y_i)``, ``sum_i (Z_i - Q_hi)``, ``sum_i (Q_lo - T_i)`` and
``sum_i (T_i - Q_hi)`` are supermartingales with increments in intervals of known length
``R`` (the reward span plus ``gamma`` times the spread of the value bounds, terminal
states counting as 0), and by the Azuma-Hoeffding inequality, after ``n`` visits::

    P(mean(Y) <= Q_lo - rad) <= exp(-2 n rad^2 / R^2)        (likewise for the other three)

The tests run at visit counts growing geometrically (``first``, then each about
``growth`` times the last); at the ``j``-th test point of a pair each of the four uses
``delta_j = delta / (4 S A (j + 1)(j + 2))``, so under H0 the probability that any test
of any pair ever fires is at most ``delta`` (a union bound: the ``delta_j`` sum to
``delta / (4 S A)`` per pair and statistic; before the first fire every statistic uses
the original bounds). A fired test says: the world gives less at ``(s, a)`` than
``Q_lo(s, a)`` promised ("lower"), or more than ``Q_hi(s, a)`` allowed ("upper").

Why both kinds. ``Y`` and ``Z`` need only that the bounds contain ``Q*`` and blame the
pair whose bound is wrong (unless a successor's bound is wrong in the same direction),
but a loose successor bound hides a wrong bound on a self-loop: a floor held up by its
own value (measured with the demonstrator's data drawn under the swapped context prior
in the reward scenario: a floor on bumping into a wall kept the learner bumping).
``T`` catches that (the loop's value is the floor itself), but once one pair's bounds
are wrong it can also flag a valid predecessor whose bound no longer agrees with the
wrong one downstream: widening it costs information, never correctness.

What it needs: each visit's outcome drawn from the learner's (context-marginal) model
given the past: true under per-step contexts, and in the paper's reward scenario, where
the history before a goal says nothing of the context; not in general under one context
per episode (a latent MDP).

What it cannot see: a pair the learner never takes. A too-low upper bound on the
optimal action repels a greedy (UCB) learner and an eliminating one, so no data on it
arrive; only exploration (epsilon-greedy, or the learners' ``probe`` option) can refute it.

When it fires, the contradicted side (with ``scope = "all"``: every bound) is widened to the trivial bound
(``r_min / (1 - gamma)`` or ``r_max / (1 - gamma)``), which every value satisfies, the
contradiction is recorded, and after a too-low upper bound the learner moves its
estimate of the pair up to the mean of the target that fired (:meth:`BoundMonitor.restart`).
When every bound is dropped, a Q-family learner goes on from its table (Q-learning converges
from any start), and a UCB-family learner starts UCB-Q afresh (``restart_as_baseline``: its
guarantee needs an optimistic table, which wrong caps, floors or eliminations may have
lowered for good; measured with the swapped-prior data, a UCB learner that kept its table
stayed trapped in 1 to 2 of 3 trials). The
monitor never touches the learner's table or random stream: while it does not fire, a
learner's curve is exactly what it was without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from causalnav.agents.hyper import BoundUseOptions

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
        statistic: the target whose mean fired: ``"Y"``, ``"Z"`` (bootstrapped from the bounds) or ``"T"`` (from the learner's values).
        mean_target: its mean over those visits.
        bound: the bound the mean contradicts (before widening).
        radius: the test's confidence radius; ``|mean_target - bound| > radius``.
        episode: 1-based episode in which it fired (filled in by :func:`causalnav.agents.train`; None before).
    """

    state: int
    action: int
    side: str
    step: int
    visits: int
    statistic: str
    mean_target: float
    bound: float
    radius: float
    episode: int | None = None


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
        scope: what a fired test widens in the learner's tables: ``"pair"``, the
            contradicted side of that pair; ``"all"``, every bound of every pair (the bounds
            come from one source, and the data have refuted it: the learner continues as
            its context-blind baseline). Either way the tests go on against the original
            bounds, each pair and side until it is contradicted, so every contradiction is
            reported.

    Attributes:
        vlo, vhi: ``max_a`` of the learner's (possibly widened) tables, shape (S,) as lists.
        changed: the states whose bounds in the learner's tables the last fired test widened.
        first_drop: with ``scope = "all"``, whether the last fired test was the one that
            dropped the bounds (a UCB-family learner then starts afresh as its baseline).
    """

    __slots__ = ("lo", "hi", "vlo", "vhi", "_lo", "_hi", "_vlo", "_vhi", "gamma", "n", "sum_y", "sum_z", "sum_t", "next_check", "tests", "alive", "found",
                 "steps", "changed", "scope", "_dropped", "first_drop", "_range_y", "_range_z", "_range_t", "_w_min", "_w_max", "_log_base", "_trivial", "_growth", "_A")

    def __init__(self, lo: list[list[float]], hi: list[list[float]], *, gamma: float, reward_range: tuple[float, float],
                 delta: float = 0.01, first: int = 8, growth: float = 1.25, scope: str = "all") -> None:
        if scope not in ("pair", "all"):
            raise ValueError(f"the bound test's scope must be 'pair' or 'all', got {scope!r}")
        if not 0.0 < delta < 1.0:
            raise ValueError(f"the bound test's delta must lie in (0, 1), got {delta}")
        if first < 1 or not growth > 1.0:
            raise ValueError(f"the bound test needs first >= 1 and growth > 1, got {first} and {growth}")
        S, A = len(lo), len(lo[0])
        self.lo, self.hi, self.gamma = lo, hi, float(gamma)
        self.vlo = [max(row) for row in lo]
        self.vhi = [max(row) for row in hi]
        # The tested bounds: the original ones, each pair and side widened once contradicted.
        self._lo, self._hi = [list(row) for row in lo], [list(row) for row in hi]
        self._vlo, self._vhi = list(self.vlo), list(self.vhi)
        r_min, r_max = (float(x) for x in reward_range)
        span = r_max - r_min
        # Ranges of Y and Z under the original bounds (terminal successors count 0), fixed before any data.
        self._range_y = span + self.gamma * (max(0.0, max(self._vhi)) - min(0.0, min(self._vhi)))
        self._range_z = span + self.gamma * (max(0.0, max(self._vlo)) - min(0.0, min(self._vlo)))
        self._w_min, self._w_max = min(0.0, min(self._vlo)), max(0.0, max(self._vhi))
        self._range_t = span + self.gamma * (self._w_max - self._w_min)
        self._trivial = (r_min / (1.0 - gamma), r_max / (1.0 - gamma))
        self._log_base = math.log(4.0 * S * A / delta)  # two sides, two statistics per side
        self._growth = float(growth)
        self._A = A
        self.n = [0] * (S * A)
        self.sum_y = [0.0] * (S * A)
        self.sum_z = [0.0] * (S * A)
        self.sum_t = [0.0] * (S * A)
        self.next_check = [int(first)] * (S * A)
        self.tests = [0] * (S * A)
        # alive[i]: sides still tested at pair i (bit LOWER, bit UPPER).
        self.alive = [3] * (S * A)
        self.found: list[Contradiction] = []
        self.steps = 0
        self.changed: list[int] = []
        self.scope = scope
        self._dropped = False
        self.first_drop = False

    def observe(self, s: int, a: int, r: float, s2: int, w: float, terminated: bool) -> bool:
        """Record one visit of ``(s, a)``: reward ``r``, next state ``s2``, the learner's bootstrap value ``w`` at ``s2``.

        Returns:
            True if a bound was widened.
        """
        self.steps += 1
        i = s * self._A + a
        n = self.n[i] + 1
        self.n[i] = n
        if terminated:
            self.sum_y[i] += r
            self.sum_z[i] += r
            self.sum_t[i] += r
        else:
            g = self.gamma
            lo, hi = self._vlo[s2], self._vhi[s2]
            self.sum_y[i] += r + g * hi
            self.sum_z[i] += r + g * lo
            w = lo if w < lo else (hi if w > hi else w)
            w = self._w_min if w < self._w_min else (self._w_max if w > self._w_max else w)
            self.sum_t[i] += r + g * w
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
        self.first_drop = False
        scale = math.sqrt((self._log_base + math.log((j + 1) * (j + 2))) / (2.0 * n))
        fired = False
        mean_t, radius_t = self.sum_t[i] / n, self._range_t * scale
        if alive & (1 << LOWER):
            lo = self._lo[s][a]
            mean, radius = self.sum_y[i] / n, self._range_y * scale
            if mean < lo - radius:
                self._widen(s, a, i, LOWER, n, "Y", mean, radius)
                fired = True
            elif mean_t < lo - radius_t:
                self._widen(s, a, i, LOWER, n, "T", mean_t, radius_t)
                fired = True
        if alive & (1 << UPPER):
            hi = self._hi[s][a]
            mean, radius = self.sum_z[i] / n, self._range_z * scale
            if mean > hi + radius:
                self._widen(s, a, i, UPPER, n, "Z", mean, radius)
                fired = True
            elif mean_t > hi + radius_t:
                self._widen(s, a, i, UPPER, n, "T", mean_t, radius_t)
                fired = True
        return fired

    def _widen(self, s: int, a: int, i: int, side: int, n: int, statistic: str, mean: float, radius: float) -> None:
        tested = self._lo if side == LOWER else self._hi
        self.found.append(Contradiction(state=s, action=a, side=SIDES[side], step=self.steps, visits=n, statistic=statistic,
                                        mean_target=mean, bound=tested[s][a], radius=radius))
        # The trivial bound holds for every value; min / max keep a wildly wrong bound from moving inwards.
        t_lo, t_hi = self._trivial
        tested[s][a] = min(tested[s][a], t_lo) if side == LOWER else max(tested[s][a], t_hi)
        self.alive[i] &= ~(1 << side)
        self._vlo[s], self._vhi[s] = max(self._lo[s]), max(self._hi[s])
        if self.scope == "all":
            if self._dropped:
                self.changed = []  # the learner's tables were dropped at the first contradiction
                return
            self._dropped = self.first_drop = True
            for x, (lo_row, hi_row) in enumerate(zip(self.lo, self.hi)):
                lo_row[:] = [min(v, t_lo) for v in lo_row]
                hi_row[:] = [max(v, t_hi) for v in hi_row]
                self.vlo[x], self.vhi[x] = max(lo_row), max(hi_row)
            self.changed = list(range(len(self.lo)))
            return
        table = self.lo if side == LOWER else self.hi
        table[s][a] = min(table[s][a], t_lo) if side == LOWER else max(table[s][a], t_hi)
        self.vlo[s], self.vhi[s] = max(self.lo[s]), max(self.hi[s])
        self.changed = [s]

    def contradictions(self) -> tuple[Contradiction, ...]:
        """Every contradiction found so far, in the order found."""
        return tuple(self.found)

    def restart(self, q: float) -> float:
        """The estimate a learner continues from after the last test fired, given its current one ``q``.

        A too-low upper bound held the estimate below the data: it moves up to the mean of
        the target that fired. After a lower-side fire the estimate is left to its own
        updates (such a fire can be collateral, see the module docstring).
        """
        c = self.found[-1]
        return max(q, c.mean_target) if c.side == "upper" else q


def stamp_episodes(found: tuple[Contradiction, ...], lengths: np.ndarray) -> tuple[Contradiction, ...]:
    """Fill in each contradiction's 1-based episode from the episodes' step counts (shape (E,))."""
    if not found:
        return ()
    ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    return tuple(replace(c, episode=int(np.searchsorted(ends, c.step, side="left")) + 1) for c in found)


def checked_bounds(q_bounds: tuple[np.ndarray, np.ndarray], n_states: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Q_lo, Q_hi)`` as float arrays of shape (S, A), refused with the reason if misshapen, NaN or crossing."""
    lo, hi = (np.asarray(b, dtype=float) for b in q_bounds)
    if lo.shape != (n_states, n_actions) or hi.shape != (n_states, n_actions):
        raise ValueError(f"q_bounds must be two arrays of shape {(n_states, n_actions)}, got {lo.shape} and {hi.shape}")
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError("q_bounds contain NaN")
    crossed = np.argwhere(lo > hi + 1e-9)
    if crossed.size:
        s, a = crossed[0]
        raise ValueError(f"q_bounds cross at state {s}, action {a}: Q_lo = {lo[s, a]} > Q_hi = {hi[s, a]}")
    return lo, hi


class ChecksItsBounds:
    """Base of the learners that use the causal bounds and may test them: ``self._monitor`` is a :class:`BoundMonitor`, or None without the test."""

    _monitor: BoundMonitor | None
    lo: list[list[float]]
    hi: list[list[float]]
    _probe: float
    n_actions: int
    _u: Any  # the learner's stream of uniforms (``_Uniforms`` in causalnav.agents.learners), set by its base class

    def _adopt_bounds(self, q_bounds: tuple[np.ndarray, np.ndarray], *, n_states: int, n_actions: int,
                      hyper: BoundUseOptions, gamma: float,
                      reward_range: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray]:
        """Take the demonstrator's bounds; returns them checked (:func:`checked_bounds`), each shape (S, A).

        Sets ``self.lo`` and ``self.hi`` (lists of rows, which the bound test widens in place, so
        every later read sees a widened bound), the bound test ``self._monitor`` (None when
        ``hyper.bound_check`` is off or no ``reward_range`` is given: the test needs the reward
        span) and the probe rate ``self._probe`` (``hyper.probe``).
        """
        lo, hi = checked_bounds(q_bounds, n_states, n_actions)
        self.lo, self.hi = lo.tolist(), hi.tolist()
        self._monitor = None
        if hyper.bound_check and reward_range is not None:
            self._monitor = BoundMonitor(self.lo, self.hi, gamma=gamma, reward_range=reward_range,
                                         delta=hyper.bound_check_delta, scope=hyper.bound_check_scope)
        self._probe = float(hyper.probe)
        return lo, hi

    def _probed_action(self) -> int | None:
        """A uniformly random action with probability ``self._probe`` (the exploration that lets the bound test refute a bound), else None."""
        if self._probe and self._u.next() < self._probe:
            return int(self._u.next() * self.n_actions)
        return None

    def contradictions(self) -> tuple[Contradiction, ...]:
        """The bounds the learner's data contradicted, in the order found (empty without the bound test)."""
        return () if self._monitor is None else self._monitor.contradictions()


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
