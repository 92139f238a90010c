"""The learners that use the bounds beyond clipping: convergence with valid bounds, elimination's invariants, optimism, shaping as initialisation, the sound combination."""

from __future__ import annotations

import numpy as np
import pytest
from bound_problems import problems, random_goal_mdp

from causalnav.agents import (
    LEARNERS,
    METHODS,
    BOUCBQLearning,
    CBECBUCBQLearning,
    QLearningHyper,
    SHUCBQLearning,
    UCBQHyper,
    UCBQLearning,
    cached_policy_evaluator,
    eliminated_mask,
    make_agent,
    train,
)
from causalnav.agents.learners import CBUCBQLearning, _argmax_random_tie
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.model import learner_optimum, policy_value

NEW = ("cbe_q", "cbe_ucb_q", "bo_ucb_q", "sh_ucb_q", "cbce_q", "cbe_cb_ucb_q", "sr_cbc_q")
Q_FAMILY = [m for m in NEW if LEARNERS[m].hyper_field == "q"]
UCB_FAMILY = [m for m in NEW if LEARNERS[m].hyper_field == "ucb"]
ELIMINATING = ("cbe_q", "cbce_q", "cbe_ucb_q", "cbe_cb_ucb_q")
Q_HYPER = QLearningHyper(epsilon=0.2, lr_exponent=0.7)
UCB_HYPER = UCBQHyper(bonus_scale=0.005, horizon=5.0)


def _hyper(name: str):
    return Q_HYPER if LEARNERS[name].hyper_field == "q" else UCB_HYPER


def _agent(name, model, lo, hi, seed, hyper=None):
    return make_agent(name, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=hyper or _hyper(name),
                      q_bounds=(lo, hi), reward_range=model.reward_range, rng=np.random.default_rng(seed))


def test_new_learners_are_registry_rows_at_the_end_that_need_the_bounds():
    assert METHODS[:4] == ("q", "cbc_q", "ucb_q", "cb_ucb_q")  # the row index seeds the agent: old rows keep their seeds
    assert set(METHODS[4:]) == set(NEW)
    for name in NEW:
        spec = LEARNERS[name]
        assert spec.needs_bounds and spec.baseline == ("q" if spec.hyper_field == "q" else "ucb_q")
        assert spec.cls.name == name


@pytest.mark.parametrize("name", Q_FAMILY)
def test_q_family_greedy_policy_ends_optimal_on_random_confounded_mdps(name):
    # Noisy payouts and moves, causal bounds from a confounding demonstrator; Q-learning's
    # guarantee needs every surviving pair explored, which epsilon-greedy over the survivors does.
    for seed, model, lo, hi in problems(8):
        opt = learner_optimum(model)
        assert (lo <= opt.Q + 1e-9).all() and (opt.Q <= hi + 1e-9).all()
        agent = _agent(name, model, lo, hi, seed)
        train(TabularArenaEnv(model, max_episode_steps=30), agent, episodes=2000, max_steps=30, seed=seed, start_state=0)
        assert policy_value(model, agent.greedy_policy())[0] == pytest.approx(opt.V[0], abs=1e-6), seed


@pytest.mark.parametrize("name", ["cbc_q", *Q_FAMILY])
def test_a_pessimistic_start_reports_the_max_min_policy_first_and_still_ends_optimal(name):
    # q_init at the most pessimistic value the rewards allow: the projection puts the table at Q_lo, so
    # the learner's first greedy policy is the bounds' max-min policy (worth >= V_lo), and learning from
    # there must still reach an optimal policy, whether or not the max-min policy is optimal already.
    from causalnav.bounds import max_min_policy

    not_optimal_at_first = 0
    for seed, model, lo, hi in problems(8, floor=0.1):  # a floor of 0.25 leaves the max-min policy optimal in all 8
        opt = learner_optimum(model)
        hyper = QLearningHyper(epsilon=0.2, lr_exponent=0.7, q_init=float(model.reward_range[0]) / (1.0 - model.gamma))
        agent = _agent(name, model, lo, hi, seed, hyper=hyper)
        first = agent.greedy_policy()
        np.testing.assert_array_equal(first, max_min_policy(lo))
        assert policy_value(model, first)[0] >= lo.max(axis=1)[0] - 1e-9
        not_optimal_at_first += policy_value(model, first)[0] < opt.V[0] - 1e-6
        train(TabularArenaEnv(model, max_episode_steps=30), agent, episodes=2000, max_steps=30, seed=seed, start_state=0)
        assert policy_value(model, agent.greedy_policy())[0] == pytest.approx(opt.V[0], abs=1e-6), seed
    assert not_optimal_at_first >= 2  # the property is exercised where learning has something to fix


def test_the_safe_report_starts_at_the_max_min_policy_acts_as_cbc_q_and_learns_from_below():
    # SR-CBC-Q behaves exactly as CBC-Q with the same values and generator (same actions, same behaviour
    # table), whatever its report table does; the report starts at Q_lo and reaches an optimal policy
    # on problems where the max-min policy is not optimal.
    from causalnav.bounds import max_min_policy

    tried = 0
    for seed, model, lo, hi in problems(8, floor=0.1):
        opt = learner_optimum(model)
        sr, cbc = _agent("sr_cbc_q", model, lo, hi, seed), _agent("cbc_q", model, lo, hi, seed)
        np.testing.assert_array_equal(sr.greedy_policy(), max_min_policy(lo))
        assert sr.value(0) == pytest.approx(lo[0].max())
        first_optimal = policy_value(model, sr.greedy_policy())[0] >= opt.V[0] - 1e-6
        tried += not first_optimal
        for agent in (sr, cbc):
            train(TabularArenaEnv(model, max_episode_steps=30), agent, episodes=3000, max_steps=30, seed=seed, start_state=0)
        np.testing.assert_array_equal(np.array(sr.Q), np.array(cbc.Q))
        assert np.all(sr.q_table() >= lo - 1e-12) and np.all(sr.q_table() <= hi + 1e-12)
        assert policy_value(model, sr.greedy_policy())[0] == pytest.approx(opt.V[0], abs=1e-6), seed
    assert tried >= 2


def _valid_random_bounds(Q: np.ndarray, rng: np.random.Generator, width: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Intervals around Q* of random widths (some so narrow that actions are eliminated)."""
    return Q - width * rng.random(Q.shape) ** 2, Q + width * rng.random(Q.shape) ** 2


@pytest.mark.parametrize("name", UCB_FAMILY + ["ucb_q", "cb_ucb_q"])
def test_ucb_family_stays_optimistic_and_ends_optimal_on_deterministic_mdps(name):
    # UCB-Q's guarantee rests on optimism, Q_hat >= Q*; on deterministic problems it holds at
    # every step for UCB-Q by induction, and each use of valid bounds must keep it.
    hits = 0
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        model = random_goal_mdp(rng, deterministic=True)
        opt = learner_optimum(model)
        lo, hi = _valid_random_bounds(opt.Q, rng)
        lo[model.absorbing] = hi[model.absorbing] = 0.0
        hits += int(eliminated_mask(lo, hi).sum())
        agent = _agent(name, model, lo, hi, seed)
        env = TabularArenaEnv(model, max_episode_steps=30)
        survivors = ~eliminated_mask(lo, hi)
        s, _ = env.reset(seed=seed)
        for _ in range(20_000):
            a = agent.act(s)
            s2, r, term, trunc, _ = env.step(a)
            agent.update(s, a, r, s2, term)
            assert (agent.q_table()[survivors] >= opt.Q[survivors] - 1e-9).all()
            s = s2
            if term or trunc:
                s, _ = env.reset()
        assert policy_value(model, agent.greedy_policy())[0] == pytest.approx(opt.V[0], abs=1e-6), seed
    assert hits > 0  # the property was checked with eliminations in play


class _Recorder:
    """An environment wrapper that records every (state, action) the learner takes."""

    def __init__(self, env):
        self.env, self.taken, self.state = env, set(), None

    def reset(self, **kw):
        self.state, info = self.env.reset(**kw)
        return self.state, info

    def step(self, a):
        self.taken.add((int(self.state), int(a)))
        out = self.env.step(a)
        self.state = out[0]
        return out

    def close(self):
        self.env.close()


@pytest.mark.parametrize("name", ELIMINATING)
def test_eliminated_actions_are_never_taken_chosen_or_bootstrapped(name):
    checked = 0
    for seed, model, lo, hi in problems(6):
        out = eliminated_mask(lo, hi)
        env = _Recorder(TabularArenaEnv(model, max_episode_steps=30))
        agent = _agent(name, model, lo, hi, seed)
        train(env, agent, episodes=300, max_steps=30, seed=seed, start_state=0)
        assert not any(out[s, a] for s, a in env.taken)
        pi = agent.greedy_policy()
        assert not out[np.arange(model.n_states), pi].any()
        Q = agent.q_table()
        for s in range(model.n_states):
            assert agent.value(s) == pytest.approx(Q[s][~out[s]].max())  # the bootstrap and V_hat read survivors only
        checked += int(out.sum())
    assert checked > 0


class _EliminateInActOnly(CBUCBQLearning):
    """The naive combination that got stuck: CB-UCB-Q that only stops *choosing* eliminated actions."""

    name = "cb_ucb_q"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.keep = [[a for a in range(self.n_actions) if self.hi[s][a] >= max(self.lo[s])] for s in range(self.n_states)]

    def act(self, s):
        keep, row = self.keep[s], self.Q_hat[s]
        return keep[_argmax_random_tie([row[a] for a in keep], self._u.next())]


def _paper_reward_final_values(make, trials: int, episodes: int) -> tuple[list[float], float]:
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import MEASURE

    (run,) = prepare(["paper-reward"], trials=trials, episodes=episodes, seed=None)
    b = run.bounds
    model, s0 = b.scenario.model, b.scenario.start_state
    finals = []
    for spec in make_specs(run, ["cbe_cb_ucb_q"], trials=trials, purpose=MEASURE, out=None):
        env_seed, rng = spec.seeds()
        agent = make(n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=spec.hyper,
                     reward_range=model.reward_range, rng=rng, q_bounds=(b.values.Q_lo, b.values.Q_hi))
        evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0])
        res = train(spec.env(), agent, episodes=episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                    eval_policy_value=evaluate)
        finals.append(float(res.policy_values[-1]))
    return finals, float(b.optimum.V[s0])


def test_the_combination_that_got_stuck_no_longer_does():
    # Paper reward scenario, shipped UCB hyperparameters. Eliminating only in act() leaves
    # the eliminated action's never-updated entry in the bootstrap max and in the greedy
    # policy; once the optimal action's estimate falls below it (two missed goals), the
    # learner loops forever. The sound combination never reads eliminated entries.
    naive, v_star = _paper_reward_final_values(_EliminateInActOnly, trials=3, episodes=3000)
    assert min(naive) < v_star - 5.0  # the test can fail: this is the trap
    sound, _ = _paper_reward_final_values(CBECBUCBQLearning, trials=3, episodes=3000)
    assert sound == pytest.approx([v_star] * 3, abs=1e-6)


def test_shaping_by_v_hi_is_ucb_q_started_at_v_hi_with_its_bootstrap_capped():
    # Potential-based shaping from a zero table equals the unshaped learner started at the
    # potential (Wiewiora 2003); SH-UCB-Q's tables must match that reference step for step.
    rng = np.random.default_rng(3)
    model = random_goal_mdp(rng)
    opt = learner_optimum(model)
    lo, hi = _valid_random_bounds(opt.Q, rng)
    lo[model.absorbing] = hi[model.absorbing] = 0.0
    hyper = UCBQHyper(bonus_scale=0.05, horizon=4.0)
    sh = SHUCBQLearning(n_states=5, n_actions=3, gamma=0.9, hyper=hyper, reward_range=model.reward_range,
                        rng=np.random.default_rng(0), q_bounds=(lo, hi))
    ref = UCBQLearning(n_states=5, n_actions=3, gamma=0.9, hyper=hyper, reward_range=model.reward_range, rng=np.random.default_rng(0))
    v_hi = hi.max(axis=1)
    ref.Q = [[float(v)] * 3 for v in v_hi]
    ref.Q_hat = [list(row) for row in ref.Q]
    ref._bonus_coef = sh._bonus_coef  # the same bonus: shaping is the only difference under test
    env = TabularArenaEnv(model, max_episode_steps=30)
    s, _ = env.reset(seed=1)
    for _ in range(3000):
        a = int(rng.integers(3))
        s2, r, term, trunc, _ = env.step(a)
        sh.update(s, a, r, s2, term)
        k = ref.N[s][a] = ref.N[s][a] + 1
        alpha = (ref.horizon + 1) / (ref.horizon + k)
        w = 0.0 if term else min(max(ref.Q_hat[s2]), v_hi[s2])
        ref.Q[s][a] = ref.Q_hat[s][a] = (1 - alpha) * ref.Q[s][a] + alpha * (r + ref.bonus(k) + 0.9 * w)
        s = s2
        if term or trunc:
            s, _ = env.reset()
    np.testing.assert_allclose(sh.q_table(), np.array(ref.Q_hat), atol=1e-9)
    assert [sh.value(x) for x in range(5)] == pytest.approx([min(max(row), v) for row, v in zip(ref.Q_hat, v_hi)])


def test_bo_ucb_q_stays_in_the_bounds_and_leaves_a_known_pair_at_its_value():
    rng = np.random.default_rng(5)
    model = random_goal_mdp(rng)
    opt = learner_optimum(model)
    lo, hi = _valid_random_bounds(opt.Q, rng)
    lo[1, 2] = hi[1, 2] = opt.Q[1, 2]  # point-identified: no width, so no bonus and no room to move
    agent = BOUCBQLearning(n_states=5, n_actions=3, gamma=0.9, hyper=UCBQHyper(bonus_scale=0.5, horizon=4.0, bound_check=False),
                           reward_range=model.reward_range, rng=np.random.default_rng(0), q_bounds=(lo, hi))
    np.testing.assert_array_equal(agent.q_table(), hi)  # optimism from the bounds: it starts at Q_hi
    env = TabularArenaEnv(model, max_episode_steps=30)
    s, _ = env.reset(seed=2)
    for _ in range(3000):
        a = int(rng.integers(3))
        s2, r, term, trunc, _ = env.step(a)
        agent.update(s, a, r, s2, term)
        Q = agent.q_table()
        assert (Q >= lo - 1e-12).all() and (Q <= hi + 1e-12).all()
        s = s2
        if term or trunc:
            s, _ = env.reset()
    assert agent.N[1][2] > 0 and agent.q_table()[1, 2] == opt.Q[1, 2]


def test_every_new_learner_runs_through_a_config_and_the_trial_runner():
    import dataclasses

    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import MEASURE, run_trials

    (run,) = prepare(["paper-transition"], trials=1, episodes=30, seed=None)
    L = dataclasses.replace(run.learning, methods=tuple(METHODS))  # validated against the registry
    run = dataclasses.replace(run, config=dataclasses.replace(run.config, learning=L))
    specs = make_specs(run, L.methods, trials=1, purpose=MEASURE, out=None)
    results = run_trials(specs, workers=1, desc="", show_progress=False)
    v_star = float(run.bounds.optimum.V[run.bounds.scenario.start_state])
    assert len(specs) == len(results) == len(METHODS)
    for spec, res in zip(specs, results, strict=True):
        assert res["policy_values"].shape == (30,) and (res["policy_values"] <= v_star + 1e-9).all(), spec.method


def _make(name, lo, hi, hyper, seed=0):
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return make_agent(name, n_states=lo.shape[0], n_actions=lo.shape[1], gamma=0.9, hyper=hyper, q_bounds=(lo, hi),
                      reward_range=(0.0, 1.0), rng=np.random.default_rng(seed))


def test_cbce_q_starts_inside_the_box():
    lo, hi = [[0.0, -2.0, 1.0]], [[0.5, 3.0, 2.0]]
    agent = _make("cbce_q", lo, hi, QLearningHyper(epsilon=0.2, lr_exponent=0.7, q_init=2.5))
    np.testing.assert_array_equal(agent.q_table(), [[0.5, 2.5, 2.0]])
    agent = _make("cbe_q", lo, hi, QLearningHyper(epsilon=0.2, lr_exponent=0.7, q_init=-1.0))
    np.testing.assert_array_equal(agent.q_table(), [[0.0, -1.0, 1.0]])  # CBE-Q: only the floor


def test_cbe_q_value_and_bootstrap_ignore_an_eliminated_action():
    """Action 1 (Q_hi 0.5 < Q_lo 1 of action 0) keeps its high start, but V_hat and the bootstrap skip it."""
    agent = _make("cbe_q", [[1.0, 0.0], [0.0, 0.0]], [[2.0, 0.5], [10.0, 10.0]],
                  QLearningHyper(epsilon=0.2, lr_exponent=0.7, q_init=5.0, bound_check=False))
    assert agent.keep[0] == [0]
    agent.update(0, 0, 1.5, 1, True)  # alpha = 1: Q(0, 0) = 1.5
    assert agent.Q[0][1] == 5.0 and agent.value(0) == 1.5
    agent.update(1, 0, 0.0, 0, False)
    assert agent.Q[1][0] == pytest.approx(0.9 * 1.5)


def test_cbe_q_explores_every_surviving_action_and_no_other():
    agent = _make("cbe_q", [[1.0, 0.0, 0.0, 0.0]], [[2.0, 0.5, 1.5, 3.0]], QLearningHyper(epsilon=1.0, lr_exponent=0.7))
    assert agent.keep[0] == [0, 2, 3]
    assert {agent.act(0) for _ in range(300)} == {0, 2, 3}


@pytest.mark.parametrize("name", ["cbe_ucb_q", "cbe_cb_ucb_q"])
def test_the_probe_tries_every_action_eliminated_or_not(name):
    agent = _make(name, [[1.0, 0.0, 0.0]], [[2.0, 0.5, 1.5]], UCBQHyper(bonus_scale=0.005, horizon=5.0, probe=1.0))
    assert agent.keep[0] == [0, 2]
    assert {agent.act(0) for _ in range(300)} == {0, 1, 2}


def test_an_untried_action_brought_back_by_a_widened_bound_restarts_optimistic():
    """CB-UCB-Q + elim.: action 1 (capped at Q_hi = -5) is eliminated; the data refute Q_lo(0, 0) = 0.8, every bound is
    dropped, and the untried action 1 restarts at r_max / (1 - gamma), above the tried action, so it is taken next."""
    agent = _make("cbe_cb_ucb_q", [[0.8, -6.0]], [[0.9, -5.0]], UCBQHyper(bonus_scale=0.005, horizon=5.0))
    assert agent.keep[0] == [0] and agent.Q_hat[0][1] == -5.0
    for _ in range(2000):
        agent.update(0, 0, 0.1, 0, True)
        if agent.contradictions():
            break
    assert agent.contradictions() and agent.keep[0] == [0, 1] and agent.N[0][1] == 0
    assert agent.Q_hat[0][1] == agent.Q[0][1] == pytest.approx(1.0 / (1 - 0.9))
    assert agent.act(0) == 1


def test_sh_ucb_q_bonus_is_the_documented_one():
    """b'_k = c * spread * sqrt(H * iota(k) / k), spread = max(0, max_s V_hi) - min(0, min_s V_lo)."""
    lo, hi = np.array([[-1.0, 0.5], [0.2, 0.3]]), np.array([[2.0, 1.0], [0.4, 3.0]])
    c, H, delta = 0.01, 5.0, 0.05
    agent = _make("sh_ucb_q", lo, hi, UCBQHyper(bonus_scale=c, horizon=H, delta=delta))
    spread = 3.0 - 0.0
    for k in (1, 2, 10):
        iota = np.log(2 * 2 * (k + 1) * (k + 2) / delta)
        assert agent.bonus(k) == pytest.approx(c * spread * np.sqrt(H * iota / k))
