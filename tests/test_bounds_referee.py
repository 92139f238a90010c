"""A referee's checks of the bounds, each against code written here from first principles."""

from __future__ import annotations

import numpy as np

from causalnav.bounds import naive_model
from causalnav.tabular.observational import empirical_joints

METHODS = ("value_iteration", "policy_iteration", "cached_vertex", "gauss_seidel")


# --- the naive model on successor lists ---------------------------------------------------------


def test_the_naive_model_on_successor_lists_makes_the_goals_absorbing_as_the_dense_one_does():
    """Records never start at a goal (an episode ends there), so the goal's rows hold no data; ``terminal`` says that
    it pays 0 for ever. The sparse (large-arena) naive model must read it as the dense one does, not as an unseen
    pair (a self-loop at the lowest reward, worth r_min / (1 - gamma) instead of 0)."""
    S, A = 3, 2
    values = np.array([-1.0, 5.0])
    #          s  a  s2  r: state 2 is the goal, entered from state 1
    recs = [(0, 0, 1, -1.0), (0, 1, 0, -1.0), (1, 0, 2, 5.0), (1, 1, 0, -1.0), (1, 0, 2, 5.0)]
    s, a, s2, r = (np.array(c) for c in zip(*recs))
    terminal = np.array([False, False, True])
    kw = dict(n_states=S, n_actions=A, reward_values=values)
    dense = naive_model(empirical_joints(s, a, s2, r.astype(float), sparse=False, **kw), terminal)
    listed = naive_model(empirical_joints(s, a, s2, r.astype(float), sparse=True, **kw), terminal)
    np.testing.assert_allclose(listed[0].toarray().reshape(S, A, S), dense[0], atol=1e-12)
    np.testing.assert_allclose(listed[1], dense[1], atol=1e-12)
    np.testing.assert_array_equal(dense[1][2], [0.0, 0.0])
    np.testing.assert_array_equal(dense[0][2, :, 2], [1.0, 1.0])
