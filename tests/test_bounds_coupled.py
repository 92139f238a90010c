"""Value bounds from the joint law of next state and reward: valid, never looser than the separate ones, attained, and tighter where a reward depends on an uncertain next state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from scipy.optimize import linprog

from causalnav.bounds import ReachableSupport, interval_value_iteration, model_intervals
from causalnav.bounds.coupled import coupled_value_iteration, listed_outcomes, outcome_box, outcome_support
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.configio import ConfigError
from causalnav.experiments.bounds_stage import bounds_from_data, compute_bounds, coupled_values
from causalnav.experiments.config import load_run_config
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.model import ContextualMDP, learner_optimum
from causalnav.tabular.observational import empirical_joints, exact_joints
from causalnav.tabular.scenario import build_model
from causalnav.tabular.support import support_mask


def _both(data, f=0.0, *, support="observed"):
    """Separate and coupled value bounds from the same exact data (the coupled ones without the separate backup)."""
    terminal = np.zeros(data.n_states, dtype=bool)
    iv = model_intervals(data, support=support, behaviour_floor=f)
    apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.9)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support=support)
    m_lo, m_hi = outcome_box(data.outcome_joint, mask, behaviour_floor=f, terminal=terminal)
    return apart, coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.9, terminal=terminal), (m_lo, m_hi)


@pytest.mark.parametrize("f", [0.0, 0.05])
def test_coupled_bounds_contain_q_star_and_are_never_looser(f):
    rng = np.random.default_rng(7)
    tighter = 0
    for _ in range(40):
        model = random_contextual_mdp(rng, S=5, A=3, U=2, R=3)
        data = exact_joints(model, random_confounding_policy(rng, 2, 5, 3, floor=0.05), outcomes=True)
        apart, coupled, _ = _both(data, f)
        q_star = learner_optimum(model).Q
        assert np.all(coupled.Q_lo <= q_star + 1e-8) and np.all(q_star <= coupled.Q_hi + 1e-8)
        assert np.all(coupled.Q_hi <= apart.Q_hi + 1e-8) and np.all(coupled.Q_lo >= apart.Q_lo - 1e-8)
        tighter += bool((coupled.Q_hi < apart.Q_hi - 1e-6).any() or (coupled.Q_lo > apart.Q_lo + 1e-6).any())
    assert tighter >= 10  # the random problems' rewards depend on the next state often enough to matter


def test_the_outcome_joint_has_the_two_joints_as_margins():
    rng = np.random.default_rng(3)
    model = random_contextual_mdp(rng, S=4, A=3, U=2, R=3)
    data = exact_joints(model, random_confounding_policy(rng, 2, 4, 3), outcomes=True)
    np.testing.assert_allclose(data.outcome_joint.sum(axis=3), data.transition_joint, atol=1e-12)
    np.testing.assert_allclose(data.outcome_joint.sum(axis=2), data.reward_joint, atol=1e-12)
    s = rng.integers(0, 4, 3000)
    a, s2, r = rng.integers(0, 3, 3000), rng.integers(0, 4, 3000), rng.choice(model.reward_values, 3000)
    emp = empirical_joints(s, a, s2, r, n_states=4, n_actions=3, reward_values=model.reward_values, outcomes=True)
    np.testing.assert_allclose(emp.outcome_joint.sum(axis=3), emp.transition_joint, atol=1e-12)
    np.testing.assert_allclose(emp.outcome_joint.sum(axis=2), emp.reward_joint, atol=1e-12)
    assert exact_joints(model, random_confounding_policy(rng, 2, 4, 3)).outcome_joint is None  # only when asked for


@pytest.mark.parametrize("f", [0.0, 0.05])
def test_each_coupled_bound_is_an_lp_optimum_and_is_attained_by_a_model_in_the_set(f):
    """Sharp: at the fixed point every Q bound is the LP optimum over the pair's box of joint laws, and the
    models made of those optimal laws have V* equal to V_hi (resp. V_lo): the bounds are attained."""
    rng = np.random.default_rng(11)
    model = random_contextual_mdp(rng, S=4, A=2, U=2, R=3)
    data = exact_joints(model, random_confounding_policy(rng, 2, 4, 2, floor=0.1), outcomes=True)
    _, coupled, (m_lo, m_hi) = _both(data, f)
    S, A, Y = m_lo.shape
    r_of_y = np.tile(data.reward_values, S)
    s2_of_y = np.repeat(np.arange(S), data.reward_values.size)
    for V, Q, sign in ((coupled.V_hi, coupled.Q_hi, -1.0), (coupled.V_lo, coupled.Q_lo, 1.0)):
        value = r_of_y + 0.9 * V[s2_of_y]
        P, r_bar = np.zeros((S, A, S)), np.zeros((S, A))
        for s in range(S):
            for a in range(A):
                res = linprog(sign * value, A_eq=np.ones((1, Y)), b_eq=[1.0], bounds=list(zip(m_lo[s, a], m_hi[s, a])), method="highs")
                assert res.status == 0
                assert sign * res.fun == pytest.approx(Q[s, a], abs=1e-7)
                P[s, a] = np.bincount(s2_of_y, weights=res.x, minlength=S)
                r_bar[s, a] = res.x @ r_of_y
        # The member model's optimal values, by plain value iteration.
        W = np.zeros(S)
        for _ in range(2000):
            W = (r_bar + 0.9 * P @ W).max(axis=1)
        np.testing.assert_allclose(W, V, atol=1e-7)


def _stochastic_goal_entry() -> ContextualMDP:
    """Three states, two actions, two equally likely contexts, gamma = 0.9.

    State 0: action 0 ("try") enters the goal (state 1, reward 10) under context 0 and falls
    into state 2 (reward 0) under context 1; action 1 stays at 0 (reward 0). State 1 is the
    absorbing goal. State 2 pays 1 per step for ever, so V(2) = 10.
    """
    U, S, A = 2, 3, 2
    values = np.array([0.0, 1.0, 10.0])
    P = np.zeros((U, S, A, S))
    rewards = np.zeros((U, S, A, S, 3))
    P[0, 0, 0, 1] = P[1, 0, 0, 2] = 1.0
    rewards[0, 0, 0, 1, 2] = rewards[1, 0, 0, 2, 0] = 1.0
    P[:, 0, 1, 0] = 1.0
    rewards[:, 0, 1, 0, 0] = 1.0
    P[:, 1, :, 1] = 1.0
    rewards[:, 1, :, 1, 0] = 1.0
    P[:, 2, :, 2] = 1.0
    rewards[:, 2, :, 2, 1] = 1.0
    rewards[..., 0] += (rewards.sum(-1) == 0)  # unreachable successors: any law, here reward 0
    return ContextualMDP(P=P, reward_values=values, reward_probs=rewards, rho=np.array([0.5, 0.5]), start=np.array([1.0, 0, 0]),
                         gamma=0.9, absorbing=np.array([False, True, False]))


def _confounded_demonstrator() -> np.ndarray:
    """Tries at state 0 with probability 0.9 under context 0 (where trying pays) and 0.1 under context 1."""
    pi = np.full((2, 3, 2), 0.5)
    pi[0, 0] = [0.9, 0.1]
    pi[1, 0] = [0.1, 0.9]
    return pi


def test_a_reward_that_depends_on_an_uncertain_next_state_is_bounded_tighter():
    """The analytic answer. Observed at state 0: P(try, goal, 10) = 0.45, P(try, state 2, 0) = 0.05, P(try) = 0.5.

    Apart: r_hi = 0.45 * 10 + 0.5 * 10 = 9.5 (the unexplained half gets the payout) and
    max p . V = 0.55 * V(2) = 5.5 (the same half goes to state 2), so Q_hi = 9.5 + 0.9 * 5.5 = 14.45.
    Coupled: the outcomes are worth 10 (goal) and 0 + 0.9 * 10 = 9 (state 2), and the unexplained half
    goes to the better one: Q_hi = 0.95 * 10 + 0.05 * 9 = 9.95. Below, apart: r_lo = 0.45 * 10 = 4.5 and
    min p . V = 0.05 * 10 = 0.5 (the half goes to the goal, worth 0 after its payout), Q_lo = 4.5 + 0.45 = 4.95;
    coupled: the half goes to state 2, Q_lo = 0.45 * 10 + 0.55 * 9 = 9.45. Q* = 0.5 * 10 + 0.5 * 9 = 9.5.
    The interval shrinks from 9.5 wide to 0.5.
    """
    model = _stochastic_goal_entry()
    data = exact_joints(model, _confounded_demonstrator(), outcomes=True)
    terminal = model.absorbing
    iv = model_intervals(data, terminal=terminal)
    apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.9)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    coupled = coupled_value_iteration(*outcome_box(data.outcome_joint, mask, terminal=terminal), data.reward_values, 0.9, terminal=terminal)
    assert apart.Q_hi[0, 0] == pytest.approx(14.45) and coupled.Q_hi[0, 0] == pytest.approx(9.95)
    assert apart.Q_lo[0, 0] == pytest.approx(4.95) and coupled.Q_lo[0, 0] == pytest.approx(9.45)
    assert learner_optimum(model).Q[0, 0] == pytest.approx(9.5)
    assert coupled.V_hi[0] == pytest.approx(9.95) and apart.V_hi[0] == pytest.approx(14.45)


def test_finite_sample_coupled_bounds_cover_q_star_and_shrink_to_the_exact_ones():
    model = _stochastic_goal_entry()
    pi = _confounded_demonstrator()
    exact = exact_joints(model, pi, outcomes=True)
    _, sharp, _ = _both(exact)
    q_star = learner_optimum(model).Q
    widths = []
    for n, seed in [(n, seed) for n in (200, 20_000) for seed in range(10)]:
        rng = np.random.default_rng([seed, n])
        # Independent (state, context) draws at the two live states, each record's context hidden.
        s = rng.choice([0, 2], size=n)
        u = rng.integers(0, 2, n)
        a = (rng.random(n) >= pi[u, s, 0]).astype(int)
        # Given the context, the toy's moves and payouts are deterministic.
        s2 = model.P[u, s, a].argmax(-1)
        r = model.reward_values[model.reward_probs[u, s, a, s2].argmax(-1)]
        data = empirical_joints(s, a, s2, r, n_states=3, n_actions=2, reward_values=model.reward_values, outcomes=True)
        terminal = model.absorbing
        iv = model_intervals(data, terminal=terminal, delta=0.05)
        mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
        box = outcome_box(data.outcome_joint, mask, counts=data.counts, level=0.05 / 3, terminal=terminal)
        vb = coupled_value_iteration(*box, data.reward_values, 0.9, terminal=terminal)
        live = ~terminal
        assert np.all(vb.Q_lo[live] <= q_star[live] + 1e-9) and np.all(q_star[live] <= vb.Q_hi[live] + 1e-9)
        widths.append((n, vb.Q_hi[0, 0] - vb.Q_lo[0, 0]))
    small = np.mean([w for n, w in widths if n == 200])
    large = np.mean([w for n, w in widths if n == 20_000])
    assert large < small and large == pytest.approx(sharp.Q_hi[0, 0] - sharp.Q_lo[0, 0], abs=0.15)


@pytest.mark.parametrize("name", ["paper-reward", "paper-transition", "paper-reward-floor"])
def test_in_the_paper_scenarios_coupling_changes_nothing(name):
    """In the paper's scenarios no pair has both an uncertain reward and an uncertain next state, so the joint's
    bounds are the separate ones (the measured fact behind the README's 'sharp')."""
    cfg = load_run_config(name)
    coupled_cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, couple_outcomes=True))
    apart, coupled = compute_bounds(cfg).values, compute_bounds(coupled_cfg).values
    np.testing.assert_allclose(coupled.Q_hi, apart.Q_hi, atol=1e-8)
    np.testing.assert_allclose(coupled.Q_lo, apart.Q_lo, atol=1e-8)


def test_the_pipeline_refuses_what_the_coupled_bounds_cannot_take():
    with pytest.raises(ValueError, match=r"couple_outcomes needs bounds.method = 'closed_form'"):
        dataclasses.replace(load_run_config("paper-reward").bounds, method="lp", couple_outcomes=True)
    cfg = load_run_config("paper-reward")
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, couple_outcomes=True))
    sc = build_model(cfg.scenario)
    without = exact_joints(sc.model, demonstrator_policy(sc, cfg.demonstrator))  # read without the joint
    with pytest.raises(ConfigError, match=r"couple_outcomes needs the joint of next state and reward"):
        bounds_from_data(cfg, sc, demonstrator_policy(sc, cfg.demonstrator), without)


def _listed_and_dense(config: str, data: str):
    """The same demonstrator data as dense joints and on successor lists, with what the bounds need beside them."""
    cfg = load_run_config(config)
    sc = build_model(cfg.scenario)
    m = sc.model
    pi = demonstrator_policy(sc, cfg.demonstrator)
    if data == "exact":
        dense = exact_joints(m, pi, outcomes=True)
        listed = exact_joints(build_model(cfg.scenario, sparse=True).model, pi, outcomes=True)
        return cfg, sc, dense, listed, None, None
    # Few episodes leave pairs without records; a declared support bounds where their moves go.
    recs = collect(sc, pi, episodes=60, episode_length=40, rng=np.random.default_rng(5))
    kw = dict(n_states=m.n_states, n_actions=m.n_actions, reward_values=m.reward_values, outcomes=True)
    fields = (recs.state, recs.action, recs.next_state, recs.reward)
    prior = ReachableSupport(support_mask(sc.arena, 1), None)
    return cfg, sc, empirical_joints(*fields, sparse=False, **kw), empirical_joints(*fields, sparse=True, **kw), 0.05, prior


# Random payouts, slips, a large map, and slips into the goals (where coupling tightens the bounds).
@pytest.mark.parametrize("config", ["paper-reward", "paper-transition", "maze-20", "paper-goal-slips"])
@pytest.mark.parametrize("data", ["exact", "sampled"])
def test_on_successor_lists_the_coupled_bounds_are_the_dense_ones(config, data):
    cfg, sc, dense, listed, delta, prior = _listed_and_dense(config, data)
    m = sc.model
    S, A, R = dense.reward_joint.shape
    # The sparse joint is the dense one, and its margins are the sparse transition joint and the reward joint.
    np.testing.assert_allclose(listed.outcome_joint.toarray().reshape(S, A, S, R), dense.outcome_joint, atol=1e-12)
    np.testing.assert_allclose(listed.outcome_joint.toarray().reshape(S * A, S, R).sum(-1), listed.transition_joint.toarray(),
                               atol=1e-12)
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, delta=delta, couple_outcomes=True))
    got = {}
    for name, d in (("dense", dense), ("listed", listed)):
        iv = model_intervals(d, delta=None if delta is None else delta * 2 / 3, terminal=m.absorbing, transition_support=prior)
        got[name] = coupled_values(cfg, d, iv, m.absorbing, m.gamma)
        if name == "dense":
            apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, m.gamma)
    np.testing.assert_allclose(got["listed"].Q_lo, got["dense"].Q_lo, atol=1e-7)
    np.testing.assert_allclose(got["listed"].Q_hi, got["dense"].Q_hi, atol=1e-7)
    vb = got["listed"]
    assert np.all(vb.Q_hi <= apart.Q_hi + 1e-8) and np.all(vb.Q_lo >= apart.Q_lo - 1e-8)
    if config == "paper-goal-slips" and data == "exact":
        assert (vb.Q_hi < apart.Q_hi - 1e-3).any()  # the lists carry the coupling's gain, not only its absence
    if data == "exact":
        q_star, live = learner_optimum(m).Q, ~m.absorbing
        assert np.all(vb.Q_lo[live] <= q_star[live] + 1e-7) and np.all(q_star[live] <= vb.Q_hi[live] + 1e-7)


def test_a_large_arena_takes_the_coupled_bounds():
    cfg = load_run_config("maze-100")
    coupled = compute_bounds(dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, couple_outcomes=True)))
    assert not isinstance(coupled.data.transition_joint, np.ndarray)  # on successor lists
    apart = compute_bounds(cfg).values
    vb, m = coupled.values, coupled.scenario.model
    q_star, live = coupled.optimum.Q, ~m.absorbing
    assert np.all(vb.Q_lo[live] <= q_star[live] + 1e-7) and np.all(q_star[live] <= vb.Q_hi[live] + 1e-7)
    assert np.all(vb.Q_hi <= apart.Q_hi + 1e-7) and np.all(vb.Q_lo >= apart.Q_lo - 1e-7)


def test_listed_outcomes_refuse_mass_outside_the_lists():
    import scipy.sparse as sp

    joint = sp.csr_matrix(np.array([[0.5, 0.0, 0.0, 0.5]]))  # one pair; next states 0 and 1, two reward values
    succ = np.array([[[0, 1]]])
    got, index = listed_outcomes(joint, succ, 2, np.array([[[True, True]]]))
    np.testing.assert_allclose(got, [[[[0.5, 0.0], [0.0, 0.5]]]])
    assert index.tolist() == [[[0, 1, 2, 3]]]
    with pytest.raises(ValueError, match=r"state 0, action 0: .*successor outside the transition bounds' list"):
        listed_outcomes(joint, np.array([[[0, 0]]]), 2, np.array([[[True, False]]]))  # next state 1 is not listed


def test_starting_from_the_separate_bounds_gives_the_same_coupled_bounds_in_fewer_sweeps():
    rng = np.random.default_rng(11)
    fewer = 0
    for _ in range(20):
        model = random_contextual_mdp(rng, S=5, A=3, U=2, R=3)
        data = exact_joints(model, random_confounding_policy(rng, 2, 5, 3), outcomes=True)
        apart, cold, (m_lo, m_hi) = _both(data)
        warm = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.9, terminal=np.zeros(5, dtype=bool),
                                       start=(apart.V_lo, apart.V_hi))
        np.testing.assert_allclose(warm.Q_hi, cold.Q_hi, atol=1e-8)
        np.testing.assert_allclose(warm.Q_lo, cold.Q_lo, atol=1e-8)
        assert warm.iterations <= cold.iterations
        fewer += warm.iterations < cold.iterations
    assert fewer >= 15


def test_a_floor_the_joint_contradicts_names_the_state_and_action():
    model = _stochastic_goal_entry()
    pi = _confounded_demonstrator()
    pi[:, 0] = [0.05, 0.95]  # every context tries at state 0 with probability 0.05, below a floor of 0.1
    data = exact_joints(model, pi, outcomes=True)
    iv = model_intervals(data, terminal=model.absorbing)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    with pytest.raises(InfeasibleFloorError, match=r"state 0, action index 0: .*P\(a \| s\) = 0.05, below the behaviour floor 0.1") as err:
        outcome_box(data.outcome_joint, mask, behaviour_floor=0.1, terminal=model.absorbing)
    assert (err.value.state, err.value.action) == (0, 0)
    # Played exactly at the floor 0.05, trying is point-identified: Q_lo = Q_hi = Q* = 0.5 * 10 + 0.5 * 9.
    box = outcome_box(data.outcome_joint, mask, behaviour_floor=0.05, terminal=model.absorbing)
    vb = coupled_value_iteration(*box, data.reward_values, 0.9, terminal=model.absorbing)
    assert vb.Q_lo[0, 0] == pytest.approx(9.5) and vb.Q_hi[0, 0] == pytest.approx(9.5)


def test_with_finite_samples_the_three_families_share_delta():
    """Rewards and transitions get 2/3 of delta (delta / (3 S) per state each) and the joint delta / (3 S) per state,
    so that all bounds hold together with probability 1 - delta; the value bounds are never looser than the
    separate ones at the same levels."""
    from causalnav.bounds.value import as_successor_intervals
    from causalnav.experiments.bounds_stage import bounds_from_data
    from causalnav.tabular.demonstrator import collect, demonstrator_policy
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("paper-reward")
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, data="sampled", delta=0.06, couple_outcomes=True))
    scenario = build_model(cfg.scenario)
    m = scenario.model
    policy = demonstrator_policy(scenario, cfg.demonstrator)
    recs = collect(scenario, policy, episodes=40, episode_length=50, rng=np.random.default_rng(5), mode="independent")
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                            reward_values=m.reward_values, outcomes=True)
    got = bounds_from_data(cfg, scenario, policy, data)
    iv = model_intervals(data, delta=0.04, terminal=m.absorbing)
    for name in ("r_lo", "r_hi", "p_lo", "p_hi"):
        np.testing.assert_array_equal(getattr(got.intervals, name), getattr(iv, name))
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    box = outcome_box(data.outcome_joint, mask, counts=data.counts, level=0.06 / (3 * m.n_states), terminal=m.absorbing)
    kernel = as_successor_intervals(iv.p_lo, iv.p_hi)
    want = coupled_value_iteration(*box, m.reward_values, m.gamma, terminal=m.absorbing, separate=(iv.r_lo, iv.r_hi, kernel))
    np.testing.assert_allclose(got.values.Q_hi, want.Q_hi, atol=1e-9)
    np.testing.assert_allclose(got.values.Q_lo, want.Q_lo, atol=1e-9)
    apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, m.gamma)
    assert np.all(got.values.Q_hi <= apart.Q_hi + 1e-8) and np.all(got.values.Q_lo >= apart.Q_lo - 1e-8)


def test_the_joint_support_keeps_what_was_seen_together_and_widens_only_new_next_states():
    """One state, one action seen going to state 1 with reward index 2 and to state 2 with reward index 0;
    prior knowledge also allows state 0. A second action was never played."""
    joint = np.zeros((1, 2, 3, 3))
    joint[0, 0, 1, 2], joint[0, 0, 2, 0] = 0.6, 0.4
    allowed = np.zeros((1, 2, 3), dtype=bool)
    allowed[0, 0] = [True, True, True]  # state 0 allowed, never seen at the pair
    allowed[0, 1] = [False, True, True]  # the unplayed action: where its moves may go
    mask = outcome_support(joint, allowed, support="observed")
    want = np.zeros((3, 3), dtype=bool)
    want[1, 2] = want[2, 0] = True  # seen together: only those combinations
    want[0, [0, 2]] = True  # the new next state: any reward seen at the pair
    np.testing.assert_array_equal(mask[0, 0], want)
    np.testing.assert_array_equal(mask[0, 1], np.array([[False] * 3, [True] * 3, [True] * 3]))  # no record: any reward
    wide = outcome_support(joint, allowed, support="global")
    np.testing.assert_array_equal(wide[0, 0], np.ones((3, 3), dtype=bool))
    np.testing.assert_array_equal(wide[0, 1], mask[0, 1])


def test_where_the_climbs_into_the_goals_depend_on_the_context_coupling_tightens_and_keeps_q_star():
    """paper-goal-slips: the payout depends on the uncertain next state, so the coupled config's bounds are
    narrower (exact data), and both contain Q* at every pair."""
    apart, coupled = compute_bounds(load_run_config("paper-goal-slips")), compute_bounds(load_run_config("paper-goal-slips-coupled"))
    s0 = apart.scenario.start_state
    q_star = apart.optimum.Q
    for vb in (apart.values, coupled.values):
        assert np.all(vb.Q_lo <= q_star + 1e-8) and np.all(q_star <= vb.Q_hi + 1e-8)
    assert np.all(coupled.values.Q_hi <= apart.values.Q_hi + 1e-8) and np.all(coupled.values.Q_lo >= apart.values.Q_lo - 1e-8)
    width = lambda vb: vb.V_hi[s0] - vb.V_lo[s0]  # noqa: E731
    assert width(coupled.values) < 0.5 * width(apart.values)


def _toy_records(n: int, seed: int, pi=None):
    """``n`` independent (state, context) draws at the toy's two live states, contexts hidden."""
    model, pi = _stochastic_goal_entry(), _confounded_demonstrator() if pi is None else pi
    rng = np.random.default_rng([seed, n])
    s, u = rng.choice([0, 2], size=n), rng.integers(0, 2, n)
    a = (rng.random(n) >= pi[u, s, 0]).astype(int)
    s2 = model.P[u, s, a].argmax(-1)  # given the context, the toy's moves and payouts are deterministic
    r = model.reward_values[model.reward_probs[u, s, a, s2].argmax(-1)]
    return empirical_joints(s, a, s2, r, n_states=3, n_actions=2, reward_values=model.reward_values, outcomes=True)


def _coupled_from(data, *, level=None, f=0.0, separate=False):
    model = _stochastic_goal_entry()
    iv = model_intervals(data, terminal=model.absorbing)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    box = outcome_box(data.outcome_joint, mask, counts=data.counts, level=level, behaviour_floor=f, terminal=model.absorbing)
    from causalnav.bounds.value import as_successor_intervals

    sep = (iv.r_lo, iv.r_hi, as_successor_intervals(iv.p_lo, iv.p_hi)) if separate else None
    return coupled_value_iteration(*box, data.reward_values, 0.9, terminal=model.absorbing, separate=sep)


def test_finite_sample_coupled_bounds_hold_the_sharp_ones_and_are_wider_than_plug_in():
    """On the event the joint's box holds, the finite-sample bounds contain the sharp (exact-data) bounds; they are
    strictly wider than the plug-in bounds of the same records."""
    sharp = _coupled_from(exact_joints(_stochastic_goal_entry(), _confounded_demonstrator(), outcomes=True))
    for seed in range(5):
        data = _toy_records(300, seed)
        finite, plug_in = _coupled_from(data, level=0.05 / 3), _coupled_from(data)
        assert finite.Q_lo[0, 0] <= sharp.Q_lo[0, 0] + 1e-9 and sharp.Q_hi[0, 0] <= finite.Q_hi[0, 0] + 1e-9
        assert finite.Q_lo[0, 0] < plug_in.Q_lo[0, 0] - 0.01 and plug_in.Q_hi[0, 0] < finite.Q_hi[0, 0] - 0.01
        assert finite.iterations >= 1


def test_a_state_without_records_gets_any_joint_law_on_its_support():
    """Records only at state 0: state 2's pairs have no data, so their bounds are the support's whole range
    (any allowed next state with any reward value), the same as the separate bounds give."""
    model = _stochastic_goal_entry()
    data = _toy_records(400, 1)
    keep = np.array([True, False, False])  # drop every record at state 2: the joints of state 0's records only
    oj = np.where(keep[:, None, None, None], data.outcome_joint, 0.0)
    data = dataclasses.replace(data, outcome_joint=oj, reward_joint=oj.sum(axis=2), transition_joint=oj.sum(axis=3),
                               counts=np.where(keep, data.counts, 0))
    for level in (None, 0.05 / 3):
        vb = _coupled_from(data, level=level)
        iv = model_intervals(data, terminal=model.absorbing, delta=None if level is None else 0.1)
        apart = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.9)
        np.testing.assert_allclose(vb.Q_hi[2], apart.Q_hi[2], atol=1e-8)
        np.testing.assert_allclose(vb.Q_lo[2], apart.Q_lo[2], atol=1e-8)
        # Vacuous: the best outcome pays 10 and returns to state 2 (100 in all), the worst pays 0 and ends in the goal.
        assert vb.Q_hi[2].max() == pytest.approx(100.0) and vb.Q_lo[2].min() == pytest.approx(0.0)


def test_the_separate_backup_never_undoes_a_coupled_gain():
    """With the separate bounds passed in, each side keeps the tighter of the two: on the toy the coupled lower bound
    9.45 (not the separate 4.95) and upper bound 9.95 (not 14.45)."""
    data = exact_joints(_stochastic_goal_entry(), _confounded_demonstrator(), outcomes=True)
    vb = _coupled_from(data, separate=True)
    assert vb.Q_lo[0, 0] == pytest.approx(9.45) and vb.Q_hi[0, 0] == pytest.approx(9.95)


def test_a_joint_box_past_the_ceiling_is_refused_with_finite_sample_wording():
    """A finite-sample box in which trying is too frequent for a floor on the other action: refused, beyond sampling error."""
    pi = _confounded_demonstrator()
    pi[:, 0] = [0.97, 0.03]  # every context tries at state 0; a floor of 0.2 caps trying at 0.8
    data = _toy_records(4000, 3, pi)
    with pytest.raises(InfeasibleFloorError, match=r"state 0, action index (0|1): .*beyond sampling error"):
        _coupled_from(data, level=0.05 / 3, f=0.2)


def test_a_joint_box_contradicted_only_from_above_is_refused():
    """A confidence box in which every action's upper frequency clears the floor 0.188 but the most frequent one's lower
    frequency (0.6248) passes the ceiling 1 - 2 f = 0.624: refused, naming that action (exact data cannot do this)."""
    n = 50_000
    joint = np.zeros((2, 3, 2, 1))
    joint[0, :, 1, 0] = np.array([31_500, 9_250, 9_250]) / n
    with pytest.raises(InfeasibleFloorError, match=r"^state 0, action index 0: .*lower confidence bound 0.6248\), above 1 - \(A - 1\) f = 0.624, "):
        outcome_box(joint, joint > 0, behaviour_floor=0.188, counts=np.array([n, 0]), level=0.05, terminal=np.array([False, True]))
    outcome_box(joint, joint > 0, behaviour_floor=0.185, counts=np.array([n, 0]), level=0.05, terminal=np.array([False, True]))


def test_the_joint_is_read_only_when_asked_for_dense_sparse_and_on_successor_lists():
    cfg = load_run_config("maze-20")
    sc = build_model(cfg.scenario)
    pi = demonstrator_policy(sc, cfg.demonstrator)
    assert exact_joints(build_model(cfg.scenario, sparse=True).model, pi).outcome_joint is None
    recs = collect(sc, pi, episodes=5, episode_length=20, rng=np.random.default_rng(0))
    m = sc.model
    for sparse in (False, True):
        d = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                             reward_values=m.reward_values, sparse=sparse)
        assert d.outcome_joint is None


def test_the_coupled_iteration_zeroes_terminal_states_and_checks_its_outcome_index():
    # Two states, one action, two reward values; state 1 is terminal, yet its box would pay 1 forever.
    m_lo = np.zeros((2, 1, 4))
    m_hi = np.zeros((2, 1, 4))
    m_lo[:, 0, 3] = m_hi[:, 0, 3] = 1.0  # every pair: next state 1, reward value 1 (y = 1 * 2 + 1)
    vb = coupled_value_iteration(m_lo, m_hi, np.array([0.0, 1.0]), 0.5, terminal=np.array([False, True]))
    assert vb.V_hi.tolist() == [1.0, 0.0] and vb.V_lo.tolist() == [1.0, 0.0] and vb.Q_hi[1, 0] == 0.0
    # The same on lists: one slot per pair, pointing at outcome 3.
    index = np.full((2, 1, 1), 3)
    listed = coupled_value_iteration(m_lo[..., 3:], m_hi[..., 3:], np.array([0.0, 1.0]), 0.5, terminal=np.array([False, True]),
                                     outcome_index=index)
    assert listed.V_hi.tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match=r"outcome_index must have the boxes' shape \(2, 1, 1\) and index S \* R = 4 outcomes"):
        coupled_value_iteration(m_lo[..., 3:], m_hi[..., 3:], np.array([0.0, 1.0]), 0.5, terminal=np.array([False, True]),
                                outcome_index=np.full((2, 1, 1), 4))  # one past the last outcome
    with pytest.raises(ValueError, match=r"outcome_index must have the boxes' shape"):
        coupled_value_iteration(m_lo[..., 3:], m_hi[..., 3:], np.array([0.0, 1.0]), 0.5, terminal=np.array([False, True]),
                                outcome_index=np.full((2, 1, 2), 3))
    with pytest.raises(ValueError, match=r"boxes over 3 outcomes, but 2 states x 2 reward values make 4"):
        coupled_value_iteration(m_lo[..., 1:], m_hi[..., 1:], np.array([0.0, 1.0]), 0.5, terminal=np.array([False, True]))


def test_the_coupled_iteration_counts_its_sweeps_and_stops_at_max_iter():
    rng = np.random.default_rng(2)
    model = random_contextual_mdp(rng, S=5, A=3, U=2, R=3)
    data = exact_joints(model, random_confounding_policy(rng, 2, 5, 3), outcomes=True)
    _, converged, (m_lo, m_hi) = _both(data)
    assert converged.iterations > 3
    capped = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.9, terminal=np.zeros(5, dtype=bool), max_iter=3)
    assert capped.iterations == 3
