"""Interval value iteration: exact against brute force, containing V* and Q*, and the paper's bounds beside it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import random_confounding_policy, random_contextual_mdp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from causalnav.bounds import appendix_b_q_bounds, interval_value_iteration, model_intervals, theorem1_bounds
from causalnav.bounds.value import SuccessorIntervals, as_successor_intervals, extreme_expectation, max_min_policy
from causalnav.tabular.model import policy_value, value_iteration
from causalnav.tabular.observational import exact_joints


def _random_intervals(rng, S, A, max_succ=3):
    p_lo = np.zeros((S, A, S))
    p_hi = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            k = rng.integers(1, max_succ + 1)
            succ = rng.choice(S, size=k, replace=False)
            centre = rng.dirichlet(np.ones(k))
            p_lo[s, a, succ] = np.clip(centre - rng.random(k) * 0.3, 0, 1)
            p_hi[s, a, succ] = np.clip(centre + rng.random(k) * 0.3, 0, 1)
    r_lo = rng.uniform(-1, 1, (S, A))
    r_hi = r_lo + rng.uniform(0, 1, (S, A))
    return r_lo, r_hi, p_lo, p_hi


def _vertices(lo, hi):
    """Vertices of {lo <= p <= hi, sum p = 1}: the greedy fill for every order of the successors."""
    idx = np.flatnonzero(hi > 0)
    out = set()
    for perm in itertools.permutations(idx):
        p = lo.copy()
        slack = 1 - lo.sum()
        for i in perm:
            add = min(hi[i] - lo[i], slack)
            p[i] += add
            slack -= add
        out.add(tuple(np.round(p, 12)))
    return [np.array(v) for v in out]


@pytest.mark.parametrize("seed", range(5))
def test_interval_value_iteration_matches_brute_force_over_vertex_models(seed):
    rng = np.random.default_rng(seed)
    S, A = 3, 2
    r_lo, r_hi, p_lo, p_hi = _random_intervals(rng, S, A, max_succ=3)
    vb = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, 0.8)
    verts = [[_vertices(p_lo[s, a], p_hi[s, a]) for a in range(A)] for s in range(S)]
    pairs = [(s, a) for s in range(S) for a in range(A)]
    best_hi = np.full(S, -np.inf)
    best_lo = np.full(S, np.inf)
    for choice in itertools.product(*[verts[s][a] for s, a in pairs]):
        P = np.zeros((S, A, S))
        for (s, a), p in zip(pairs, choice):
            P[s, a] = p
        # V* is monotone in r, so the extreme rewards are the endpoints.
        best_hi = np.maximum(best_hi, value_iteration(P, r_hi, 0.8).V)
        best_lo = np.minimum(best_lo, value_iteration(P, r_lo, 0.8).V)
    np.testing.assert_allclose(vb.V_hi, best_hi, atol=1e-7)
    np.testing.assert_allclose(vb.V_lo, best_lo, atol=1e-7)


def _confounded_value_bounds(seed: int, support: str):
    """A random contextual MDP (S = 5, A = 3, U = 2) and the exact value bounds from a confounding demonstrator's joints."""
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=5, A=3, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 5, 3)
    iv = model_intervals(exact_joints(model, pi), support=support)
    return model, interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, model.gamma)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from(["observed", "global"]))
def test_true_optimal_values_lie_within_the_value_bounds(seed, support):
    model, vb = _confounded_value_bounds(seed, support)
    P_bar, r_bar = model.marginal()
    opt = value_iteration(P_bar, r_bar, model.gamma)
    assert np.all(vb.V_lo <= opt.V + 1e-7) and np.all(opt.V <= vb.V_hi + 1e-7)
    assert np.all(vb.Q_lo <= opt.Q + 1e-7) and np.all(opt.Q <= vb.Q_hi + 1e-7)
    assert np.all(vb.Q_lo <= vb.Q_hi + 1e-12) and np.all(vb.V_lo <= vb.V_hi + 1e-12)
    # The paper's Theorem 1 bound is never tighter than the exact one, and is exactly its formula with
    # c(s) = 50 on the bounded state and 1 elsewhere (a hand-derived value: tests/test_bounds_levels.py).
    r_min, r_max, g = model.reward_values.min(), model.reward_values.max(), model.gamma
    lo1, hi1 = theorem1_bounds(vb, reward_min=r_min, reward_max=r_max, gamma=g, target_weight=50.0)
    assert np.all(lo1 <= vb.V_lo + 1e-9) and np.all(hi1 >= vb.V_hi - 1e-9)
    for s in range(model.n_states):
        others = [t for t in range(model.n_states) if t != s]
        assert hi1[s] == pytest.approx(vb.V_hi[s] + sum(vb.V_hi[t] - r_min / (1 - g) for t in others) / 50.0, abs=1e-9)
        assert lo1[s] == pytest.approx(vb.V_lo[s] - sum(r_max / (1 - g) - vb.V_lo[t] for t in others) / 50.0, abs=1e-9)


def test_any_model_inside_the_intervals_has_its_optimum_inside_the_bounds(rng):
    S, A = 6, 3
    r_lo, r_hi, p_lo, p_hi = _random_intervals(rng, S, A)
    vb = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, 0.9)
    verts = [[_vertices(p_lo[s, a], p_hi[s, a]) for a in range(A)] for s in range(S)]
    for _ in range(50):
        # A random feasible point: a random convex combination of every vertex of each (s, a)'s interval polytope.
        P = np.zeros((S, A, S))
        for s in range(S):
            for a in range(A):
                w = rng.dirichlet(np.ones(len(verts[s][a])))
                P[s, a] = sum(wi * v for wi, v in zip(w, verts[s][a]))
        r = r_lo + rng.random((S, A)) * (r_hi - r_lo)
        V = value_iteration(P, r, 0.9).V
        assert np.all(vb.V_lo <= V + 1e-8) and np.all(V <= vb.V_hi + 1e-8)


def test_sparse_and_successor_kernels_give_the_dense_answer(rng):
    S, A = 7, 4
    r_lo, r_hi, p_lo, p_hi = _random_intervals(rng, S, A)
    dense = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, 0.9)
    sparse = interval_value_iteration(r_lo, r_hi, sp.csr_matrix(p_lo.reshape(S * A, S)), sp.csr_matrix(p_hi.reshape(S * A, S)), 0.9)
    kernel = as_successor_intervals(p_lo, p_hi)
    listed = interval_value_iteration(r_lo, r_hi, kernel, kernel, 0.9)
    for other in (sparse, listed):
        np.testing.assert_allclose(other.V_lo, dense.V_lo, atol=1e-10)
        np.testing.assert_allclose(other.Q_hi, dense.Q_hi, atol=1e-10)


@pytest.mark.parametrize("seed", range(10))
def test_greedy_step_and_appendix_b_match_an_lp(seed):
    rng = np.random.default_rng(seed)
    S, A = 5, 2
    r_lo, r_hi, p_lo, p_hi = _random_intervals(rng, S, A, max_succ=4)
    V_lo = rng.normal(size=S)
    V_hi = V_lo + rng.random(S) * 2
    Q_lo, Q_hi = appendix_b_q_bounds(r_lo, r_hi, p_lo, p_hi, V_lo, V_hi, 0.9)
    for s in range(S):
        for a in range(A):
            bounds = list(zip(p_lo[s, a], p_hi[s, a]))
            up = linprog(-V_hi, A_eq=np.ones((1, S)), b_eq=[1.0], bounds=bounds, method="highs")
            down = linprog(V_lo, A_eq=np.ones((1, S)), b_eq=[1.0], bounds=bounds, method="highs")
            assert Q_hi[s, a] == pytest.approx(r_hi[s, a] + 0.9 * -up.fun, abs=1e-8)
            assert Q_lo[s, a] == pytest.approx(r_lo[s, a] + 0.9 * down.fun, abs=1e-8)


def test_empty_interval_simplex_is_named():
    p_lo = np.zeros((2, 1, 2))
    p_hi = np.full((2, 1, 2), 0.4)
    with pytest.raises(ValueError, match="state 0, action index 0 admit no distribution"):
        interval_value_iteration(np.zeros((2, 1)), np.zeros((2, 1)), p_lo, p_hi, 0.9)


@pytest.mark.parametrize("method", ["auto", "policy_iteration", "cached_vertex", "value_iteration", "gauss_seidel"])
def test_a_kernel_whose_last_axis_is_not_the_states_is_refused_by_every_method(method):
    """A dense kernel of shape (S, A, S + 1) gives a successor index S; the compiled solvers read and wrote past the
    value array with it (the process aborted: 'double free or corruption'), the others gave garbage or an IndexError."""
    kernel = np.full((2, 2, 3), 1 / 3)
    with pytest.raises(ValueError, match=r"successor 2 of state 0, action index 0 is not one of the 2 states .*\(2, 2, 2\)"):
        interval_value_iteration(np.zeros((2, 2)), np.ones((2, 2)), kernel, kernel, 0.9, method=method)
    listed = SuccessorIntervals(succ=np.array([[[0, 5]]]), lo=np.zeros((1, 1, 2)), hi=np.ones((1, 1, 2)))
    with pytest.raises(ValueError, match="successor 5 of state 0"):
        interval_value_iteration(np.zeros((1, 1)), np.ones((1, 1)), listed, listed, 0.9, method=method)


def test_extreme_expectation_respects_lower_bounds():
    kernel = SuccessorIntervals(succ=np.array([[[0, 1, 2]]]), lo=np.array([[[0.5, 0.0, 0.1]]]), hi=np.array([[[0.9, 1.0, 0.2]]]))
    v = np.array([0.0, 1.0, 2.0])
    # max: keep 0.5 on state 0, give the remaining 0.4 to state 2 (up to 0.2) then state 1.
    assert extreme_expectation(v, kernel, maximize=True)[0, 0] == pytest.approx(0.2 * 2 + 0.3 * 1)
    assert extreme_expectation(v, kernel, maximize=False)[0, 0] == pytest.approx(0.9 * 0 + 0.1 * 2)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from(["observed", "global"]))
def test_the_max_min_policy_is_worth_at_least_v_lo_in_the_true_model(seed, support):
    # The robust-MDP guarantee that makes a start at Q_lo safe: the greedy policy of the lower
    # bounds, evaluated in the (context-marginal) truth the learner faces, never falls below V_lo.
    model, vb = _confounded_value_bounds(seed, support)
    pi_lo = max_min_policy(vb.Q_lo)
    np.testing.assert_array_equal(pi_lo, vb.Q_lo.argmax(axis=1))
    V = policy_value(model, pi_lo)
    assert np.all(V >= vb.V_lo - 1e-7)
    assert np.all(V <= value_iteration(*model.marginal(), model.gamma).V + 1e-7)


def test_the_max_min_policy_guarantee_holds_for_every_model_inside_the_intervals(rng):
    S, A, g = 6, 3, 0.9
    r_lo, r_hi, p_lo, p_hi = _random_intervals(rng, S, A)
    vb = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, g)
    pi = max_min_policy(vb.Q_lo)
    rows = np.arange(S)
    worst_gap = np.inf
    for _ in range(50):
        P = np.zeros((S, A, S))
        for s in range(S):
            for a in range(A):
                verts = _vertices(p_lo[s, a], p_hi[s, a])
                w = rng.dirichlet(np.ones(len(verts)))
                P[s, a] = sum(wi * v for wi, v in zip(w, verts))
        r = r_lo + rng.random((S, A)) * (r_hi - r_lo)
        P_pi, r_pi = P[rows, pi], r[rows, pi]
        V = np.linalg.solve(np.eye(S) - g * P_pi, r_pi)
        worst_gap = min(worst_gap, float((V - vb.V_lo).min()))
    assert worst_gap >= -1e-8
    with pytest.raises(ValueError, match="shape"):
        max_min_policy(np.zeros(3))
