"""The paper's response-function LP against the closed form, with and without prior knowledge."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp

from causalnav.bounds import reward_bounds, transition_bounds
from causalnav.bounds.lp import InfeasiblePriorError, lp_reward_bounds, lp_transition_bounds
from causalnav.tabular.observational import exact_joints


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("support", [None, "observed"])
def test_lp_equals_closed_form_on_random_instances(seed, support):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=3, A=3, U=2, R=3, max_succ=2)
    pi = random_confounding_policy(rng, 2, 3, 3)
    data = exact_joints(model, pi)
    for s in range(model.n_states):
        lo_cf, hi_cf = reward_bounds(data.reward_joint[s], data.reward_values, support=support)
        lo_lp, hi_lp = lp_reward_bounds(data.reward_joint[s], data.reward_values, support=support)
        np.testing.assert_allclose(lo_lp, lo_cf, atol=1e-7)
        np.testing.assert_allclose(hi_lp, hi_cf, atol=1e-7)
        # Transitions under the same support as the rewards: global (every next state) or observed.
        plo_cf, phi_cf = transition_bounds(data.transition_joint[s], support=support)
        plo_lp, phi_lp = lp_transition_bounds(data.transition_joint[s], support=support)
        if support is None:
            assert (phi_cf > 0).all()  # the global support really is global
        np.testing.assert_allclose(plo_lp, plo_cf, atol=1e-7)
        np.testing.assert_allclose(phi_lp, phi_cf, atol=1e-7)


@pytest.mark.parametrize("seed", range(6))
def test_true_prior_on_another_action_does_not_tighten(seed):
    """In this causal graph a feasible prior on do(m) leaves the bounds of a != m unchanged."""
    rng = np.random.default_rng(100 + seed)
    model = random_contextual_mdp(rng, S=2, A=3, U=2, R=3, max_succ=2)
    pi = random_confounding_policy(rng, 2, 2, 3)
    data = exact_joints(model, pi)
    true_law = model.interventional_reward_distribution()  # (S, A, R)
    s, m = 0, 1
    lo_cf, hi_cf = reward_bounds(data.reward_joint[s], data.reward_values)
    lo, hi = lp_reward_bounds(data.reward_joint[s], data.reward_values, priors={m: true_law[s, m]}, state=[0, 0])
    others = [a for a in range(3) if a != m]
    np.testing.assert_allclose(lo[others], lo_cf[others], atol=1e-7)
    np.testing.assert_allclose(hi[others], hi_cf[others], atol=1e-7)
    mean_m = true_law[s, m] @ data.reward_values
    assert lo[m] == pytest.approx(mean_m, abs=1e-7) and hi[m] == pytest.approx(mean_m, abs=1e-7)


def test_prior_contradicting_the_data_names_state_and_action():
    joint = np.array([[0.4, 0.1], [0.2, 0.3]])
    values = np.array([0.0, 1.0])
    # P(r = 1 | do(a = 2)) cannot be below the observed P(a = 2, r = 1) = 0.3.
    with pytest.raises(InfeasiblePriorError, match=r"state \[1, 4\], action index 1 \(the paper's action 2\).*contradicts the data"):
        lp_reward_bounds(joint, values, priors={1: np.array([0.9, 0.1])}, state=[1, 4])
    with pytest.raises(InfeasiblePriorError, match="not a probability"):
        lp_transition_bounds(joint, priors={0: np.array([0.5, 0.6])}, state=[0, 2])


def test_lp_refuses_huge_mapping_spaces_with_advice():
    joint = np.full((4, 40), 1 / 160)
    with pytest.raises(ValueError, match="closed form"):
        lp_transition_bounds(joint)
