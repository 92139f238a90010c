"""Finite-sample bounds hold with probability >= 1 - delta over many seeded datasets from a known model."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp

from causalnav.bounds import model_intervals, reward_bounds, transition_bounds
from causalnav.tabular.observational import empirical_joints, exact_joints


def _sample_dataset(model, pi, n_per_state, rng):
    """Independent (state, context) draws: n records per state, the context from the prior."""
    S, A = model.n_states, model.n_actions
    s = np.repeat(np.arange(S), n_per_state)
    u = rng.choice(model.n_contexts, size=s.size, p=model.rho)
    cum_pi = pi[u, s].cumsum(-1)
    a = (rng.random((s.size, 1)) > cum_pi).sum(-1)
    cum_p = model.P[u, s, a].cumsum(-1)
    s2 = (rng.random((s.size, 1)) > cum_p).sum(-1)
    cum_r = model.reward_probs[u, s, a, s2].cumsum(-1)
    r = model.reward_values[(rng.random((s.size, 1)) > cum_r).sum(-1)]
    return empirical_joints(s, a, s2, r, n_states=S, n_actions=A, reward_values=model.reward_values)


def test_coverage_of_all_bounds_at_all_states_is_at_least_one_minus_delta():
    model_rng = np.random.default_rng(7)
    model = random_contextual_mdp(model_rng, S=4, A=3, U=2, R=3)
    pi = random_confounding_policy(model_rng, 2, 4, 3)
    P_bar, r_bar = model.marginal()
    delta, trials = 0.1, 200
    covered = 0
    plug_in_covered = 0
    for t in range(trials):
        data = _sample_dataset(model, pi, 150, np.random.default_rng([7, t]))
        for d, counter in ((delta, "finite"), (None, "plug-in")):
            iv = model_intervals(data, support="global", delta=d)
            ok = (
                np.all(iv.r_lo <= r_bar + 1e-12) and np.all(r_bar <= iv.r_hi + 1e-12)
                and np.all(iv.p_lo <= P_bar + 1e-12) and np.all(P_bar <= iv.p_hi + 1e-12)
            )
            if counter == "finite":
                covered += ok
            else:
                plug_in_covered += ok
    # Under confounding the truth sits well inside Manski's interval, so this check alone would not notice a
    # missing union bound; tests/test_bounds_levels.py holds each endpoint's level and a coverage test that does.
    assert covered / trials >= 1 - delta
    # The finite-sample widening is what buys the coverage: plug-in bounds alone fail on
    # some of these datasets (181 of 200 held when measured), so the check can fail.
    assert plug_in_covered < covered


def test_finite_sample_bounds_shrink_to_the_exact_ones():
    rng = np.random.default_rng(3)
    model = random_contextual_mdp(rng, S=3, A=2, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 3, 2)
    exact = exact_joints(model, pi)
    lo_x, hi_x = reward_bounds(exact.reward_joint[0], exact.reward_values)
    widths = []
    for n in (100, 1000, 10000):
        data = _sample_dataset(model, pi, n, np.random.default_rng(n))
        lo, hi = reward_bounds(data.reward_joint[0], data.reward_values, n=int(data.counts[0]), delta=0.05)
        widths.append(float((hi - lo).sum()))
    assert widths[0] > widths[1] > widths[2]
    assert widths[2] - float((hi_x - lo_x).sum()) < 0.2 * (widths[0] - float((hi_x - lo_x).sum()))


def test_no_samples_give_the_vacuous_bounds():
    values = np.array([-1.0, 0.0, 10.0])
    lo, hi = reward_bounds(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), values, n=0, delta=0.1)
    np.testing.assert_allclose(lo, [-1, -1])
    np.testing.assert_allclose(hi, [10, 10])
    plo, phi = transition_bounds(np.array([[0.5, 0.5], [0.0, 0.0]]), n=0, delta=0.1)
    np.testing.assert_allclose(plo, 0)
    np.testing.assert_allclose(phi, 1)


def test_delta_without_n_is_refused_with_the_reason():
    with pytest.raises(ValueError, match=r"^finite-sample bounds need the sample count n together with delta$"):
        reward_bounds(np.array([[0.5, 0.5]]), np.array([0.0, 1.0]), delta=0.1)
