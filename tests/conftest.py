"""Shared generators of random confounded problems for the tests."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from causalnav.tabular.model import ContextualMDP

# Mutation runs (benchmarks/mutation.sh) set CAUSALNAV_HYPOTHESIS_PROFILE=mutation: the
# same examples for every mutant and no example database, so a verdict does not depend on
# what an earlier mutant's failure left behind.
settings.register_profile("mutation", derandomize=True, database=None)
settings.load_profile(os.environ.get("CAUSALNAV_HYPOTHESIS_PROFILE", "default"))


def random_contextual_mdp(rng: np.random.Generator, S: int = 4, A: int = 3, U: int = 2, R: int = 3, max_succ: int = 3, timing: str = "per_step") -> ContextualMDP:
    """A random contextual MDP whose kernels and rewards depend on the context.

    Each (s, a) has a random candidate successor set of up to ``max_succ`` states; each
    context puts its own random distribution on it (some entries may be zero).
    """
    values = np.sort(rng.choice(np.arange(-5, 11), size=R, replace=False)).astype(float)
    P = np.zeros((U, S, A, S))
    for s in range(S):
        for a in range(A):
            k = rng.integers(1, max_succ + 1)
            succ = rng.choice(S, size=k, replace=False)
            for u in range(U):
                w = rng.dirichlet(np.ones(k)) * (rng.random(k) > 0.2)
                if w.sum() == 0:
                    w[rng.integers(k)] = 1.0
                P[u, s, a, succ] = w / w.sum()
    reward_probs = rng.dirichlet(np.ones(R), size=(U, S, A, S)) * (rng.random((U, S, A, S, R)) > 0.3)
    empty = reward_probs.sum(-1) == 0
    reward_probs[empty, 0] = 1.0
    reward_probs /= reward_probs.sum(-1, keepdims=True)
    rho = rng.dirichlet(np.ones(U))
    start = np.zeros(S)
    start[0] = 1.0
    return ContextualMDP(P=P, reward_values=values, reward_probs=reward_probs, rho=rho, start=start, gamma=0.9, absorbing=np.zeros(S, dtype=bool), timing=timing)


def random_confounding_policy(rng: np.random.Generator, U: int, S: int, A: int, floor: float = 0.05) -> np.ndarray:
    """A context-aware policy with every action at probability >= ``floor`` (so observed supports are valid)."""
    pi = rng.dirichlet(np.full(A, 0.5), size=(U, S))
    return floor + (1 - A * floor) * pi


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
