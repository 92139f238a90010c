"""The naive, confounded model: ``E[r | s, a]`` and ``P(s' | s, a)`` read straight off the data."""

from __future__ import annotations

import numpy as np

from causalnav.tabular.observational import ObservationalData


def naive_model(data: ObservationalData) -> tuple[np.ndarray, np.ndarray]:
    """Conditional estimates that ignore the hidden context.

    Returns:
        ``(P_hat (S, A, S), r_hat (S, A))``. A pair ``(s, a)`` with no data gets a
        self-loop with the lowest reward of the alphabet, so the naive planner avoids
        what it has never seen rather than inventing an outcome.
    """
    p_a = data.action_probs()  # (S, A)
    seen = p_a > 0
    if not isinstance(data.transition_joint, np.ndarray):
        return _naive_sparse(data, p_a, seen)
    safe = np.where(seen, p_a, 1.0)[..., None]
    P_hat = data.transition_joint / safe
    r_hat = (data.reward_joint @ data.reward_values) / safe[..., 0]
    S, A = p_a.shape
    unseen_s, unseen_a = np.nonzero(~seen)
    P_hat[unseen_s, unseen_a, :] = 0.0
    P_hat[unseen_s, unseen_a, unseen_s] = 1.0
    r_hat[unseen_s, unseen_a] = data.reward_values.min()
    return P_hat, r_hat


def _naive_sparse(data: ObservationalData, p_a: np.ndarray, seen: np.ndarray):
    """:func:`naive_model` for a sparse joint: ``P_hat`` as CSR (S * A, S) (row ``s * A + a``)."""
    import scipy.sparse as sp

    S, A = p_a.shape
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
    return sp.csr_matrix(P_hat), r_hat
