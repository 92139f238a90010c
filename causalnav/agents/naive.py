"""The naive model-based baseline: plan on the confounded model as if it were causal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.tabular.model import ContextualMDP, policy_value, value_iteration


@dataclass(frozen=True)
class NaiveBaseline:
    """Value iteration on the naive estimates and what its policy really earns.

    Attributes:
        V: the naive model's optimal value, shape (S,) (the paper's black dashed line).
        policy: its greedy policy, shape (S,), 0-based actions.
        true_return: the true value of that policy in the real environment, shape (S,) (the red line).
    """

    V: np.ndarray
    policy: np.ndarray
    true_return: np.ndarray


def naive_baseline(P_hat: np.ndarray, r_hat: np.ndarray, model: ContextualMDP) -> NaiveBaseline:
    """Plan on the confounded estimates ``P_hat`` (S, A, S) = P(s' | s, a), ``r_hat`` (S, A) = E[r | s, a].

    The true return is evaluated under the model's context timing (see :func:`policy_value`).
    """
    sol = value_iteration(P_hat, r_hat, model.gamma)
    return NaiveBaseline(V=sol.V, policy=sol.policy, true_return=policy_value(model, sol.policy))
