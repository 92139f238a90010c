"""When the bounds are wrong: the bound test's confidence and power, silence under valid bounds, identical paper curves, and a deliberately wrong prior."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from bound_problems import problems

from causalnav.agents import LEARNERS, BoundMonitor, Contradiction, UCBQLearning, cached_policy_evaluator, make_agent, train
from causalnav.agents.bound_check import contradictions_array, contradictions_records, stamp_episodes
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.model import policy_value

CAUSAL = tuple(m for m, spec in LEARNERS.items() if spec.needs_bounds)


def _one_pair_monitor(q_lo: float, q_hi: float, *, delta: float, reward_range=(0.0, 1.0)) -> BoundMonitor:
    return BoundMonitor([[q_lo]], [[q_hi]], gamma=0.9, reward_range=reward_range, delta=delta)


def test_the_test_fires_under_valid_bounds_less_often_than_its_delta():
    # The worst case allowed by H0: the pair's mean sits exactly on both bounds (a terminal
    # step with a Bernoulli reward of mean Q_lo = Q_hi).
    rng = np.random.default_rng(0)
    delta, runs, visits = 0.2, 300, 2000
    fired = 0
    for _ in range(runs):
        mon = _one_pair_monitor(0.5, 0.5, delta=delta)
        rewards = (rng.random(visits) < 0.5).astype(float)
        fired += any(mon.observe(0, 0, float(r), 0, 0.0, True) for r in rewards)
    assert fired / runs <= delta


def test_the_test_finds_a_violation_within_the_visits_its_radius_predicts():
    # Mean 0.7 against Q_hi = 0.4: the radius R sqrt(log(1 / delta_j) / 2n), with R = 1 here,
    # drops below 0.3 after about log(4 / delta * (j+1)(j+2)) / (2 * 0.3**2) visits.
    rng = np.random.default_rng(1)
    mon = _one_pair_monitor(0.0, 0.4, delta=0.01)
    for k in range(5000):
        if mon.observe(0, 0, float(rng.random() < 0.7), 0, 0.0, True):
            break
    (c,) = mon.contradictions()
    assert (c.state, c.action, c.side, c.bound) == (0, 0, "upper", 0.4)
    assert c.mean_target - c.bound > c.radius
    predicted = math.log(4 / 0.01 * 40 * 41) / (2 * 0.25**2)  # a generous gap (0.25 of the 0.3) and test index
    assert c.visits <= 1.25 * predicted
    assert mon.hi[0][0] == 1.0 / (1 - 0.9)  # widened to the trivial bound r_max / (1 - gamma)


@pytest.mark.parametrize("name", CAUSAL)
def test_valid_causal_bounds_are_never_contradicted(name):
    for seed, model, lo, hi in problems(6):
        hyper = LEARNERS[name].hyper_type(**({"epsilon": 0.2, "lr_exponent": 0.7} if LEARNERS[name].hyper_field == "q"
                                             else {"bonus_scale": 0.005, "horizon": 5.0}))
        agent = make_agent(name, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=hyper,
                           q_bounds=(lo, hi), reward_range=model.reward_range, rng=np.random.default_rng(seed))
        res = train(TabularArenaEnv(model, max_episode_steps=30), agent, episodes=1500, max_steps=30, seed=seed, start_state=0)
        assert res.contradictions == (), (seed, res.contradictions)


def _paper_run(name: str, episodes: int):
    from causalnav.experiments.reproduce import prepare

    (run,) = prepare([name], trials=1, episodes=episodes, seed=None)
    return run


def _train_on(run, method: str, q_lo, q_hi, *, episodes: int, **hyper_changes):
    from causalnav.experiments.reproduce import make_specs
    from causalnav.experiments.trials import MEASURE

    (spec,) = make_specs(run, [method], trials=1, purpose=MEASURE, out=None)
    b = run.bounds
    model, s0 = b.scenario.model, b.scenario.start_state
    env_seed, rng = spec.seeds()
    agent = make_agent(method, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma,
                       hyper=dataclasses.replace(spec.hyper, **hyper_changes), q_bounds=(q_lo, q_hi),
                       reward_range=model.reward_range, rng=rng)
    evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0])
    return train(spec.env(), agent, episodes=episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                 eval_policy_value=evaluate)


@pytest.mark.parametrize("scenario", ["paper-reward", "paper-transition"])
def test_the_paper_learners_curves_are_unchanged_by_a_test_that_never_fires(scenario):
    run = _paper_run(scenario, 1500)
    b = run.bounds
    for method in ("cbc_q", "cb_ucb_q"):
        on = _train_on(run, method, b.values.Q_lo, b.values.Q_hi, episodes=1500)
        off = _train_on(run, method, b.values.Q_lo, b.values.Q_hi, episodes=1500, bound_check=False)
        assert on.contradictions == ()
        np.testing.assert_array_equal(on.values, off.values)
        np.testing.assert_array_equal(on.policy_values, off.policy_values)
        np.testing.assert_array_equal(on.lengths, off.lengths)


def _wrong_prior(run, kind: str):
    """The reward scenario's bounds, shifted at [4, 3] (on the optimal path) so that they exclude Q* there.

    "promise": the worst action, 'down', gets [V* + 1, V* + 2]: every learner that clips from
    below or eliminates is lured to it (its lower bound also eliminates the optimal 'up').
    "warning": the optimal 'up' into the goal gets an interval 7 below the runner-up's value.
    """
    b = run.bounds
    s = b.scenario.state([4, 3])
    Q, V = b.optimum.Q, b.optimum.V
    lo, hi = b.values.Q_lo.copy(), b.values.Q_hi.copy()
    if kind == "promise":
        a = int(np.argmin(Q[s]))
        lo[s, a], hi[s, a] = V[s] + 1.0, V[s] + 2.0
        return lo, hi, (s, a, "lower")
    a = int(np.argmax(Q[s]))
    width = hi[s, a] - lo[s, a]
    hi[s, a] = np.sort(Q[s])[-2] - 7.0
    lo[s, a] = hi[s, a] - width
    return lo, hi, (s, a, "upper")


# The learners whose behaviour the false promise reaches: those that hold estimates at Q_lo or eliminate by it.
# CB-UCB-Q and SH-UCB-Q read only the upper bounds, try the promised action once (optimism) and move on.
USES_Q_LO = tuple(m for m in CAUSAL if m not in ("cb_ucb_q", "sh_ucb_q"))


@pytest.mark.parametrize("name", CAUSAL)
def test_a_false_promise_on_the_optimal_path_is_found_and_the_learner_ends_optimal(name):
    run = _paper_run("paper-reward", 3000)
    lo, hi, pair = _wrong_prior(run, "promise")
    assert lo[pair[0], pair[1]] > run.bounds.optimum.Q[pair[0], pair[1]]  # the shifted bounds exclude Q*
    res = _train_on(run, name, lo, hi, episodes=3000)
    assert res.policy_values[-1] == pytest.approx(run.bounds.optimum.V[run.bounds.scenario.start_state], abs=1e-6)
    found = {(c.state, c.action, c.side): c for c in res.contradictions}
    if name in USES_Q_LO:
        assert pair in found and 1 <= found[pair].episode <= 3000
    assert all(c.side == "lower" for c in res.contradictions)  # nothing valid was blamed in the other direction


# A too-low cap on the optimal action repels the learner; only exploration reaches it. CBC-Q and SR-CBC-Q (which
# acts as CBC-Q) explore by epsilon-greedy, SH-UCB-Q's optimism is per state (V_hi), the others need the probe.
# CB-UCB-Q also avoids the route to [4, 3] and is not rescued by a 5% probe within the budget.
REPELLED = {"cbc_q": 0.0, "sr_cbc_q": 0.0, "sh_ucb_q": 0.0, "cbe_q": 0.05, "cbce_q": 0.05, "cbe_ucb_q": 0.05, "bo_ucb_q": 0.05,
            "cbe_cb_ucb_q": 0.05}


@pytest.mark.parametrize("name", sorted(REPELLED))
def test_a_false_warning_on_the_optimal_action_is_found_by_exploration(name):
    run = _paper_run("paper-reward", 3000)
    lo, hi, pair = _wrong_prior(run, "warning")
    assert hi[pair[0], pair[1]] < run.bounds.optimum.Q[pair[0], pair[1]]
    res = _train_on(run, name, lo, hi, episodes=3000, probe=REPELLED[name])
    assert res.policy_values[-1] == pytest.approx(run.bounds.optimum.V[run.bounds.scenario.start_state], abs=1e-6)
    assert pair in {(c.state, c.action, c.side) for c in res.contradictions}


@pytest.mark.parametrize("scope", ["all", "pair"])
def test_a_contradiction_drops_every_bound_or_only_its_own(scope):
    from causalnav.experiments.reproduce import make_specs
    from causalnav.experiments.trials import MEASURE

    run = _paper_run("paper-reward", 300)
    lo, hi, pair = _wrong_prior(run, "promise")
    (spec,) = make_specs(run, ["cbce_q"], trials=1, purpose=MEASURE, out=None)
    model = run.bounds.scenario.model
    env_seed, rng = spec.seeds()
    agent = make_agent("cbce_q", n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma,
                       hyper=dataclasses.replace(spec.hyper, bound_check_scope=scope), q_bounds=(lo, hi),
                       reward_range=model.reward_range, rng=rng)
    res = train(spec.env(), agent, episodes=300, max_steps=spec.max_steps, seed=env_seed, start_state=run.bounds.scenario.start_state)
    assert (res.contradictions[0].state, res.contradictions[0].action, res.contradictions[0].side) == pair
    trivial_lo = model.reward_range[0] / (1 - model.gamma)
    now_lo, now_hi = np.array(agent.lo), np.array(agent.hi)
    s, a, _ = pair
    assert now_lo[s, a] == trivial_lo
    untouched = np.ones_like(lo, dtype=bool)
    untouched[s, a] = False
    if scope == "all":  # the learner continues as Q-learning (every bound trivial) ...
        assert (now_lo == trivial_lo).all() and (now_hi == model.reward_range[1] / (1 - model.gamma)).all()
        assert (agent.greedy_policy() >= 0).all() and all(len(k) == model.n_actions for k in agent.keep)
    else:  # ... or keeps every bound the data did not contradict
        found = {(c.state, c.action) for c in res.contradictions}
        for x, y in found:
            untouched[x, y] = False
        np.testing.assert_array_equal(now_lo[untouched], lo[untouched])
        np.testing.assert_array_equal(now_hi, hi)


def test_contradictions_reach_the_trial_file_as_plain_data(tmp_path):
    from causalnav.experiments.reproduce import make_specs
    from causalnav.experiments.trials import CONTRADICTIONS, MEASURE, contradicted_pairs, load_finished, run_trial

    run = _paper_run("paper-reward", 300)
    lo, hi, pair = _wrong_prior(run, "promise")
    (spec,) = make_specs(run, ["cbce_q"], trials=1, purpose=MEASURE, out=None)
    spec = dataclasses.replace(spec, q_lo=lo, q_hi=hi, path=str(tmp_path / "trial-000.npz"))
    out = run_trial(spec)
    back = load_finished(spec.path, spec.fingerprint())
    np.testing.assert_array_equal(back[CONTRADICTIONS], out[CONTRADICTIONS])
    records = contradicted_pairs([spec], [back], cell=run.bounds.scenario.cell)["reward"]["cbce_q"][0]
    assert json.loads(json.dumps(records)) == records
    assert {"state": [4, 3], "action": pair[1], "side": "lower"}.items() <= records[0].items()
    assert 1 <= records[0]["episode"] <= 300


def test_episodes_are_stamped_from_the_step_counts():
    found = tuple(Contradiction(state=0, action=1, side="upper", step=k, visits=1, statistic="Z", mean_target=0.0, bound=0.0,
                                radius=0.0) for k in (1, 3, 4, 10))
    stamped = stamp_episodes(found, np.array([3, 1, 6]))
    assert [c.episode for c in stamped] == [1, 1, 2, 3]
    arr = contradictions_array(stamped)
    assert arr.shape == (4, 4) and arr[:, 3].tolist() == [1, 1, 2, 3]
    assert contradictions_records(arr)[0] == {"state": 0, "action": 1, "side": "upper", "episode": 1}
    assert contradictions_array(()).shape == (0, 4)


UCB_CAUSAL = tuple(m for m in CAUSAL if LEARNERS[m].hyper_field == "ucb")


@pytest.mark.parametrize("name", UCB_CAUSAL)
def test_a_ucb_learner_whose_bounds_are_dropped_starts_ucb_q_afresh(name):
    """One state, two actions, every return 0 and lower bounds of 5: the first fired test drops the bounds.

    At that moment every estimate goes back to UCB-Q's start ``r_max / (1 - gamma) = 10``
    (in shaped terms ``10 - Phi``, ``Phi = max Q_hi = 8``) and every count to 0; the later
    fires of the other action are only reported.
    """
    from causalnav.agents import UCBQHyper

    lo, hi = np.full((1, 2), 5.0), np.full((1, 2), 8.0)
    agent = make_agent(name, n_states=1, n_actions=2, gamma=0.9, hyper=UCBQHyper(bonus_scale=0.0, horizon=5.0),
                       q_bounds=(lo, hi), reward_range=(0.0, 1.0), rng=np.random.default_rng(0))
    start = 1.0 / (1.0 - 0.9) - (8.0 if name == "sh_ucb_q" else 0.0)
    visits = 0
    while not agent.contradictions():
        agent.update(0, 0, 0.0, 0, True)
        visits += 1
        assert visits < 500, "the test never fired"
    assert agent.N == [[0, 0]]
    assert agent.Q_hat == [[start, start]] and agent.Q == [[start, start]]
    for _ in range(3):
        agent.update(0, 0, 0.0, 0, True)
    while len(agent.contradictions()) < 2:
        agent.update(0, 1, 0.0, 0, True)
        visits += 1
        assert visits < 1000, "the other action's test never fired"
    assert agent.N[0][0] == 3 and agent.Q_hat[0][0] == pytest.approx(0.0 - (8.0 if name == "sh_ucb_q" else 0.0))
    # And UCB-Q's bonus from then on (SH-UCB-Q's is scaled by the bounds' spread until they fall).
    hyper = UCBQHyper(bonus_scale=0.01, horizon=5.0)
    agent = make_agent(name, n_states=1, n_actions=2, gamma=0.9, hyper=hyper, q_bounds=(lo, hi), reward_range=(0.0, 2.0),
                       rng=np.random.default_rng(0))
    while not agent.contradictions():
        agent.update(0, 0, 0.0, 0, True)
    ucb = UCBQLearning(n_states=1, n_actions=2, gamma=0.9, hyper=hyper, reward_range=(0.0, 2.0), rng=np.random.default_rng(0))
    assert [agent.bonus(k) for k in (1, 7)] == [ucb.bonus(k) for k in (1, 7)]


# Trials of the reward scenario whose UCB learner, given bounds from data drawn under the swapped
# prior, stayed trapped after dropping the bounds while it kept its table (cb_ucb_q's trial 1 was
# not trapped: there the bounds fall only at episode 4,942, and starting afresh must still converge).
TRAPPED = [("cbe_ucb_q", 0), ("bo_ucb_q", 0), ("sh_ucb_q", 1), ("cbe_cb_ucb_q", 2), ("cb_ucb_q", 1)]


@pytest.mark.parametrize(("name", "trial"), TRAPPED)
def test_dropping_wrong_bounds_frees_a_ucb_learner(name, trial):
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import MEASURE

    (run,) = prepare(["paper-reward"], trials=trial + 1, episodes=10_000, seed=None)
    cfg = run.config
    wrong = compute_bounds(dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, context_prior=(0.8, 0.2)))).values
    b = run.bounds
    model, s0 = b.scenario.model, b.scenario.start_state
    assert ((wrong.Q_lo > b.optimum.Q + 1e-9) | (wrong.Q_hi < b.optimum.Q - 1e-9)).sum() > 40  # far from the truth
    spec = make_specs(run, [name], trials=trial + 1, purpose=MEASURE, out=None)[trial]
    env_seed, rng = spec.seeds()
    agent = make_agent(name, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma,
                       hyper=dataclasses.replace(spec.hyper, bound_check=True, bound_check_scope="all"),
                       q_bounds=(wrong.Q_lo, wrong.Q_hi), reward_range=model.reward_range, rng=rng)
    res = train(spec.env(), agent, episodes=10_000, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                eval_policy_value=cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0]))
    assert res.contradictions
    assert res.policy_values[-1] == pytest.approx(b.optimum.V[s0], abs=1e-6)


@pytest.mark.parametrize("scope", ["all", "pair"])
def test_each_side_of_a_pair_is_reported_once_and_widened_to_the_trivial_bound(scope):
    """Two pairs whose caps are too low (means 0.7 against Q_hi = 0.4): each fires once, on its upper side.

    With ``"all"`` the first fire widens every bound and the second changes nothing more; with
    ``"pair"`` each fire widens its own cap. Either way a side, once contradicted, is not tested
    again, so thousands of further visits add no report.
    """
    rng = np.random.default_rng(3)
    mon = BoundMonitor([[0.0, 0.0]], [[0.4, 0.4]], gamma=0.9, reward_range=(0.0, 1.0), delta=0.01, scope=scope)
    trivial_hi = 1.0 / (1 - 0.9)
    changes = []
    for a in (0, 1):
        for _ in range(5000):
            if mon.observe(0, a, float(rng.random() < 0.7), 0, 0.0, True):
                changes.append(list(mon.changed))
                break
        assert mon.hi[0][a] == trivial_hi
    assert [(c.action, c.side) for c in mon.contradictions()] == [(0, "upper"), (1, "upper")]
    assert all(c.statistic in ("Z", "T") and c.mean_target > c.bound + c.radius for c in mon.contradictions())
    assert changes == ([[0], []] if scope == "all" else [[0], [0]])
    for _ in range(3000):
        for a in (0, 1):
            mon.observe(0, a, float(rng.random() < 0.7), 0, 0.0, True)
    assert len(mon.contradictions()) == 2


def _reference_fire(gap: float, spread: float, *, pairs: int, delta: float, first: int, growth: float) -> tuple[int, int, float]:
    """Where the module docstring's schedule first rejects a constant target ``gap`` beyond its bound.

    Test points: ``first``, then ``max(n + 1, ceil(growth * n))``; at the ``j``-th (0-based) the
    radius is ``spread * sqrt((log(4 S A / delta) + log((j + 1)(j + 2))) / (2 n))``.
    Returns (test index, visits, radius) of the first test whose radius is below the gap.
    """
    n, j = first, 0
    while True:
        radius = spread * math.sqrt((math.log(4 * pairs / delta) + math.log((j + 1) * (j + 2))) / (2 * n))
        if gap > radius:
            return j, n, radius
        n, j = max(n + 1, math.ceil(n * growth)), j + 1


@pytest.mark.parametrize("side", ["upper", "lower"])
@pytest.mark.parametrize(("delta", "first", "growth", "gap"), [
    (0.01, 8, 1.25, 0.6), (0.05, 1, 1.01, 0.3), (0.2, 3, 2.0, 0.15), (0.001, 20, 1.5, 0.45),
])
def test_the_test_fires_at_the_first_scheduled_visit_whose_radius_is_below_the_gap(side, delta, first, growth, gap):
    """A deterministic terminal reward ``gap`` beyond one bound of one of 6 pairs: the fire is at the predicted visit, not before.

    Every target equals the reward here (terminal steps), so the mean is exact and the visit
    at which the test fires, its index in the schedule and its radius follow from the
    documented schedule alone. The spread is the reward span plus ``gamma`` times the
    spread of the value bounds (with 0 for terminal states).
    """
    S, A, gamma = 3, 2, 0.9
    q_lo, q_hi = (0.0, 1.0 - gap) if side == "upper" else (gap, 1.0)
    lo = [[q_lo] * A for _ in range(S)]
    hi = [[q_hi] * A for _ in range(S)]
    mon = BoundMonitor(lo, hi, gamma=gamma, reward_range=(0.0, 1.0), delta=delta, first=first, growth=growth, scope="pair")
    value_spread = q_hi if side == "lower" else q_lo  # one non-negative value bound everywhere, and 0 at terminal states
    j, visits, radius = _reference_fire(gap, 1.0 + gamma * value_spread, pairs=S * A, delta=delta, first=first, growth=growth)
    reward = 1.0 if side == "upper" else 0.0
    fired_at = next(k for k in range(1, 100_000) if mon.observe(1, 1, reward, 0, 0.0, True))
    assert fired_at == visits
    (c,) = mon.contradictions()
    assert (c.state, c.action, c.side, c.visits, c.step) == (1, 1, side, visits, visits)
    # On terminal steps all targets are the reward and T's spread is Y's and Z's: the statistic checked first fires.
    assert c.statistic == ("Z" if side == "upper" else "Y")
    assert c.radius == pytest.approx(radius, rel=1e-12)
    assert c.mean_target == pytest.approx(reward, abs=1e-12)
    assert mon.tests[1 * A + 1] == j + 1
    # The fired side is out of the tables of that pair only (scope "pair"), the other pairs untouched.
    widened = mon.hi if side == "upper" else mon.lo
    assert widened[1][1] == (1.0 if side == "upper" else 0.0) / (1 - gamma)
    assert all(widened[s][a] == (q_hi if side == "upper" else q_lo) for s in range(S) for a in range(A) if (s, a) != (1, 1))


@pytest.mark.parametrize("side", ["upper", "lower"])
@pytest.mark.parametrize(("delta", "first", "growth"), [(0.01, 8, 1.25), (0.1, 2, 1.5)])
def test_a_bound_held_up_by_its_own_value_on_a_self_loop_is_found_by_the_t_statistic_alone(side, delta, first, growth):
    """A self-loop whose wrong bound the learner's value sits on: only ``T`` sees it, at the predicted visit.

    Lower side: every payout 0, a floor of 5 on every pair of the loop's state; a learner held at
    that floor bootstraps from ``w = 5``, so ``T = 0.9 * 5 = 4.5``, 0.5 below the floor, while ``Y``
    (from ``V_hi = 10``) and ``Z`` (from ``V_lo = 5``, against a cap of 10) agree with the bounds.
    Upper side, mirrored: every payout 1, a cap of 5, ``w`` held there, ``T = 5.5``, 0.5 above it.
    The fire comes from ``T`` on the tested side of pair (1, 2) only, at the first test point of the
    documented schedule whose radius (``T``'s spread: the reward span plus ``gamma`` times the range
    of the value bounds, 0 included) is below 0.5.
    """
    S, A, gamma = 2, 3, 0.9
    if side == "lower":
        lo, hi, reward, held = [[5.0] * A for _ in range(S)], [[10.0] * A for _ in range(S)], 0.0, 5.0
    else:
        lo, hi, reward, held = [[0.0] * A for _ in range(S)], [[5.0] * A for _ in range(S)], 1.0, 5.0
    mon = BoundMonitor(lo, hi, gamma=gamma, reward_range=(0.0, 1.0), delta=delta, first=first, growth=growth, scope="pair")
    target = reward + gamma * held
    gap = (5.0 - target) if side == "lower" else (target - 5.0)
    v_lo, v_hi = [max(row) for row in lo], [max(row) for row in hi]
    spread_t = 1.0 + gamma * (max(0.0, max(v_hi)) - min(0.0, min(v_lo)))
    j, visits, radius = _reference_fire(gap, spread_t, pairs=S * A, delta=delta, first=first, growth=growth)
    fired_at = next(k for k in range(1, 200_000) if mon.observe(1, 2, reward, 1, held, False))
    assert fired_at == visits
    (c,) = mon.contradictions()
    assert (c.state, c.action, c.side, c.statistic, c.visits) == (1, 2, side, "T", visits)
    assert c.mean_target == pytest.approx(target, abs=1e-12)
    assert c.radius == pytest.approx(radius, rel=1e-12)
    assert mon.tests[1 * A + 2] == j + 1
    widened = mon.lo if side == "lower" else mon.hi
    assert widened[1][2] == (0.0 if side == "lower" else 1.0) / (1 - gamma)
    assert all(widened[s][a] == 5.0 for s in range(S) for a in range(A) if (s, a) != (1, 2))
    # The other side of the pair is still tested, and the data never contradict it.
    for _ in range(5 * visits):
        mon.observe(1, 2, reward, 1, held, False)
    assert [c.side for c in mon.contradictions()] == [side]


@pytest.mark.parametrize("order", [("upper", "lower"), ("lower", "upper")])
def test_both_sides_of_a_pair_fire_in_turn_and_then_it_is_tested_no_more(order):
    """Payouts that move (1 until one side fires, then 0, or the reverse) contradict first one bound, then the other.

    Each side is found by its own statistic (``Z`` above, ``Y`` below) and only once; the side
    found first no longer blocks the other's test, and once both are out no later scheduled test
    reports a change.
    """
    mon = BoundMonitor([[0.4]], [[0.6]], gamma=0.9, reward_range=(0.0, 1.0), delta=0.01, scope="pair")
    for side in order:
        reward = 1.0 if side == "upper" else 0.0
        assert any(mon.observe(0, 0, reward, 0, 0.0, True) for _ in range(200_000)), f"the {side} bound was never found"
    assert [(c.side, c.statistic) for c in mon.contradictions()] == [(s, "Z" if s == "upper" else "Y") for s in order]
    assert mon.lo[0][0] == 0.0 and mon.hi[0][0] == 1.0 / (1 - 0.9)
    assert not any(mon.observe(0, 0, float(k % 2), 0, 0.0, True) for k in range(20_000))
    assert len(mon.contradictions()) == 2
