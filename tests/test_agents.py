"""The learners: convergence on a tiny MDP, the projections' invariants, the UCB-Q update as documented, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from causalnav.agents import (
    CBCQLearning,
    CBUCBQLearning,
    QLearningHyper,
    UCBQHyper,
    UCBQLearning,
    cached_policy_evaluator,
    make_agent,
    train,
)
from causalnav.agents.registry import METHODS, learner
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.model import ContextualMDP, learner_optimum, policy_value


def chain_mdp(*, stochastic_reward: bool, slip: bool = True, timing: str = "per_step") -> ContextualMDP:
    """A 4-state corridor: action 0 moves right, 1 stays, 2 moves left, 3 resets to 0; state 3 is an absorbing goal.

    Entering the goal pays 4 under u = 0 and 2 under u = 1 when ``stochastic_reward``
    (3 otherwise); every other move costs 1. With ``slip``, the context also decides
    whether 'right' from state 1 slips back to 0.
    """
    U, S, A = 2, 4, 4
    values = np.array([-1.0, 0.0, 2.0, 3.0, 4.0])
    vidx = {v: j for j, v in enumerate(values)}
    P = np.zeros((U, S, A, S))
    R = np.zeros((U, S, A, S, len(values)))
    for u in range(U):
        for s in range(S):
            if s == 3:
                P[u, s, :, s] = 1.0
                R[u, s, :, s, vidx[0.0]] = 1.0
                continue
            moves = {0: [(min(s + 1, 3), 1.0)], 1: [(s, 1.0)], 2: [(max(s - 1, 0), 1.0)], 3: [(0, 1.0)]}
            if s == 1 and slip:
                ok = 0.9 if u == 0 else 0.6
                moves[0] = [(2, ok), (0, 1.0 - ok)]
            for a, outs in moves.items():
                for s2, p in outs:
                    P[u, s, a, s2] += p
                    if s2 == 3:
                        r = (4.0 if u == 0 else 2.0) if stochastic_reward else 3.0
                    else:
                        r = -1.0
                    R[u, s, a, s2, vidx[r]] = 1.0
    start = np.array([1.0, 0.0, 0.0, 0.0])
    return ContextualMDP(P=P, reward_values=values, reward_probs=R, rho=np.array([0.5, 0.5]), start=start, gamma=0.9,
                         absorbing=np.array([False, False, False, True]), timing=timing)


def _bounds_around(Q: np.ndarray, rng: np.random.Generator, width: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Valid Q bounds: random intervals that contain ``Q``."""
    return Q - width * rng.random(Q.shape), Q + width * rng.random(Q.shape)


def _run(name: str, hyper, model: ContextualMDP, *, episodes: int, seed: int, q_bounds=None):
    opt = learner_optimum(model)
    agent = make_agent(name, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=hyper,
                       q_bounds=q_bounds, reward_range=model.reward_range, rng=np.random.default_rng(seed))
    env = TabularArenaEnv(model=model, max_episode_steps=30)
    evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[0])
    res = train(env, agent, episodes=episodes, max_steps=30, seed=seed, start_state=0, eval_policy_value=evaluate)
    return agent, res, opt


Q_HYPER = QLearningHyper(epsilon=0.2, lr_exponent=0.7)
UCB_HYPER = UCBQHyper(bonus_scale=0.0005, horizon=5.0)


@pytest.mark.parametrize("name", ["q", "cbc_q"])
def test_q_learners_converge_on_a_tiny_mdp(name):
    model = chain_mdp(stochastic_reward=True)
    opt = learner_optimum(model)
    bounds = _bounds_around(opt.Q, np.random.default_rng(1))
    for seed in range(3):
        _, res, opt = _run(name, Q_HYPER, model, episodes=1500, seed=seed, q_bounds=bounds)
        assert abs(res.values[-1] - opt.V[0]) < 0.1
        assert res.policy_values[-1] == pytest.approx(opt.V[0])


@pytest.mark.parametrize("name", ["ucb_q", "cb_ucb_q"])
def test_ucb_learners_converge_on_a_tiny_mdp(name):
    # Deterministic, so Q_hat >= Q* at every step and the running minimum converges from
    # above; with noisy targets a small bonus lets the minimum lock in low values.
    model = chain_mdp(stochastic_reward=False, slip=False)
    opt = learner_optimum(model)
    bounds = _bounds_around(opt.Q, np.random.default_rng(2))
    for seed in range(3):
        _, res, opt = _run(name, UCB_HYPER, model, episodes=1500, seed=seed, q_bounds=bounds)
        assert abs(res.values[-1] - opt.V[0]) < 0.1
        assert res.policy_values[-1] == pytest.approx(opt.V[0])


def test_naive_baseline_plans_on_the_estimates_and_reports_the_true_return():
    from causalnav.bounds import naive_baseline
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.demonstrator import demonstrator_policy
    from causalnav.tabular.observational import exact_joints
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("paper-reward")
    sc = build_model(cfg.scenario)
    data = exact_joints(sc.model, demonstrator_policy(sc, cfg.demonstrator))
    nb = naive_baseline(data, sc.model, terminal=sc.model.absorbing)
    v_star = learner_optimum(sc.model).V[sc.start_state]
    # The paper's Fig. 4: the confounded model promises more than V*, and its plan earns less.
    assert nb.V[sc.start_state] > v_star + 0.1
    assert nb.true_return[sc.start_state] < v_star - 0.1
    assert nb.true_return == pytest.approx(policy_value(sc.model, nb.policy))


def _step_through(agent, model: ContextualMDP, steps: int, seed: int, check) -> None:
    env = TabularArenaEnv(model=model, max_episode_steps=20)
    s, _ = env.reset(seed=seed)
    for _ in range(steps):
        a = agent.act(s)
        s2, r, term, trunc, _ = env.step(a)
        agent.update(s, a, r, s2, term)
        check(agent)
        s = s2
        if term or trunc:
            s, _ = env.reset()


@pytest.mark.parametrize("seed", range(4))
def test_cbc_projection_never_leaves_the_bounds(seed):
    model = chain_mdp(stochastic_reward=True)
    rng = np.random.default_rng(seed)
    # Arbitrary (even wrong) bounds: the projection must hold whatever they are.
    lo = rng.normal(size=(4, 4)) * 3
    hi = lo + rng.random((4, 4)) * 2
    agent = CBCQLearning(n_states=4, n_actions=4, gamma=0.9, hyper=QLearningHyper(epsilon=0.5), rng=rng, q_bounds=(lo, hi))

    def check(ag):
        Q = ag.q_table()
        assert (Q >= lo).all() and (Q <= hi).all()

    check(agent)
    _step_through(agent, model, 600, seed, check)


@pytest.mark.parametrize("seed", range(4))
def test_cb_ucb_upper_estimate_never_exceeds_q_hi(seed):
    model = chain_mdp(stochastic_reward=True)
    rng = np.random.default_rng(seed)
    Q_star = learner_optimum(model).Q
    lo, hi = _bounds_around(Q_star, rng, width=1.0)
    agent = CBUCBQLearning(n_states=4, n_actions=4, gamma=0.9, hyper=UCBQHyper(bonus_scale=0.05, horizon=5.0), rng=rng,
                           reward_range=model.reward_range, q_bounds=(lo, hi))

    def check(ag):
        assert (ag.q_table() <= hi).all()

    check(agent)
    _step_through(agent, model, 600, seed, check)


def test_ucb_update_is_the_documented_one():
    hyper = UCBQHyper(bonus_scale=0.3, horizon=4.0, delta=0.1, running_minimum=True)
    agent = UCBQLearning(n_states=3, n_actions=2, gamma=0.8, hyper=hyper, reward_range=(-1.0, 2.0), rng=np.random.default_rng(0))
    q0 = 2.0 / (1 - 0.8)
    assert agent.value(0) == pytest.approx(q0)
    span, H = 3.0, 4.0

    def bonus(k):
        return 0.3 * span * math.sqrt(H * math.log(3 * 2 * (k + 1) * (k + 2) / 0.1) / k) / (1 - 0.8)

    agent.update(0, 1, 0.5, 2, False)  # alpha_1 = 1: the optimistic start is replaced
    expected1 = 0.5 + bonus(1) + 0.8 * q0
    assert agent.Q[0][1] == pytest.approx(expected1)
    assert agent.Q_hat[0][1] == pytest.approx(min(q0, expected1))
    agent.update(0, 1, -1.0, 2, True)  # terminal: no bootstrap; alpha_2 = 5 / 6
    expected2 = (1 - 5 / 6) * expected1 + 5 / 6 * (-1.0 + bonus(2))
    assert agent.Q[0][1] == pytest.approx(expected2)
    assert agent.Q_hat[0][1] == pytest.approx(min(q0, expected1, expected2))


def test_paper_form_keeps_one_table_and_caps_it():
    """running_minimum = False: the paper's Eq. (UCBQ), Q_U follows the update up and down; CB-UCB-Q caps that one table."""
    hyper = UCBQHyper(bonus_scale=0.0, horizon=4.0, running_minimum=False)
    agent = UCBQLearning(n_states=3, n_actions=2, gamma=0.8, hyper=hyper, reward_range=(-1.0, 2.0), rng=np.random.default_rng(0))
    agent.update(0, 1, -1.0, 2, True)
    low = agent.Q_hat[0][1]
    agent.update(0, 1, 2.0, 2, True)
    assert agent.Q_hat[0][1] > low and agent.Q_hat[0][1] == agent.Q[0][1]
    hi = np.full((3, 2), 1.5)
    capped = CBUCBQLearning(n_states=3, n_actions=2, gamma=0.8, hyper=hyper, reward_range=(-1.0, 2.0), rng=np.random.default_rng(0),
                            q_bounds=(np.full((3, 2), -5.0), hi))
    capped.update(0, 1, 2.0, 2, False)
    assert capped.Q[0][1] == capped.Q_hat[0][1] == 1.5


def test_dong_et_al_horizon_when_none_is_given():
    hyper = UCBQHyper(horizon=None, horizon_tolerance=0.1)
    assert hyper.effective_horizon(0.9) == pytest.approx(math.log(1 / (0.1 * 0.1)) / math.log(1 / 0.9))


def test_same_generator_seed_same_curve_and_different_seed_different_curve():
    model = chain_mdp(stochastic_reward=True)
    a = _run("q", Q_HYPER, model, episodes=200, seed=5)[1]
    b = _run("q", Q_HYPER, model, episodes=200, seed=5)[1]
    c = _run("q", Q_HYPER, model, episodes=200, seed=6)[1]
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    assert not np.array_equal(a.values, c.values)


def test_make_agent_rejects_what_it_cannot_use():
    kw = dict(n_states=4, n_actions=4, gamma=0.9, reward_range=(-1.0, 4.0), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="q_bounds"):
        make_agent("cbc_q", hyper=Q_HYPER, **kw)
    with pytest.raises(ValueError, match="UCBQHyper"):
        make_agent("ucb_q", hyper=Q_HYPER, **kw)
    with pytest.raises(ValueError, match="unknown learner"):
        make_agent("sarsa", hyper=Q_HYPER, **kw)
    with pytest.raises(ValueError, match="shape"):
        make_agent("cb_ucb_q", hyper=UCB_HYPER, q_bounds=(np.zeros((3, 4)), np.ones((3, 4))), **kw)
    with pytest.raises(ValueError, match="cross"):
        make_agent("cbc_q", hyper=Q_HYPER, q_bounds=(np.ones((4, 4)), np.zeros((4, 4))), **kw)


@pytest.mark.parametrize("name", [m for m in METHODS if learner(m).needs_bounds])
def test_every_causal_learner_refuses_bad_bounds_naming_what_is_wrong(name):
    """One misshapen array, a NaN in one array only, or a crossing pair: each refused, with the shapes or the pair named."""
    spec = learner(name)
    kw = dict(n_states=4, n_actions=3, gamma=0.9, reward_range=(-1.0, 4.0), rng=np.random.default_rng(0),
              hyper=spec.hyper_type())
    lo, hi = np.zeros((4, 3)), np.ones((4, 3))
    with pytest.raises(ValueError, match=r"^q_bounds must be two arrays of shape \(4, 3\), got \(4, 3\) and \(4, 2\)$"):
        make_agent(name, q_bounds=(lo, hi[:, :2]), **kw)
    with pytest.raises(ValueError, match=r"^q_bounds must be two arrays of shape \(4, 3\), got \(3, 3\) and \(4, 3\)$"):
        make_agent(name, q_bounds=(lo[:3], hi), **kw)
    with_nan = hi.copy()
    with_nan[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"^q_bounds contain NaN$"):
        make_agent(name, q_bounds=(lo, with_nan), **kw)
    with pytest.raises(ValueError, match=r"^q_bounds contain NaN$"):
        make_agent(name, q_bounds=(with_nan, hi + 1.0), **kw)
    crossed = lo.copy()
    crossed[0, 0] = 1.0  # touches its cap: allowed, and not the pair to name
    crossed[2, 1] = 1.5
    with pytest.raises(ValueError, match=r"^q_bounds cross at state 2, action 1: Q_lo = 1.5 > Q_hi = 1.0$"):
        make_agent(name, q_bounds=(crossed, hi), **kw)
    # Bounds that cross by less than rounding are taken; integer bounds are taken as floats.
    agent = make_agent(name, q_bounds=(hi + 1e-12, hi), **kw)
    assert agent.lo == (hi + 1e-12).tolist() and agent.hi == hi.tolist()
    agent = make_agent(name, q_bounds=(np.zeros((4, 3), dtype=int), np.ones((4, 3), dtype=int)), **kw)
    assert all(isinstance(v, float) for table in (agent.lo, agent.hi) for row in table for v in row)
    # The bound test gets the learner's delta and scope (its union-bound level log(4 S A / delta)), or is off.
    agent = make_agent(name, q_bounds=(lo, hi), **{**kw, "hyper": spec.hyper_type(bound_check_delta=0.2, bound_check_scope="pair")})
    assert agent._monitor.scope == "pair" and agent._monitor._log_base == pytest.approx(math.log(4 * 4 * 3 / 0.2))
    assert make_agent(name, q_bounds=(lo, hi), **{**kw, "hyper": spec.hyper_type(bound_check=False)})._monitor is None


@pytest.mark.parametrize("bad", [dict(epsilon=1.5), dict(lr_exponent=0.4), dict(lr_exponent=1.2)])
def test_q_hyper_validation(bad):
    with pytest.raises(ValueError):
        QLearningHyper(**bad)


@pytest.mark.parametrize("bad", [dict(bonus_scale=-1.0), dict(horizon=0.5), dict(delta=0.0), dict(horizon_tolerance=1.0)])
def test_ucb_hyper_validation(bad):
    with pytest.raises(ValueError):
        UCBQHyper(**bad)


def test_make_agent_names_the_hyperparameter_kind_it_was_given():
    kw = dict(n_states=4, n_actions=4, gamma=0.9, reward_range=(-1.0, 4.0), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^learner 'ucb_q' takes UCBQHyper, got QLearningHyper$"):
        make_agent("ucb_q", hyper=Q_HYPER, **kw)


def test_comparisons_pair_only_learners_chosen_together_with_their_baseline():
    from causalnav.agents.registry import comparisons

    assert comparisons(["q", "cbc_q", "cb_ucb_q"]) == [("q", "cbc_q")]
    assert comparisons(["cbc_q", "ucb_q"]) == []
    assert comparisons(["ucb_q", "cb_ucb_q", "q"]) == [("ucb_q", "cb_ucb_q")]


def test_the_first_q_learning_step_replaces_the_initial_value_by_the_target():
    """alpha_n = n ** -omega: the first visit has alpha = 1, the second alpha = 2 ** -omega."""
    agent = make_agent("q", n_states=2, n_actions=2, gamma=0.9, hyper=Q_HYPER, reward_range=(-1.0, 4.0),
                       rng=np.random.default_rng(0))
    agent.Q[1] = [2.0, 3.0]
    agent.update(0, 1, 1.0, 1, False)
    assert agent.N[0][1] == 1 and agent.Q[0][1] == pytest.approx(1.0 + 0.9 * 3.0)
    agent.update(0, 1, 0.0, 1, True)
    assert agent.N[0][1] == 2 and agent.Q[0][1] == pytest.approx(3.7 + 2 ** -0.7 * (0.0 - 3.7))


def _cb_ucb_on_one_terminal_pair(reward: float, *, running_minimum: bool, steps: int = 3000):
    """CB-UCB-Q fed ``steps`` terminal steps of (0, 0) with a fixed reward; Q(0, 0) bounded by [0.2, 0.5], state 1's bounds high."""
    hyper = UCBQHyper(bonus_scale=0.0005, horizon=5.0, running_minimum=running_minimum)
    lo, hi = np.array([[0.2, 0.2], [5.0, 5.0]]), np.array([[0.5, 0.5], [6.0, 6.0]])
    agent = make_agent("cb_ucb_q", n_states=2, n_actions=2, gamma=0.9, hyper=hyper, q_bounds=(lo, hi), reward_range=(0.0, 1.0),
                       rng=np.random.default_rng(0))
    for _ in range(steps):
        agent.update(0, 0, reward, 1, True)
    return agent


@pytest.mark.parametrize("running_minimum", [False, True])
def test_cb_ucb_q_bound_test_reads_terminal_steps_as_terminal(running_minimum):
    """Reward 0.3 on a terminal step lies in [0.2, 0.5]: never a contradiction, whatever the bounds after it."""
    agent = _cb_ucb_on_one_terminal_pair(0.3, running_minimum=running_minimum)
    assert agent.contradictions() == ()
    assert agent.Q_hat[0][0] <= 0.5 and agent.hi[0][0] == 0.5


@pytest.mark.parametrize("running_minimum", [False, True])
def test_cb_ucb_q_reports_a_contradicted_upper_bound_and_keeps_learning(running_minimum):
    agent = _cb_ucb_on_one_terminal_pair(0.9, running_minimum=running_minimum)
    (c,) = agent.contradictions()
    assert (c.state, c.action, c.side) == (0, 0, "upper")
    assert agent.hi[0][0] >= 1.0 / (1 - 0.9)  # widened to the trivial bound
    q = agent.q_table()
    assert q.dtype == float and np.all(np.isfinite(q))
    assert agent.Q_hat[0][0] == pytest.approx(0.9, abs=0.05)  # the cap is gone: it tracks the reward


def test_entries_within_the_tie_tolerance_tie_and_entries_beyond_it_do_not():
    from causalnav.agents.learners import TIE_TOLERANCE, _argmax_random_tie, greedy_action

    # Magnitudes below 1 (absolute tolerance), between 1 and 2 and beyond (relative), of both signs.
    for x in (0.3, -0.6, 1.9, -1.9, -2.2055, 1234.5):
        scale = max(1.0, abs(x))
        near = [x - 3.0, x, math.nextafter(x, math.inf), x - 3.0]
        # 1 ulp apart: both are a largest entry; the report takes the lower index, acting either.
        assert greedy_action(near) == 1
        assert {_argmax_random_tie(near, u) for u in np.linspace(0.0, 0.999, 20)} == {1, 2}
        best = x + 0.9 * TIE_TOLERANCE * scale  # the tolerance is measured from the largest entry
        inside = [x, best]
        assert greedy_action(inside) == 0 and {_argmax_random_tie(inside, u) for u in (0.1, 0.9)} == {0, 1}
        beyond = [x, x + 1.1 * TIE_TOLERANCE * scale]
        assert greedy_action(beyond) == 1 and {_argmax_random_tie(beyond, u) for u in (0.1, 0.9)} == {1}


# SH-UCB-Q is left out: shaped by V_hi, its table starts at 0, where every action ties exactly.
@pytest.mark.parametrize("name", [n for n in METHODS if learner(n).needs_bounds and n != "sh_ucb_q"])
def test_bounds_a_rounding_apart_do_not_decide_a_learners_choice(name):
    """Two actions whose bounds are equal but for one ulp of round-off tie: acting tries both, the report takes the first.

    With point bounds every learner that starts from them (capped, projected, started at
    ``Q_hi`` or reporting from ``Q_lo``) starts with those two entries a rounding apart, as the
    bounds of mathematically equal actions come out of value iteration.
    """
    x = 0.3
    Q = np.full((4, 4), -0.7)
    Q[0, 1], Q[0, 2] = x, math.nextafter(x, math.inf)
    spec = learner(name)
    hyper = QLearningHyper(epsilon=0.0, q_init=0.0) if spec.hyper_type is QLearningHyper else UCBQHyper(horizon=5.0)
    # CBE-UCB-Q starts at r_max / (1 - gamma), held at Q_lo: a small r_max puts its start below the bounds.
    r_max = 0.01 if name == "cbe_ucb_q" else 4.0
    agent = make_agent(name, n_states=4, n_actions=4, gamma=0.9, hyper=hyper, q_bounds=(Q, Q.copy()), reward_range=(-1.0, r_max),
                       rng=np.random.default_rng(0))
    assert int(agent.greedy_policy()[0]) == 1
    assert {agent.act(0) for _ in range(200)} == {1, 2}
