"""The demonstrator's records and the joints read off them: what each collection mode converges to, the alphabet
and index checks of ``empirical_joints``, and the scenario and environment details the rest relies on."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import parse_map
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.observational import empirical_joints, exact_joints, trajectory_joints
from causalnav.tabular.scenario import build_model


@pytest.fixture(scope="module")
def transition():
    cfg = load_run_config("paper-transition")
    sc = build_model(cfg.scenario)
    return sc, demonstrator_policy(sc, cfg.demonstrator)


def _joints(sc, recs):
    m = sc.model
    return empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                            reward_values=m.reward_values)


def _assert_joint_matches_this_prior_only(sc, pi, empirical, k, name, s):
    """Each entry of the empirical joint at ``s`` (from ``k`` records) within 4 binomial standard errors of the exact
    joint under the scenario's prior, and some entry outside them under a wrong prior (uniform, or always u = 1): a
    collector that ignored ``rho`` would fail, which a tolerance on the worst-case variance 1/4 did not ensure."""
    m = sc.model
    assert k >= 500, f"too few records at state {s} to test: {k}"
    exact = getattr(exact_joints(m, pi), name)[s]
    tol = 4 * np.sqrt(exact * (1 - exact) / k) + 1e-12
    np.testing.assert_array_less(np.abs(empirical - exact), tol + 1e-15)
    for wrong_prior in ([0.5, 0.5], [0.0, 1.0]):
        wrong = getattr(exact_joints(replace(m, rho=np.array(wrong_prior)), pi), name)[s]
        assert (np.abs(wrong - exact) > tol).any(), f"the test cannot tell the prior {m.rho} from {wrong_prior}"


def test_independent_draws_converge_to_the_papers_formula(transition):
    """Independent (state, context) draws: uniform over the non-goal states, the context from the prior, so the
    joints converge to ``sum_u P(. | s, a, u) pi(a | s, u) rho(u)`` at every state."""
    sc, pi = transition
    m = sc.model
    recs = collect(sc, pi, episodes=1000, episode_length=20, rng=np.random.default_rng(0), mode="independent")
    n = 1000 * 20
    assert len(recs) == n and (recs.episode == -1).all()
    assert not m.absorbing[recs.state].any()
    live = np.flatnonzero(~m.absorbing)
    freq = np.bincount(recs.state, minlength=m.n_states)[live] / n
    assert np.abs(freq - 1 / len(live)).max() <= 5 * np.sqrt((1 / len(live)) / n)
    emp = _joints(sc, recs)
    s = sc.state((0, 2))  # a state whose outcome depends on the context
    for name in ("transition_joint", "reward_joint"):
        _assert_joint_matches_this_prior_only(sc, pi, getattr(emp, name)[s], int(emp.counts[s]), name, s)


def test_per_step_trajectories_draw_the_context_from_the_prior(transition):
    sc, pi = transition
    sc = replace(sc, model=replace(sc.model, timing="per_step"))
    recs = collect(sc, pi, episodes=2000, episode_length=30, rng=np.random.default_rng(1))
    assert (np.diff(recs.episode) >= 0).all() and recs.episode.max() == 1999
    emp = _joints(sc, recs)
    s = sc.state((0, 2))
    _assert_joint_matches_this_prior_only(sc, pi, emp.transition_joint[s], int(emp.counts[s]), "transition_joint", s)
    # Every episode starts at the start cell and stops on entering a goal.
    starts = np.r_[0, np.flatnonzero(np.diff(recs.episode)) + 1]
    assert (recs.state[starts] == sc.start_state).all()
    ends = np.r_[starts[1:] - 1, len(recs) - 1]
    assert not sc.model.absorbing[recs.next_state[np.setdiff1d(np.arange(len(recs)), ends)]].any()


@pytest.mark.parametrize("sparse", [False, True])
def test_records_flag_the_end_of_each_episode_as_gymnasium_does(transition, sparse):
    # terminated: the record enters an absorbing state; truncated: the last record of an episode cut at
    # episode_length without terminating. Independent draws are one-record episodes: truncated unless terminated.
    from causalnav.tabular.demonstrator import collect_with_contexts

    sc = build_model(load_run_config("paper-transition").scenario, sparse=sparse)
    policy = transition[1]
    L = 6
    recs, ctx = collect_with_contexts(sc, policy, episodes=60, episode_length=L, rng=np.random.default_rng(4))
    for field in ("state", "action", "next_state", "episode"):
        assert np.issubdtype(getattr(recs, field).dtype, np.integer), field
    assert np.issubdtype(ctx.dtype, np.integer) and set(ctx.tolist()) == {0, 1}
    np.testing.assert_array_equal(recs.terminated, sc.model.absorbing[recs.next_state])
    cut = 0
    for k in range(60):
        rows = np.flatnonzero(recs.episode == k)
        assert rows.size and not recs.terminated[rows[:-1]].any() and not recs.truncated[rows[:-1]].any()
        last = rows[-1]
        assert recs.truncated[last] == (rows.size == L and not recs.terminated[last])
        cut += int(recs.truncated[last])
    assert 0 < cut < 60  # both endings occur, so the test can tell them apart
    ind, _ = collect_with_contexts(sc, policy, episodes=10, episode_length=10, rng=np.random.default_rng(5), mode="independent")
    np.testing.assert_array_equal(ind.truncated, ~ind.terminated)
    assert (ind.episode == -1).all()


def test_collect_rejects_an_unknown_mode(transition):
    sc, pi = transition
    with pytest.raises(ValueError, match="'trajectories' or 'independent'"):
        collect(sc, pi, episodes=1, episode_length=1, rng=np.random.default_rng(0), mode="random")


def test_unvisited_states_get_the_prior_as_their_context_mix(transition):
    """Under one context per episode a state's records mix the contexts by their visits; a state the
    demonstrator never reaches (here: goals, where episodes stop) gets the prior."""
    from causalnav.tabular.observational import demonstrator_context_weights

    sc, pi = transition
    m = replace(sc.model, timing="per_episode")
    w = demonstrator_context_weights(m, pi, 30)
    assert w.shape == (m.n_states, m.n_contexts)
    np.testing.assert_allclose(w.sum(1), 1.0)
    for g in np.flatnonzero(m.absorbing):
        np.testing.assert_allclose(w[g], m.rho)
    assert np.abs(w[sc.state((0, 2))] - m.rho).max() > 0.05  # the demonstrator's choices skew the mix there


def test_trajectory_joints_keep_the_alphabet(transition):
    sc, pi = transition
    tj = trajectory_joints(sc.model, pi, 30)
    np.testing.assert_array_equal(tj.reward_values, sc.model.reward_values)
    assert tj.counts is None
    np.testing.assert_allclose(tj.transition_joint.sum((1, 2))[~sc.model.absorbing], 1.0)


def test_empirical_joints_use_the_given_alphabet_and_count_as_integers():
    values = np.array([-1.0, 0.0, 2.0, 5.0])  # 0 and 2 never occur
    s, a, s2, r = np.array([0, 0, 1]), np.array([1, 0, 1]), np.array([1, 1, 0]), np.array([5.0, -1.0, 5.0])
    d = empirical_joints(s, a, s2, r, n_states=3, n_actions=2, reward_values=values)
    assert d.reward_joint.shape == (3, 2, 4) and d.transition_joint.shape == (3, 2, 3)
    np.testing.assert_array_equal(d.reward_values, values)
    np.testing.assert_array_equal(d.counts, [2, 1, 0])
    assert d.counts.dtype.kind == "i"
    np.testing.assert_allclose(d.reward_joint[0], [[0.5, 0, 0, 0], [0, 0, 0, 0.5]])
    assert (d.reward_joint[2] == 0).all()
    as_ints = empirical_joints(s, a, s2, r, n_states=3, n_actions=2, reward_values=[-1, 0, 2, 5])
    assert as_ints.reward_values.dtype.kind == "f"
    inferred = empirical_joints(s, a, s2, r, n_states=3, n_actions=2)
    np.testing.assert_array_equal(inferred.reward_values, [-1.0, 5.0])


@pytest.mark.parametrize(
    "change,message",
    [
        (dict(r=np.array([5.0, -1.0, 9.0])), r"record 2: reward 9.0 is not in the reward alphabet"),
        (dict(r=np.array([5.0, 0.5, 5.0])), r"record 1: reward 0.5 is not in the reward alphabet"),
        (dict(s=np.array([0, 3, 1])), r"record 1: state 3 is out of range 0..2"),
        (dict(a=np.array([1, 0, 2])), r"record 2: action 2 is out of range 0..1"),
        (dict(s2=np.array([-1, 1, 0])), r"record 0: next_state -1 is out of range 0..2"),
    ],
)
def test_empirical_joints_name_the_bad_record(change, message):
    rec = dict(s=np.array([0, 0, 1]), a=np.array([1, 0, 1]), s2=np.array([1, 1, 0]), r=np.array([5.0, -1.0, 5.0]), **{})
    rec.update(change)
    with pytest.raises(ValueError, match=message):
        empirical_joints(rec["s"], rec["a"], rec["s2"], rec["r"], n_states=3, n_actions=2, reward_values=np.array([-1.0, 5.0]))


def test_scenario_lists_its_goals_and_the_arena_its_walls():
    sc = build_model(load_run_config("paper-transition").scenario)
    assert sc.goal_states == tuple(np.flatnonzero(sc.model.absorbing))
    arena = parse_map("#..\n.#S")
    mask = arena.wall_mask()
    assert mask.shape == (2, 3)
    assert sorted((x, y) for y, x in zip(*np.nonzero(mask))) == sorted(arena.walls) == [(0, 1), (1, 0)]


def test_environment_timing_override_and_bad_arguments_named():
    model = build_model(load_run_config("paper-transition").scenario).model
    assert model.timing == "per_step"
    env = TabularArenaEnv(model=model, timing="per_episode")
    assert env.model.timing == "per_episode" and env.model.P is model.P
    with pytest.raises(TypeError, match="takes a ContextualMDP"):
        TabularArenaEnv(None)
    with pytest.raises(ValueError, match="max_episode_steps must be positive"):
        TabularArenaEnv(model=model, max_episode_steps=0)
    with pytest.raises(ValueError, match="render_mode"):
        TabularArenaEnv(model=model, render_mode="human")
    env = TabularArenaEnv(model=model, render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == f"t=0 state={env._state}\n"


def test_sparse_empirical_joints_equal_the_dense_ones():
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    s, a, s2 = rng.integers(0, 4, 40), rng.integers(0, 2, 40), rng.integers(0, 4, 40)
    r = rng.choice([-1.0, 5.0], 40)
    values = np.array([-1.0, 0.0, 5.0])
    dense = empirical_joints(s, a, s2, r, n_states=5, n_actions=2, reward_values=values, sparse=False)
    sparse = empirical_joints(s, a, s2, r, n_states=5, n_actions=2, reward_values=values, sparse=True)
    assert sp.issparse(sparse.transition_joint) and sparse.transition_joint.shape == (10, 5)
    np.testing.assert_allclose(sparse.transition_joint.toarray().reshape(5, 2, 5), dense.transition_joint)
    np.testing.assert_array_equal(sparse.reward_values, values)
    np.testing.assert_allclose(sparse.reward_joint, dense.reward_joint)
    np.testing.assert_array_equal(sparse.counts, dense.counts)


def test_swapping_the_contexts_reverses_only_the_rule_at_that_cell():
    from causalnav.tabular.demonstrator import with_contexts_swapped

    demo = load_run_config("paper-transition").demonstrator
    (first, second) = demo.rules
    swapped = with_contexts_swapped(demo, first.state)
    assert swapped.rules[0].state == first.state and swapped.rules[0].actions == tuple(reversed(first.actions))
    assert swapped.rules[1] == second
    assert with_contexts_swapped(demo, (2, 2)) is None
