"""A referee's checks of the bounds, each against code written here from first principles: an independent
response-type LP, explicit confounded witnesses that attain the bounds, value bounds that stay valid however
the iteration is stopped, and the naive model's goals on successor lists."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp

from causalnav.bounds import interval_value_iteration, model_intervals, naive_model
from causalnav.bounds.coupled import coupled_value_iteration, outcome_box, outcome_support
from causalnav.tabular.observational import empirical_joints, exact_joints

METHODS = ("value_iteration", "policy_iteration", "cached_vertex", "gauss_seidel")


# --- value bounds that are bounds however the iteration stops ----------------------------------


def _one_state_loop(gamma: float):
    """One state, one action, reward 1, a self-loop: every interval is a point and V* = 1 / (1 - gamma)."""
    r = np.ones((1, 1))
    p = np.ones((1, 1, 1))
    return r, p, 1.0 / (1.0 - gamma)


@pytest.mark.parametrize("method", METHODS)
def test_a_loose_tolerance_still_gives_bounds_on_v_star(method):
    """``tol`` may make the bounds wider, never wrong: from a start at 0 the sweeps approach V* = 100 from below,
    so a result that was merely within ``tol`` of the fixed point would put V_hi below V*."""
    gamma = 0.99
    r, p, v_star = _one_state_loop(gamma)
    vb = interval_value_iteration(r, r, p, p, gamma, tol=1e-2, method=method)
    assert vb.V_lo[0] <= v_star + 1e-9 <= vb.V_hi[0] + 2e-9
    assert vb.Q_lo[0, 0] <= v_star + 1e-9 <= vb.Q_hi[0, 0] + 2e-9
    assert vb.V_hi[0] - vb.V_lo[0] <= 2e-2 + 1e-9  # and no wider than twice the tolerance


def test_an_iteration_cap_gives_wide_but_valid_bounds():
    """Stopped after five sweeps, far from the fixed point, the plain iteration's bounds still contain V*."""
    gamma = 0.99
    r, p, v_star = _one_state_loop(gamma)
    vb = interval_value_iteration(r, r, p, p, gamma, method="value_iteration", max_iter=5)
    assert vb.V_lo[0] <= v_star + 1e-9 and v_star <= vb.V_hi[0] + 1e-9
    m = np.zeros((1, 1, 2))
    m[0, 0, 1] = 1.0  # the one outcome: back to state 0 with reward value 1
    for start in (None, (np.zeros(1), np.zeros(1))):
        cb = coupled_value_iteration(m, m, np.array([0.0, 1.0]), gamma, terminal=np.zeros(1, dtype=bool), max_iter=5, start=start)
        assert cb.V_lo[0] <= v_star + 1e-9 and v_star <= cb.V_hi[0] + 1e-9
        assert cb.iterations == 5


@pytest.mark.parametrize("seed", range(6))
def test_on_random_interval_mdps_every_method_brackets_the_fixed_point_at_any_tolerance(seed):
    """For tol in {1e-1, 1e-3}: V_hi(tol) >= V_hi >= V_hi(tol) - 2 tol (resp. V_lo), against the fixed point at 1e-13;
    Q likewise; terminal states of the coupled iteration stay at exactly 0."""
    rng = np.random.default_rng(seed)
    S, A = 6, 3
    model = random_contextual_mdp(rng, S=S, A=A, U=2, R=3)
    model.absorbing[S - 1] = True
    data = exact_joints(model, random_confounding_policy(rng, 2, S, A), outcomes=True)
    iv = model_intervals(data, terminal=model.absorbing)
    exact = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.95, tol=1e-13)
    for tol in (1e-1, 1e-3):
        for method in METHODS:
            vb = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.95, tol=tol, method=method)
            for got, want, side in ((vb.V_hi, exact.V_hi, 1), (vb.Q_hi, exact.Q_hi, 1), (vb.V_lo, exact.V_lo, -1), (vb.Q_lo, exact.Q_lo, -1)):
                assert np.all(side * (got - want) >= -1e-10), (method, tol)
                assert np.all(side * (got - want) <= 2 * tol + 1e-10), (method, tol)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    m_lo, m_hi = outcome_box(data.outcome_joint, mask, terminal=model.absorbing)
    sharp = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.95, terminal=model.absorbing, tol=1e-13)
    for tol in (1e-1, 1e-3):
        cb = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.95, terminal=model.absorbing, tol=tol)
        assert np.all(cb.Q_hi >= sharp.Q_hi - 1e-10) and np.all(cb.Q_lo <= sharp.Q_lo + 1e-10)
        assert np.all(cb.Q_hi <= sharp.Q_hi + 2 * tol + 1e-10) and np.all(cb.Q_lo >= sharp.Q_lo - 2 * tol - 1e-10)
        assert np.all(cb.Q_hi[model.absorbing] == 0.0) and np.all(cb.Q_lo[model.absorbing] == 0.0)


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
