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
    safe = np.where(seen, p_a, 1.0)[..., None]
    P_hat = data.transition_joint / safe
    r_hat = (data.reward_joint @ data.reward_values) / safe[..., 0]
    S, A = p_a.shape
    unseen_s, unseen_a = np.nonzero(~seen)
    P_hat[unseen_s, unseen_a, :] = 0.0
    P_hat[unseen_s, unseen_a, unseen_s] = 1.0
    r_hat[unseen_s, unseen_a] = data.reward_values.min()
    return P_hat, r_hat
