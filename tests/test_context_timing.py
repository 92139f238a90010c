"""Context timing: what the demonstrator's trajectories converge to, and when the bounds still hold."""

from __future__ import annotations

import numpy as np

from causalnav.bounds import transition_bounds
from causalnav.experiments.config import load_run_config
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.observational import demonstrator_context_weights, empirical_joints, exact_joints, trajectory_joints
from causalnav.tabular.scenario import build_model


def test_episodic_trajectories_can_exclude_the_truth_but_per_step_ones_cannot():
    cfg = load_run_config("paper-transition")
    state, up = (0, 2), (0, 3)
    for timing in ("per_episode", "per_step"):
        sc = build_model(cfg.scenario, timing=timing)
        pi = demonstrator_policy(sc, cfg.demonstrator)
        P_bar, _ = sc.model.marginal()
        s, k = sc.state(state), sc.state(up)
        data = trajectory_joints(sc.model, pi, 50)
        lo, hi = transition_bounds(data.transition_joint[s], support="observed")
        inside = lo[0, k] <= P_bar[s, 0, k] <= hi[0, k]
        # Under u = 0 the demonstrator climbs at [0, 2]; under u = 1 it leaves. So its records
        # there are mostly u = 0, and the bounds bound the u = 0-heavy mix, not P(s' | do(a)).
        assert inside == (timing == "per_step")


def test_trajectory_joints_match_long_simulated_datasets():
    cfg = load_run_config("paper-transition")
    sc = build_model(cfg.scenario, timing="per_episode")
    pi = demonstrator_policy(sc, cfg.demonstrator)
    recs = collect(sc, pi, episodes=3000, episode_length=30, rng=np.random.default_rng(0))
    m = sc.model
    emp = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions, reward_values=m.reward_values)
    predicted = trajectory_joints(m, pi, 30)
    s = sc.state((0, 2))
    np.testing.assert_allclose(emp.transition_joint[s], predicted.transition_joint[s], atol=0.03)
    # And it is not the paper's formula with the prior.
    assert np.abs(exact_joints(m, pi).transition_joint[s] - emp.transition_joint[s]).max() > 0.1


def test_per_step_weights_are_the_prior():
    cfg = load_run_config("paper-reward")
    sc = build_model(cfg.scenario, timing="per_step")
    w = demonstrator_context_weights(sc.model, demonstrator_policy(sc, cfg.demonstrator), 50)
    np.testing.assert_allclose(w, np.broadcast_to(sc.model.rho, w.shape))
