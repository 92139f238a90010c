"""Learner hyperparameters and the ``[learning]`` table of a run config (light imports only: loaded by ``causalnav.config``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

MethodName = Literal["q", "cbc_q", "ucb_q", "cb_ucb_q"]

#: Every learner ``causalnav reproduce`` runs, in plotting order.
METHODS: tuple[str, ...] = ("q", "cbc_q", "ucb_q", "cb_ucb_q")

#: Caps on the learning budget: every trial keeps three curves of ``episodes`` floats in memory.
MAX_TRIALS = 10_000
MAX_EPISODE_CELLS = 10_000_000  # trials x episodes, per method


@dataclass(frozen=True)
class QLearningHyper:
    """Hyperparameters of Q-learning and CBC-Q (the causal variant always gets the baseline's values)."""

    epsilon: float = 0.1
    """Exploration rate of the epsilon-greedy behaviour policy (a uniformly random action with this probability)."""
    lr_exponent: float = 0.8
    """omega in the learning rate ``alpha_n = 1 / n**omega`` at the n-th visit of (s, a); in (0.5, 1] for convergence."""
    q_init: float = 0.0
    """Initial value of every Q(s, a). CBC-Q starts from its projection onto [Q_lo(s, a), Q_hi(s, a)]."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon}")
        if not 0.5 < self.lr_exponent <= 1.0:
            raise ValueError(f"lr_exponent must lie in (0.5, 1] (Robbins-Monro), got {self.lr_exponent}")
        if not math.isfinite(self.q_init):
            raise ValueError("q_init must be finite")


@dataclass(frozen=True)
class UCBQHyper:
    """Hyperparameters of discounted UCB-Q (Dong, Wang, Chen & Wang 2019) and CB-UCB-Q."""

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

    def effective_horizon(self, gamma: float) -> float:
        """H: ``horizon`` if given, else ``ln(1 / ((1 - gamma) * horizon_tolerance)) / ln(1 / gamma)`` (at least 1)."""
        if self.horizon is not None:
            return float(self.horizon)
        return max(1.0, math.log(1.0 / ((1.0 - gamma) * self.horizon_tolerance)) / math.log(1.0 / gamma))


@dataclass(frozen=True)
class GridConfig:
    """The small grid on which each baseline's hyperparameters were chosen (``causalnav reproduce --tune``).

    Every combination is run for the baseline alone (Q-learning, UCB-Q); the combination with
    the smallest median episodes-to-band (ties: smaller final error) wins, and the causal
    variant is then given the same values.
    """

    q_epsilon: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    """Candidate ``q.epsilon`` values."""
    q_lr_exponent: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0)
    """Candidate ``q.lr_exponent`` values."""
    ucb_bonus_scale: tuple[float, ...] = (0.0003, 0.001, 0.003, 0.01)
    """Candidate ``ucb.bonus_scale`` values."""
    ucb_horizon: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0)
    """Candidate ``ucb.horizon`` values (H)."""
    trials: int = 12
    """Trials per grid point, on seeds the measurement does not use (episodes-to-band is noisy: 6 trials mis-ranked points)."""

    def __post_init__(self) -> None:
        for name in ("q_epsilon", "q_lr_exponent", "ucb_bonus_scale", "ucb_horizon"):
            if not getattr(self, name):
                raise ValueError(f"grid.{name} must list at least one value")
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ValueError(f"grid.trials must be a positive whole number up to {MAX_TRIALS}, got {self.trials}")


@dataclass(frozen=True)
class LearningConfig:
    """How the learners are run and scored by ``causalnav reproduce``."""

    trials: int = 10
    """Independent seeded trials per method (the paper uses 10)."""
    episodes: int = 2000
    """Episodes per trial."""
    max_steps: int = 100
    """Episode length bound T: an episode is truncated after this many steps."""
    band: float = 0.1
    """Episodes-to-band: the first episode after which ``|V_hat(s0) - V*(s0)| <= band`` holds to the end."""
    methods: tuple[MethodName, ...] = METHODS  # type: ignore[assignment]
    """Which learners to run."""
    q: QLearningHyper = field(default_factory=QLearningHyper)
    """Q-learning / CBC-Q hyperparameters."""
    ucb: UCBQHyper = field(default_factory=UCBQHyper)
    """UCB-Q / CB-UCB-Q hyperparameters."""
    grid: GridConfig = field(default_factory=GridConfig)
    """Where ``q`` and ``ucb`` were chosen from (evidence, rerun with ``causalnav reproduce --tune``)."""
    tuning_note: str = ""
    """How the shipped ``q`` and ``ucb`` values were chosen, in words."""

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ValueError(f"trials must be positive, got {self.trials}")
        if self.trials > MAX_TRIALS:
            raise ValueError(f"trials = {self.trials} is over the cap {MAX_TRIALS}; run several smaller runs (each --seed gives independent trials)")
        if self.episodes < 1:
            raise ValueError(f"episodes must be positive, got {self.episodes}")
        if self.trials * self.episodes > MAX_EPISODE_CELLS:
            raise ValueError(f"trials x episodes = {self.trials * self.episodes:.3g} is over the cap {MAX_EPISODE_CELLS:.0e} (the curves are kept in memory); lower one of them")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be positive, got {self.max_steps}")
        if not (self.band > 0 and math.isfinite(self.band)):
            raise ValueError(f"band must be a finite positive number, got {self.band}")
        if not self.methods:
            raise ValueError("methods must name at least one learner")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown method {unknown[0]!r}; choose from {list(METHODS)}")
        if len(set(self.methods)) != len(self.methods):
            raise ValueError("methods lists a learner twice")
