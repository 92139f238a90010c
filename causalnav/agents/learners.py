"""The paper's four tabular learners: Q-learning, CBC-Q (paper Alg. 2), discounted UCB-Q (Dong et al. 2019) and CB-UCB-Q (paper Alg. 3).

Tables are plain Python lists (one list of A floats per state): a learner touches
one (s, a) per step, and list indexing costs a fraction of a numpy scalar access,
which would dominate the loop. Every random choice comes from the one
``numpy.random.Generator`` given to the learner, read in blocks for speed.
"""

from __future__ import annotations

import math

import numpy as np

from causalnav.agents.bound_check import ChecksItsBounds
from causalnav.agents.hyper import QLearningHyper, UCBQHyper

_BLOCK = 4096  # uniforms drawn from the generator at a time


class _Uniforms:
    """A stream of U(0, 1) floats from one generator, drawn in blocks (the stream is the same whatever the block size)."""

    __slots__ = ("_rng", "_buf", "_i")

    def __init__(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng = rng
        self._buf: list[float] = []
        self._i = 0

    def next(self) -> float:
        i = self._i
        if i >= len(self._buf):
            self._buf = self._rng.random(_BLOCK).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


TIE_TOLERANCE = 1e-10
"""Entries within ``TIE_TOLERANCE * max(1, |best|)`` of a row's largest tie with it.

The bounds are computed to a sup-norm accuracy of 1e-10 (interval value iteration's
``tol``), so two actions whose bounds are mathematically equal can come out a few ulps
apart, and an exact comparison would then pick one of them every time, whichever the
round-off favours. Every learner breaks ties this way, in acting and in its report."""


def _tied_best(row: list[float]) -> list[int]:
    """Indices of the entries of ``row`` that tie with its largest (see :data:`TIE_TOLERANCE`), in order."""
    best = max(row)
    cut = best - TIE_TOLERANCE * (best if best > 1.0 else (-best if best < -1.0 else 1.0))
    return [a for a, q in enumerate(row) if q >= cut]


def _argmax_random_tie(row: list[float], u: float) -> int:
    """Index of a largest entry; ties (:data:`TIE_TOLERANCE`) broken uniformly using the uniform ``u``."""
    ties = _tied_best(row)
    return ties[0] if len(ties) == 1 else ties[int(u * len(ties))]


def greedy_action(row: list[float]) -> int:
    """The lowest index among the entries that tie with the largest of ``row`` (:data:`TIE_TOLERANCE`)."""
    return _tied_best(row)[0]


def _restarted_on_drop(learner) -> bool:
    """After a UCB-family learner's bound test fired: whether the learner is now UCB-Q on dropped bounds.

    With ``bound_check_scope = "all"`` the first fire drops every bound and the learner starts
    afresh (``restart_as_baseline``); later fires are only reported. True in both cases, so the
    caller skips the per-pair repair that applies with ``"pair"``.
    """
    monitor = learner._monitor
    if monitor.scope != "all":
        return False
    if monitor.first_drop:
        learner.restart_as_baseline()
    return True


class QLearning:
    """Tabular Q-learning with epsilon-greedy exploration (Watkins 1992; the paper's Eq. (Qlearning)).

    At the n-th visit of ``(s, a)``, with ``alpha_n = 1 / n**omega``::

        Q(s, a) <- (1 - alpha_n) Q(s, a) + alpha_n (r + gamma * max_a' Q(s', a'))

    with the bootstrap term dropped when ``s'`` is terminal. Behaviour: a uniformly random
    action with probability ``epsilon``, else a greedy one (ties broken at random).
    The value estimate is ``V_hat(s) = max_a Q(s, a)``.

    Args:
        n_states, n_actions: table size S, A.
        gamma: discount factor.
        hyper: :class:`QLearningHyper`.
        rng: the learner's only source of randomness.
    """

    name = "q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: QLearningHyper, rng: np.random.Generator) -> None:
        self.n_states, self.n_actions, self.gamma, self.hyper = n_states, n_actions, float(gamma), hyper
        self._u = _Uniforms(rng)
        self.Q: list[list[float]] = [[float(hyper.q_init)] * n_actions for _ in range(n_states)]
        self.N: list[list[int]] = [[0] * n_actions for _ in range(n_states)]
        self._omega = float(hyper.lr_exponent)
        self._eps = float(hyper.epsilon)

    def act(self, s: int) -> int:
        """Epsilon-greedy action at state ``s`` (0-based action index)."""
        nxt = self._u.next
        if nxt() < self._eps:
            return int(nxt() * self.n_actions)
        return _argmax_random_tie(self.Q[s], nxt())

    def _target(self, r: float, s2: int, terminated: bool) -> float:
        return r if terminated else r + self.gamma * max(self.Q[s2])

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        """One Q-learning step on the transition ``(s, a, r, s2)``."""
        n = self.N[s][a] + 1
        self.N[s][a] = n
        alpha = n ** -self._omega
        row = self.Q[s]
        row[a] += alpha * (self._target(r, s2, terminated) - row[a])

    def value(self, s: int) -> float:
        """``V_hat(s) = max_a Q(s, a)``."""
        return max(self.Q[s])

    def q_table(self) -> np.ndarray:
        """The current estimate, shape (S, A)."""
        return np.array(self.Q)

    def greedy_policy(self) -> np.ndarray:
        """Greedy actions, shape (S,), ties (:data:`TIE_TOLERANCE`) to the lowest index."""
        return np.array([greedy_action(row) for row in self.Q], dtype=np.int64)


class CBCQLearning(ChecksItsBounds, QLearning):
    """Causal-bound-constrained Q-learning (the paper's Algorithm 2, Eq. (Qlearning_Constrained)).

    The Q-learning step followed by the projection::

        Q(s, a) <- clip((1 - alpha_n) Q(s, a) + alpha_n (r + gamma * max_a' Q(s', a')), Q_lo(s, a), Q_hi(s, a))

    The table starts at the projection of ``q_init``, so every entry (and so every
    bootstrap target) lies in the bounds from the first step on. The most pessimistic
    start, ``q_init = r_min / (1 - gamma)`` (tuned by ``grid.q_q_init``), is ``Q_lo``: the
    first greedy policy is then the bounds' max-min policy, whose true value is at least
    ``V_lo`` (:func:`causalnav.bounds.max_min_policy`), and learning moves on from there.

    With ``hyper.bound_check`` (the default) the bounds are tested against the learner's
    own transitions and widened where the data contradict them
    (:mod:`causalnav.agents.bound_check`); a run in which no test fires is the paper's
    Algorithm 2 exactly. ``hyper.probe`` > 0 adds uniformly random actions.

    Args:
        q_bounds: ``(Q_lo, Q_hi)``, each shape (S, A), from the demonstrator's data.
        reward_range: ``(r_min, r_max)``; the bound test needs it (None: no test).
    """

    name = "cbc_q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: QLearningHyper, rng: np.random.Generator,
                 q_bounds: tuple[np.ndarray, np.ndarray], reward_range: tuple[float, float] | None = None) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, rng=rng)
        lo, hi = self._adopt_bounds(q_bounds, n_states=n_states, n_actions=n_actions, hyper=hyper, gamma=gamma,
                                    reward_range=reward_range)
        self.Q = np.clip(np.array(self.Q), lo, hi).tolist()

    def act(self, s: int) -> int:
        if (probed := self._probed_action()) is not None:
            return probed
        return super().act(s)

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        n = self.N[s][a] + 1
        self.N[s][a] = n
        alpha = n ** -self._omega
        row = self.Q[s]
        w = 0.0 if terminated else max(self.Q[s2])  # the bootstrap value of the step below, for the bound test
        q = row[a] + alpha * (self._target(r, s2, terminated) - row[a])
        lo, hi = self.lo[s][a], self.hi[s][a]
        row[a] = lo if q < lo else (hi if q > hi else q)
        if self._monitor is not None and self._monitor.observe(s, a, r, s2, w, terminated):
            row[a] = self._monitor.restart(row[a])  # the widened bound is read by the next clip


class UCBQLearning:
    """Discounted UCB-Q with Dong, Wang, Chen & Wang's (2019) rate and bonus, for rewards in ``[r_min, r_max]``.

    By default the paper's Eq. (UCBQ): one table (``Q_hat`` is ``Q``); with
    ``hyper.running_minimum`` Dong et al.'s Algorithm 1, acting on a running minimum.

    Exact update implemented, with ``span = r_max - r_min``, ``k = N(s, a)`` after
    counting the current visit, ``S, A`` the table size and ``H`` the horizon
    (``hyper.horizon``, or ``ln(1 / ((1 - gamma) eps)) / ln(1 / gamma)`` with
    ``eps = hyper.horizon_tolerance``)::

        iota(k)  = ln(S * A * (k + 1) * (k + 2) / delta)
        alpha_k  = (H + 1) / (H + k)
        b_k      = c * span * sqrt(H * iota(k) / k) / (1 - gamma)
        V_hat(s') = max_a' Q_hat(s', a')            (0 if s' is terminal)
        Q(s, a)     <- (1 - alpha_k) Q(s, a) + alpha_k (r + b_k + gamma * V_hat(s'))
        Q_hat(s, a) <- Q(s, a)                        (running_minimum = False, the default: the paper's Eq. (UCBQ))
        Q_hat(s, a) <- min(Q_hat(s, a), Q(s, a))      (running_minimum = True: Dong et al.)

    Both tables start at the largest possible return ``r_max / (1 - gamma)``, where
    Dong et al. start at ``1 / (1 - gamma)`` for rewards in [0, 1]; the bonus is
    scaled by ``span`` for the same reason (their bound is for unit-range rewards).
    Actions are greedy on ``Q_hat`` (ties broken at random), and the value estimate
    is ``V_hat(s) = max_a Q_hat(s, a)``. Since ``alpha_1 = 1``, the first visit of
    ``(s, a)`` replaces its optimistic initial value by a one-sample target.

    With noisy targets (random payouts or moves), the running minimum keeps the lowest
    value ``Q`` ever took. Both the noise of ``Q`` and the bonus scale as ``sqrt(H / k)``,
    so ``Q_hat`` stays above ``Q*`` only if ``c`` is at least of order
    ``sigma (1 - gamma) / (span sqrt(iota))`` (``sigma`` the target's standard deviation);
    with a smaller ``c``, ``Q_hat`` drifts below ``Q*`` once the optimism has worn off.

    Args:
        n_states, n_actions: table size S, A.
        gamma: discount factor.
        hyper: :class:`UCBQHyper` (the bonus scale ``c``, ``H``, ``delta``).
        reward_range: ``(r_min, r_max)`` of the environment's rewards.
        rng: the learner's only source of randomness (used for tie-breaking).
    """

    name = "ucb_q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: UCBQHyper, reward_range: tuple[float, float],
                 rng: np.random.Generator) -> None:
        r_min, r_max = (float(x) for x in reward_range)
        if not r_max > r_min:
            raise ValueError(f"reward_range must be (r_min, r_max) with r_max > r_min, got {reward_range}")
        self.n_states, self.n_actions, self.gamma, self.hyper = n_states, n_actions, float(gamma), hyper
        self._u = _Uniforms(rng)
        self.horizon = hyper.effective_horizon(gamma)
        self.span = r_max - r_min
        q0 = r_max / (1.0 - gamma)
        self._q0 = q0
        self.Q: list[list[float]] = [[q0] * n_actions for _ in range(n_states)]
        self.Q_hat: list[list[float]] = [[q0] * n_actions for _ in range(n_states)]
        self.N: list[list[int]] = [[0] * n_actions for _ in range(n_states)]
        # Constants of the bonus, hoisted out of the per-step work.
        self._bonus_coef = hyper.bonus_scale * self.span * math.sqrt(self.horizon) / (1.0 - gamma)
        self._log_sa_delta = math.log(n_states * n_actions / hyper.delta)
        # False: the paper's Eq. (UCBQ), where Q_hat is simply the current Q (one table).
        self._running_minimum = hyper.running_minimum

    def act(self, s: int) -> int:
        """Greedy action on ``Q_hat`` at state ``s``."""
        return _argmax_random_tie(self.Q_hat[s], self._u.next())

    def bonus(self, k: int) -> float:
        """``b_k`` at the k-th visit."""
        iota = self._log_sa_delta + math.log((k + 1) * (k + 2))
        return self._bonus_coef * math.sqrt(iota / k)

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        """One UCB-Q step on the transition ``(s, a, r, s2)``."""
        k = self.N[s][a] + 1
        self.N[s][a] = k
        H = self.horizon
        alpha = (H + 1.0) / (H + k)
        v_next = 0.0 if terminated else max(self.Q_hat[s2])
        q = (1.0 - alpha) * self.Q[s][a] + alpha * (r + self.bonus(k) + self.gamma * v_next)
        self.Q[s][a] = q
        row = self.Q_hat[s]
        if q < row[a] or not self._running_minimum:
            row[a] = q

    def value(self, s: int) -> float:
        """``V_hat(s) = max_a Q_hat(s, a)``."""
        return max(self.Q_hat[s])

    def restart_as_baseline(self) -> None:
        """Start UCB-Q afresh: both tables at ``r_max / (1 - gamma)``, every count at 0.

        What a UCB-family causal learner does when its bound test drops every bound
        (``bound_check_scope = "all"``): UCB-Q's guarantee rests on estimates that start
        optimistic and learn from the first visit on (``alpha_1 = 1``), and a table shaped
        by wrong caps, floors or eliminations has neither, so it goes on as UCB-Q from
        scratch. The random stream is not touched.
        """
        S, A = self.n_states, self.n_actions
        self.Q = [[self._q0] * A for _ in range(S)]
        self.Q_hat = [[self._q0] * A for _ in range(S)]
        self.N = [[0] * A for _ in range(S)]

    def q_table(self) -> np.ndarray:
        """The running-minimum upper estimate ``Q_hat`` (the paper's ``Q_U``), shape (S, A)."""
        return np.array(self.Q_hat)

    def greedy_policy(self) -> np.ndarray:
        """Greedy actions on ``Q_hat``, shape (S,), ties (:data:`TIE_TOLERANCE`) to the lowest index."""
        return np.array([greedy_action(row) for row in self.Q_hat], dtype=np.int64)


class CBUCBQLearning(ChecksItsBounds, UCBQLearning):
    """Causal-bound-aided UCB-Q (the paper's Algorithm 3, Eq. (UCBQ_constraint)).

    The UCB-Q step followed by ``Q_hat(s, a) <- min(Q_hat(s, a), Q_hi(s, a))``; ``Q_hat``
    (the paper's ``Q_U``) also starts at ``min(r_max / (1 - gamma), Q_hi)``, so it never
    exceeds the causal upper bound.

    With ``hyper.bound_check`` (the default) the bounds are tested against the learner's
    own transitions and widened where the data contradict them
    (:mod:`causalnav.agents.bound_check`); a run in which no test fires is the paper's
    Algorithm 3 exactly. ``hyper.probe`` > 0 adds uniformly random actions.

    Args:
        q_bounds: ``(Q_lo, Q_hi)``, each shape (S, A); the update uses ``Q_hi``, the bound test both.
    """

    name = "cb_ucb_q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: UCBQHyper, reward_range: tuple[float, float],
                 rng: np.random.Generator, q_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, reward_range=reward_range, rng=rng)
        _, hi = self._adopt_bounds(q_bounds, n_states=n_states, n_actions=n_actions, hyper=hyper, gamma=gamma,
                                   reward_range=reward_range)
        self.Q_hat = np.minimum(np.array(self.Q_hat), hi).tolist()

    def act(self, s: int) -> int:
        if (probed := self._probed_action()) is not None:
            return probed
        return super().act(s)

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        w = 0.0 if terminated else max(self.Q_hat[s2])  # the bootstrap value of the step below, for the bound test
        super().update(s, a, r, s2, terminated)
        row = self.Q_hat[s]
        hi = self.hi[s][a]
        if row[a] > hi:
            row[a] = hi
            if not self._running_minimum:
                self.Q[s][a] = hi  # the paper's form has one table, and the cap applies to it
        if self._monitor is not None and self._monitor.observe(s, a, r, s2, w, terminated):
            if _restarted_on_drop(self):
                return
            row[a] = self._monitor.restart(row[a])
            if not self._running_minimum:
                self.Q[s][a] = row[a]
