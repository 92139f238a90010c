"""Closed-form causal bounds contain the interventional truth on random confounded problems."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav.bounds import reward_bounds, transition_bounds
from causalnav.tabular.observational import exact_joints

TOL = 1e-9


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from([None, "observed"]))
def test_bounds_contain_interventional_truth(seed, support):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=4, A=3, U=3, R=3)
    pi = random_confounding_policy(rng, model.n_contexts, model.n_states, model.n_actions)
    data = exact_joints(model, pi)
    P_bar, r_bar = model.marginal()
    for s in range(model.n_states):
        lo, hi = reward_bounds(data.reward_joint[s], data.reward_values, support=support)
        assert np.all(lo <= r_bar[s] + TOL) and np.all(r_bar[s] <= hi + TOL)
        assert np.all(lo <= hi)
        plo, phi = transition_bounds(data.transition_joint[s], support=support)
        assert np.all(plo <= P_bar[s] + TOL) and np.all(P_bar[s] <= phi + TOL)
        assert np.all(plo <= phi)
        # Any distribution must fit in the box: sum lo <= 1 <= sum hi.
        assert np.all(plo.sum(-1) <= 1 + TOL) and np.all(phi.sum(-1) >= 1 - TOL)


def test_unconfounded_data_gives_bounds_around_the_conditional(rng):
    """When the policy ignores the context, E[r | a] = E[r | do(a)] and lies inside the bounds."""
    model = random_contextual_mdp(rng, S=3, A=2, U=2, R=3)
    pi = np.broadcast_to(np.array([0.3, 0.7]), (2, 3, 2)).copy()
    data = exact_joints(model, pi)
    _, r_bar = model.marginal()
    cond = data.reward_joint @ data.reward_values / data.action_probs()
    np.testing.assert_allclose(cond, r_bar, atol=1e-12)
    for s in range(model.n_states):
        for support in (None, "observed"):
            lo, hi = reward_bounds(data.reward_joint[s], data.reward_values, support=support)
            assert np.all(lo <= cond[s] + TOL) and np.all(cond[s] <= hi + TOL)
            assert np.all(lo < hi)  # confounding or not, the data cannot rule out other outcomes of untaken actions


def test_bounds_are_tight_when_the_action_is_always_taken():
    joint = np.array([[0.25, 0.75], [0.0, 0.0]])
    lo, hi = reward_bounds(joint, np.array([0.0, 1.0]))
    assert lo[0] == pytest.approx(0.75) and hi[0] == pytest.approx(0.75)
    assert lo[1] == 0.0 and hi[1] == 1.0


def test_single_observed_outcome_pins_the_transition():
    joint = np.array([[0.0, 0.6, 0.0], [0.1, 0.0, 0.3]])
    lo, hi = transition_bounds(joint, support="observed")
    np.testing.assert_allclose(lo[0], [0, 1, 0])
    np.testing.assert_allclose(hi[0], [0, 1, 0])
    np.testing.assert_allclose(lo[1], [0.1, 0, 0.3])
    np.testing.assert_allclose(hi[1], [0.7, 0, 0.9])


def test_bad_joint_is_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="sum to one"):
        reward_bounds(np.array([[0.5, 0.1]]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        transition_bounds(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="support excludes"):
        reward_bounds(np.array([[0.5, 0.5]]), np.array([0.0, 1.0]), support=np.array([True, False]))
    with pytest.raises(ValueError, match="sample count"):
        reward_bounds(np.array([[1.0]]), np.array([0.0]), delta=0.1)
