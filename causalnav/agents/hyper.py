"""Learner hyperparameters (the ``[learning.q]`` and ``[learning.ucb]`` tables of a run config); light imports only."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class BoundUseOptions:
    """How a learner that uses the causal bounds guards against wrong ones; shared by every hyperparameter family."""

    bound_check: bool = True
    """Learners that use the causal bounds: test the bounds against the learner's own transitions (an
    Azuma-Hoeffding test, :mod:`causalnav.agents.bound_check`) and widen the ones the data contradict.
    A run in which no test fires is exactly the run without the test."""
    bound_check_delta: float = 0.01
    """The probability, under valid bounds, that the bound test ever fires in a run (union bound over pairs, sides and test points)."""
    bound_check_scope: str = "all"
    """What a fired bound test widens: "all" (every bound: one refuted bound refutes their common source, and the
    learner continues as its context-blind baseline; the tests go on, so every contradicted pair is still reported)
    or "pair" (only the contradicted bound). With the demonstrator's data drawn under the wrong context prior,
    "pair" left four of eight learners trapped after 10,000 episodes and "all" none (benchmarks/bench_wrong_bounds.py)."""
    probe: float = 0.0
    """Learners that use the causal bounds: the probability, at each step, of a uniformly random action among
    all actions, eliminated ones included, so that a too-low upper bound on an action the learner avoids
    can be refuted (the bound test sees only pairs the learner takes). 0: the learner's own behaviour."""

    def _check_bound_use(self) -> None:
        if not 0.0 < self.bound_check_delta < 1.0:
            raise ValueError(f"bound_check_delta must lie in (0, 1), got {self.bound_check_delta}")
        if not 0.0 <= self.probe <= 1.0:
            raise ValueError(f"probe must lie in [0, 1], got {self.probe}")
        if self.bound_check_scope not in ("pair", "all"):
            raise ValueError(f"bound_check_scope must be 'pair' or 'all', got {self.bound_check_scope!r}")


@dataclass(frozen=True)
class QLearningHyper(BoundUseOptions):
    """Hyperparameters of Q-learning and the learners built on it (CBC-Q, CBE-Q, CBC-Q with elimination)."""

    epsilon: float = 0.1
    """Exploration rate of the epsilon-greedy behaviour policy (a uniformly random action with this probability)."""
    lr_exponent: float = 0.8
    """omega in the learning rate ``alpha_n = 1 / n**omega`` at the n-th visit of (s, a); in (0.5, 1] for convergence."""
    q_init: float = 0.0
    """Initial value of every Q(s, a). CBC-Q starts from its projection onto [Q_lo(s, a), Q_hi(s, a)] (CBE-Q onto
    [Q_lo(s, a), inf)): a start at or below every Q_lo, such as r_min / (1 - gamma), is Q_lo itself, and the
    learner's first greedy policy is then the bounds' max-min policy (causalnav.bounds.max_min_policy)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon}")
        if not 0.5 < self.lr_exponent <= 1.0:
            raise ValueError(f"lr_exponent must lie in (0.5, 1] (Robbins-Monro), got {self.lr_exponent}")
        if not math.isfinite(self.q_init):
            raise ValueError("q_init must be finite")
        self._check_bound_use()


@dataclass(frozen=True)
class UCBQHyper(BoundUseOptions):
    """Hyperparameters of discounted UCB-Q (Dong, Wang, Chen & Wang 2019) and the learners built on it (CB-UCB-Q, CBE-UCB-Q, BO-UCB-Q, SH-UCB-Q, ...)."""

    bonus_scale: float = 0.01
    """c in the bonus ``b_k = c * span * sqrt(H * iota(k) / k) / (1 - gamma)`` (Dong et al.'s c_2; theory wants c of order 1)."""
    horizon: float | None = None
    """H in the learning rate ``(H + 1) / (H + k)`` and the bonus; absent = Dong et al.'s ``ln(1 / ((1 - gamma) eps)) / ln(1 / gamma)``."""
    horizon_tolerance: float = 0.1
    """eps in Dong et al.'s horizon ``H = ln(1 / ((1 - gamma) eps)) / ln(1 / gamma)``, used when ``horizon`` is absent."""
    delta: float = 0.05
    """Failure probability delta in ``iota(k) = ln(S * A * (k + 1) * (k + 2) / delta)``."""
    running_minimum: bool = False
    """False (default): the paper's Eq. (UCBQ), one table ``Q_U`` updated from ``max_a Q_U(s', a)``.
    True: Dong et al.'s form, acting on and bootstrapping from the running minimum ``Q_hat``,
    which with noisy payouts ends below ``Q*`` unless the bonus dominates the noise."""

    def __post_init__(self) -> None:
        if self.bonus_scale < 0 or not math.isfinite(self.bonus_scale):
            raise ValueError(f"bonus_scale must be a finite number >= 0, got {self.bonus_scale}")
        if self.horizon is not None and not (self.horizon >= 1.0 and math.isfinite(self.horizon)):
            raise ValueError(f"horizon must be a finite number >= 1, got {self.horizon}")
        if not 0.0 < self.horizon_tolerance < 1.0:
            raise ValueError(f"horizon_tolerance must lie in (0, 1), got {self.horizon_tolerance}")
        if not 0.0 < self.delta < 1.0:
            raise ValueError(f"delta must lie in (0, 1), got {self.delta}")
        self._check_bound_use()

    def effective_horizon(self, gamma: float) -> float:
        """H: ``horizon`` if given, else ``ln(1 / ((1 - gamma) * horizon_tolerance)) / ln(1 / gamma)`` (at least 1)."""
        if self.horizon is not None:
            return float(self.horizon)
        return max(1.0, math.log(1.0 / ((1.0 - gamma) * self.horizon_tolerance)) / math.log(1.0 / gamma))
