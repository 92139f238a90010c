"""The learner registry: one row per learner, read by the agents factory, the configs, the experiments and the figures.

Adding a learner is one class (in :mod:`causalnav.agents.learners` or a module of its
own) plus one row of :data:`LEARNERS`. Nothing else names learners: configs validate
``learning.methods`` against this table, the trial runner builds agents through
:func:`make_agent`, and the comparisons and figures pair each causal learner with its
``baseline``.

The row order is part of the seeding: a learner's agent generator is derived from its
index here (``causalnav.experiments.trials``), so new rows go at the end.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from causalnav.agents.bound_learners import (
    BOUCBQLearning,
    CBCEQLearning,
    CBECBUCBQLearning,
    CBEQLearning,
    CBEUCBQLearning,
    SHUCBQLearning,
    SRCBCQLearning,
)
from causalnav.agents.hyper import QLearningHyper, UCBQHyper
from causalnav.agents.learners import CBCQLearning, CBUCBQLearning, QLearning, UCBQLearning
from causalnav.agents.training import Agent


@dataclass(frozen=True)
class LearnerSpec:
    """One registered learner.

    Attributes:
        name: the id used in configs, file names and ``summary.json``.
        cls: the learner class; its constructor takes keyword arguments among
            ``n_states, n_actions, gamma, hyper, rng, reward_range, q_bounds``.
        hyper_type: the hyperparameter dataclass it takes.
        hyper_field: the ``[learning]`` table holding its hyperparameters (``"q"`` or ``"ucb"``).
        baseline: for a learner that uses the causal bounds, the context-blind learner it
            is compared against (same hyperparameter family); None for a baseline.
        label: a short name for figures and tables.
    """

    name: str
    cls: type
    hyper_type: type
    hyper_field: str
    baseline: str | None
    label: str

    @property
    def needs_bounds(self) -> bool:
        """Whether the learner takes the causal bounds ``q_bounds = (Q_lo, Q_hi)``."""
        return "q_bounds" in inspect.signature(self.cls).parameters


LEARNERS: dict[str, LearnerSpec] = {
    spec.name: spec
    for spec in (
        LearnerSpec("q", QLearning, QLearningHyper, "q", None, "Q-learning"),
        LearnerSpec("cbc_q", CBCQLearning, QLearningHyper, "q", "q", "CBC-Q"),
        LearnerSpec("ucb_q", UCBQLearning, UCBQHyper, "ucb", None, "UCB-Q"),
        LearnerSpec("cb_ucb_q", CBUCBQLearning, UCBQHyper, "ucb", "ucb_q", "CB-UCB-Q"),
        # The same causal bounds used beyond the paper's clipping (action elimination, optimism, shaping;
        # causalnav.agents.bound_learners), each compared against the context-blind baseline of its family.
        LearnerSpec("cbe_q", CBEQLearning, QLearningHyper, "q", "q", "CBE-Q"),
        LearnerSpec("cbe_ucb_q", CBEUCBQLearning, UCBQHyper, "ucb", "ucb_q", "CBE-UCB-Q"),
        LearnerSpec("bo_ucb_q", BOUCBQLearning, UCBQHyper, "ucb", "ucb_q", "BO-UCB-Q"),
        LearnerSpec("sh_ucb_q", SHUCBQLearning, UCBQHyper, "ucb", "ucb_q", "SH-UCB-Q"),
        LearnerSpec("cbce_q", CBCEQLearning, QLearningHyper, "q", "q", "CBC-Q + elim."),
        LearnerSpec("cbe_cb_ucb_q", CBECBUCBQLearning, UCBQHyper, "ucb", "ucb_q", "CB-UCB-Q + elim."),
        # CBC-Q acting as published, reporting from a table started at Q_lo (its max-min policy first).
        LearnerSpec("sr_cbc_q", SRCBCQLearning, QLearningHyper, "q", "q", "CBC-Q + safe report"),
    )
}

#: Every registered learner, in registry (and plotting) order.
METHODS: tuple[str, ...] = tuple(LEARNERS)


def learner(name: str) -> LearnerSpec:
    """The registry row of ``name``.

    Raises:
        ValueError: an unknown name, listing the known ones.
    """
    try:
        return LEARNERS[name]
    except KeyError:
        raise ValueError(f"unknown learner {name!r}; choose from {list(METHODS)}") from None


def comparisons(methods: tuple[str, ...] | list[str]) -> list[tuple[str, str]]:
    """``(baseline, causal)`` pairs among ``methods``, in registry order: each causal learner run with its baseline run too."""
    chosen = set(methods)
    return [(s.baseline, s.name) for s in LEARNERS.values() if s.baseline is not None and s.name in chosen and s.baseline in chosen]


def make_agent(
    name: str,
    *,
    n_states: int,
    n_actions: int,
    gamma: float,
    hyper: QLearningHyper | UCBQHyper,
    q_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    reward_range: tuple[float, float],
    rng: np.random.Generator,
) -> Agent:
    """Build a registered learner by name (see :mod:`causalnav.agents` for the contract).

    Raises:
        ValueError: an unknown name, a hyperparameter object of the wrong kind, a causal
            learner without ``q_bounds``, or bounds of the wrong shape or crossing.
    """
    spec = learner(name)
    if not isinstance(hyper, spec.hyper_type):
        raise ValueError(f"learner {name!r} takes {spec.hyper_type.__name__}, got {type(hyper).__name__}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
    if spec.needs_bounds and q_bounds is None:
        raise ValueError(f"learner {name!r} needs q_bounds = (Q_lo, Q_hi) from the demonstrator's data")
    offered = dict(n_states=int(n_states), n_actions=int(n_actions), gamma=float(gamma), hyper=hyper, rng=rng,
                   reward_range=reward_range, q_bounds=q_bounds)
    accepted = inspect.signature(spec.cls).parameters
    return spec.cls(**{k: v for k, v in offered.items() if k in accepted})
