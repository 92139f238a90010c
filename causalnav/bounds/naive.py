"""The naive, confounded baseline: ``E[r | s, a]`` and ``P(s' | s, a)`` read straight off the data, planned on as if causal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.tabular.model import ContextualMDP, policy_value, value_iteration
from causalnav.tabular.observational import ObservationalData


def naive_model(data: ObservationalData, terminal: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Conditional estimates that ignore the hidden context.

    Args:
        terminal: shape (S,) bool, absorbing states with value 0 (a reached goal): reward 0
            and a self-loop, whatever the data say (they hold no record from there).

    Returns:
        ``(P_hat (S, A, S), r_hat (S, A))``. A non-terminal pair ``(s, a)`` with no data
        gets a self-loop with the lowest reward of the alphabet, so the naive planner
        avoids what it has never seen rather than inventing an outcome.
    """
    p_a = data.action_probs()  # (S, A)
    seen = p_a > 0
    if not isinstance(data.transition_joint, np.ndarray):
        return _naive_sparse(data, p_a, seen, terminal)
    safe = np.where(seen, p_a, 1.0)[..., None]
    P_hat = data.transition_joint / safe
    r_hat = (data.reward_joint @ data.reward_values) / safe[..., 0]
    unseen_s, unseen_a = np.nonzero(~seen)
    P_hat[unseen_s, unseen_a, :] = 0.0
    P_hat[unseen_s, unseen_a, unseen_s] = 1.0
    r_hat[unseen_s, unseen_a] = data.reward_values.min()
    if terminal is not None:
        g = np.flatnonzero(np.asarray(terminal, dtype=bool))
        P_hat[g] = 0.0
        P_hat[g, :, g] = 1.0
        r_hat[g] = 0.0
    return P_hat, r_hat


def _naive_sparse(data: ObservationalData, p_a: np.ndarray, seen: np.ndarray, terminal: np.ndarray | None):
    """:func:`naive_model` for a sparse joint: ``P_hat`` as CSR (S * A, S) (row ``s * A + a``).

    Args:
        p_a, seen: shape (S, A), ``P(A = a | s)`` and where it is positive.
        terminal: shape (S,) bool or None, as in :func:`naive_model`.
    """
    import scipy.sparse as sp

    S, A = p_a.shape
    if terminal is not None:
        # A goal's rows are a self-loop paying 0 whatever the data say; as unseen pairs they would pay the
        # lowest reward for ever. Treat them as unseen below (the self-loop) and zero their reward.
        goal = np.asarray(terminal, dtype=bool)
        seen = seen & ~goal[:, None]
    tj = sp.csr_matrix(data.transition_joint)
    safe = np.where(seen, p_a, 1.0).ravel()
    P_hat = sp.diags(1.0 / safe) @ tj
    unseen = np.flatnonzero(~seen.ravel())
    if len(unseen):
        loops = sp.csr_matrix((np.ones(len(unseen)), (unseen, unseen // A)), shape=(S * A, S))
        keep = sp.diags(seen.ravel().astype(float))
        P_hat = keep @ P_hat + loops
    r_hat = (data.reward_joint @ data.reward_values) / safe.reshape(S, A)
    r_hat[~seen] = data.reward_values.min()
    if terminal is not None:
        r_hat[goal] = 0.0
    return sp.csr_matrix(P_hat), r_hat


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


def naive_baseline(data: ObservationalData, model: ContextualMDP, terminal: np.ndarray | None = None) -> NaiveBaseline:
    """Plan on :func:`naive_model` and evaluate the plan in the true ``model`` (under its context timing).

    Args:
        data: the observational joints of ``model``'s states and actions.
        model: the true contextual MDP (S states, A actions) the plan is evaluated in.
        terminal: shape (S,) bool, absorbing states (reward 0, a self-loop), as in :func:`naive_model`; None: none.

    Returns:
        the naive model's values ``V`` (S,), its greedy policy (S,) int, and that policy's true
        value ``true_return`` (S,) in ``model``.
    """
    P_hat, r_hat = naive_model(data, terminal)
    sol = value_iteration(P_hat, r_hat, model.gamma)
    return NaiveBaseline(V=sol.V, policy=sol.policy, true_return=policy_value(model, sol.policy))
