"""Small contracts the rest relies on: every validation error names the field and the value, the edges of each
valid range are accepted, the training loop counts the steps it takes, and the bounds name the joint at fault."""

from __future__ import annotations

import math

import numpy as np
import pytest

from causalnav.agents import QLearningHyper, UCBQHyper, make_agent, train
from causalnav.bounds import reward_bounds, transition_bounds
from causalnav.bounds.lp import InfeasiblePriorError, lp_reward_bounds
from causalnav.experiments.config import GridConfig, LearningConfig
from causalnav.tabular.arena import parse_map
from causalnav.tabular.demonstrator import DemonstratorConfig, DemonstratorRule
from causalnav.tabular.env import TabularArenaEnv
from causalnav.tabular.scenario import GoalSpec, ScenarioConfig, SlipSpec, build_model

MAP = "R..\n...\n.S."
GOAL = GoalSpec(label="R", reward=1.0, hit_probability=(0.5, 0.5))


@pytest.mark.parametrize(
    "make,message",
    [
        (lambda: QLearningHyper(epsilon=1.5), r"epsilon must lie in \[0, 1\], got 1.5"),
        (lambda: QLearningHyper(lr_exponent=0.5), r"lr_exponent must lie in \(0.5, 1\] \(Robbins-Monro\), got 0.5"),
        (lambda: QLearningHyper(q_init=math.inf), r"^q_init must be finite$"),
        (lambda: UCBQHyper(bonus_scale=math.nan), r"bonus_scale must be a finite number >= 0, got nan"),
        (lambda: UCBQHyper(horizon=0.5), r"horizon must be a finite number >= 1, got 0.5"),
        (lambda: UCBQHyper(horizon_tolerance=0.0), r"horizon_tolerance must lie in \(0, 1\), got 0.0"),
        (lambda: UCBQHyper(delta=1.0), r"delta must lie in \(0, 1\), got 1.0"),
        (lambda: GridConfig(q_epsilon=()), r"^grid.q_epsilon must list at least one value$"),
        (lambda: GridConfig(trials=0), r"^grid.trials must be a positive whole number up to 10000, got 0$"),
        (lambda: LearningConfig(trials=0), r"trials must be positive, got 0"),
        (lambda: LearningConfig(episodes=0), r"episodes must be positive, got 0"),
        (lambda: LearningConfig(max_steps=0), r"max_steps must be positive, got 0"),
        (lambda: LearningConfig(band=0.0), r"band must be a finite positive number, got 0.0"),
        (lambda: LearningConfig(methods=()), r"^methods must name at least one learner$"),
        (lambda: LearningConfig(methods=("q", "sarsa")), r"unknown learner 'sarsa'; choose from \['q', 'cbc_q', 'ucb_q', 'cb_ucb_q', "),
        (lambda: LearningConfig(methods=("q", "q")), r"^methods lists a learner twice$"),
        (lambda: DemonstratorConfig(epsilon=-0.1), r"demonstrator.epsilon must lie in \[0, 1\], got -0.1"),
        (lambda: DemonstratorConfig(default=5), r"demonstrator.default must be an action 1-4 or 'value_iteration', got 5"),
        (lambda: DemonstratorConfig(rules=(DemonstratorRule(state=(1, 1), actions=(1, 0)),)), r"demonstrator rule at \[1, 1\]: actions are numbered 1-4"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.6), goals=()),
         r"context_prior must be a probability vector \(entries in \[0, 1\] summing to 1\), got \[0.5, 0.6\]"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GoalSpec("R", 1.0, (0.5,)),)),
         r"goal 'R': hit_probability has 1 entries but there are 2 contexts"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GoalSpec("R", 1.0, (0.5, 1.5)),)),
         r"goal 'R': hit probabilities must lie in \[0, 1\]"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,), slips=(SlipSpec((1, 1), 1, (0.5,), 3),)),
         r"slip at \[1, 1\]: success_probability has 1 entries but there are 2 contexts"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,), slips=(SlipSpec((1, 1), 5, (0.5, 0.5), 3),)),
         r"slip at \[1, 1\]: actions are numbered 1-4"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,), slips=(SlipSpec((1, 1), 1, (0.5, 2.0), 3),)),
         r"slip at \[1, 1\]: probabilities must lie in \[0, 1\]"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,), context_names=("a",)),
         r"context_names has 1 entries but there are 2 contexts"),
        (lambda: parse_map("..S\n.."), r"map row 2 has 2 cells but the first row has 3: every row must be as wide"),
        (lambda: parse_map("..S\n.?."), r"map row 2, column 2: unknown character '\?'"),
        (lambda: parse_map("...\n..."), r"exactly one start cell 'S', found 0"),
        (lambda: parse_map("\n  \n"), r"the map is empty"),
        (lambda: parse_map(""), r"the map is empty: give one line per row, '#' for walls, '\.' for free cells, 'S' for the start"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=()),
         r"goals is empty: give at least one \[\[scenario.goals\]\] table"),
        (lambda: ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL, GoalSpec("G", 1.0, (0.5, 0.5)), GoalSpec("G", 2.0, (0.5, 0.5)))),
         r"two goals share the label 'G': give each goal its own map letter"),
        (lambda: ScenarioConfig(name="s", map="R..\n.?.\n.S.", gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,)),
         r"^map: map row 2, column 2: unknown character '\?'"),
        (lambda: ScenarioConfig(name="s", map="R#.\n...\n.S.", gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,), slips=(SlipSpec((1, 2), 1, (0.5, 0.5), 3),)),
         r"slip at \[1, 2\]: not a free cell of the 3x3 map \(a wall or outside\)"),
        (lambda: ScenarioConfig(name="s", map="R" + "." * 39 + "\n" + ("." * 40 + "\n") * 38 + "S" + "." * 39, gamma=0.9,
                                context_prior=(0.5, 0.5), goals=(GOAL,)),
         r"the map has 1600 free cells: the dense tabular model would hold 6.14e\+07 reward entries"),
        (lambda: DemonstratorConfig(epsilon=1.5), r"demonstrator.epsilon must lie in \[0, 1\], got 1.5"),
        (lambda: parse_map(MAP).labelled("G"), r"the map has no cell labelled 'G'; labels present: \['R'\]"),
    ],
)
def test_validation_names_the_field_and_the_value(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_the_edges_of_each_valid_range_are_accepted():
    QLearningHyper(epsilon=0.0, lr_exponent=1.0)
    QLearningHyper(epsilon=1.0)
    UCBQHyper(bonus_scale=0.0, horizon=1.0)
    DemonstratorConfig(epsilon=1.0, default=4)
    DemonstratorConfig(epsilon=0.0, default=1)
    LearningConfig(trials=1, episodes=1, max_steps=1, methods=("cb_ucb_q",))
    GridConfig(trials=1)
    # One context is a valid prior (no hidden context at all), and probabilities 0 and 1 are allowed.
    cfg = ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(1.0,), goals=(GoalSpec("R", 1.0, (1.0,)),),
                         slips=(SlipSpec((1, 1), 1, (0.0,), 3),))
    m = build_model(cfg).model
    assert m.n_contexts == 1 and np.allclose(m.P.sum(-1), 1.0)
    assert parse_map("\n..S\n...\n").height == 2  # blank lines around the map are ignored


def test_the_training_loop_counts_its_steps():
    """A deterministic corridor: 'right' reaches the goal in exactly three steps from the start; a learner that
    never leaves the start is cut at max_steps."""
    from test_agents import chain_mdp

    model = chain_mdp(stochastic_reward=False, slip=False)
    env = TabularArenaEnv(model=model, max_episode_steps=50)

    class Always:
        name = "fixed"
        gamma = 0.9  # the discount of the returns train records

        def __init__(self, a):
            self.a, self.updates = a, []

        def act(self, s):
            return self.a

        def update(self, *rec):
            self.updates.append(rec)

        def value(self, s):
            return float(len(self.updates))

        def greedy_policy(self):
            return np.full(4, self.a)

        def q_table(self):
            return np.zeros((4, 4))

    right = Always(0)
    seen = []
    res = train(env, right, episodes=2, max_steps=7, seed=0, start_state=0, eval_policy_value=lambda pi: 1.5,
                progress=lambda e, v: seen.append((e, v)))
    np.testing.assert_array_equal(res.lengths, [3, 3])
    assert [u[-1] for u in right.updates] == [False, False, True] * 2  # terminated only on entering the goal
    np.testing.assert_array_equal(res.values, [3.0, 6.0])
    np.testing.assert_array_equal(res.policy_values, [1.5, 1.5])
    assert seen == [(0, 3.0), (1, 6.0)]
    stay = Always(1)
    res = train(env, stay, episodes=1, max_steps=7, seed=0, start_state=0)
    assert res.lengths.tolist() == [7] and res.policy_values is None
    with pytest.raises(ValueError, match="positive"):
        train(env, stay, episodes=0, max_steps=7, seed=0, start_state=0)
    agent = make_agent("q", n_states=4, n_actions=4, gamma=0.9, hyper=QLearningHyper(), reward_range=(-1.0, 3.0),
                       rng=np.random.default_rng(0))
    assert train(env, agent, episodes=3, max_steps=5, seed=1, start_state=0).q_table.shape == (4, 4)


def test_bound_errors_name_the_joint_at_fault():
    with pytest.raises(ValueError, match="^transition joint must sum to one"):
        transition_bounds(np.array([[0.5, 0.1]]))
    with pytest.raises(ValueError, match="^transition joint must have shape"):
        transition_bounds(np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match=r"^transition joint: outcome 1 has observed mass 0.5 under action index 0 but the support excludes it"):
        transition_bounds(np.array([[0.5, 0.5]]), support=np.array([True, False]))
    with pytest.raises(ValueError, match=r"^reward joint: outcome 0 has observed mass 0.3"):
        reward_bounds(np.array([[0.3, 0.7]]), np.array([0.0, 1.0]), support=np.array([False, True]))
    with pytest.raises(ValueError, match=r"values must have shape \(2,\)"):
        reward_bounds(np.array([[0.3, 0.7]]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match=r"delta must lie in \(0, 1\), got 1.0"):
        transition_bounds(np.array([[0.3, 0.7]]), n=10, delta=1.0)
    with pytest.raises(ValueError, match=r"support mask allows no outcome for action\(s\) \[0\]"):
        transition_bounds(np.array([[0.0, 0.0], [0.3, 0.7]]), support=np.array([[False, False], [True, True]]))
    with pytest.raises(InfeasiblePriorError, match=r"state \[3, 1\], action index 0 \(the paper's action 1\): prior on P\(r \| do\(a\)\) must have shape \(2,\), got \(3,\)"):
        lp_reward_bounds(np.array([[0.3, 0.2], [0.1, 0.4]]), np.array([0.0, 1.0]), priors={0: np.ones(3) / 3}, state=[3, 1])


def test_interval_value_iteration_names_what_is_wrong():
    from causalnav.bounds import interval_value_iteration

    P = np.zeros((2, 1, 2))
    P[:, 0, 0] = 1.0
    r = np.zeros((2, 1))
    with pytest.raises(ValueError, match=r"reward interval at state 1, action index 0 is empty: 1.0 > 0.5"):
        interval_value_iteration(np.array([[0.0], [1.0]]), np.array([[0.0], [0.5]]), P, P, 0.9)
    for gamma in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match=rf"gamma must lie in \(0, 1\), got {gamma}"):
            interval_value_iteration(r, r, P, P, gamma)
    with pytest.raises(ValueError, match=r"r_lo and r_hi must both have shape \(S, A\)"):
        interval_value_iteration(r, r[0], P, P, 0.9)
    with pytest.raises(ValueError, match=r"kernel covers \(2, 1\) state-action pairs but rewards have shape \(3, 1\)"):
        interval_value_iteration(np.zeros((3, 1)), np.zeros((3, 1)), P, P, 0.9)


def test_lookups_and_the_environment_name_what_is_wrong():
    from dataclasses import replace

    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.demonstrator import chosen_actions

    arena = parse_map("#..\n.#S")
    with pytest.raises(KeyError, match=r"cell \[1, 0\] is not a free cell of this 3x2 arena"):
        arena.state_index((1, 0))
    cfg = load_run_config("paper-transition")
    sc = build_model(cfg.scenario)
    bad = replace(cfg.demonstrator, rules=(DemonstratorRule(state=(2, 3), actions=(1, 1)),))
    with pytest.raises(ValueError, match=r"demonstrator rule: cell \[2, 3\] is not a free cell"):
        chosen_actions(sc, bad)
    env = TabularArenaEnv(model=sc.model)
    with pytest.raises(RuntimeError, match=r"^step\(\) called before reset\(\): call reset\(\) to start an episode$"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be in 0..3, got 4"):
        env.step(4)
    # A float is refused, not truncated to another action; numpy integers are actions.
    with pytest.raises(ValueError, match=r"action must be an integer in 0..3, got 2.5 \(float\)"):
        env.step(2.5)
    with pytest.raises(ValueError, match=r"got 1.0 \(float64\)"):
        env.step(np.float64(1.0))
    s_int, *_ = env.step(np.int64(1))
    s_arr, *_ = env.step(np.array(1))
    assert isinstance(s_int, int) and isinstance(s_arr, int)


def test_reset_draws_the_start_state_from_the_start_distribution():
    from dataclasses import replace

    from causalnav.experiments.config import load_run_config

    model = build_model(load_run_config("paper-transition").scenario).model
    start = np.zeros(model.n_states)
    start[[0, 1]] = [0.25, 0.75]
    env = TabularArenaEnv(model=replace(model, start=start))
    env.reset(seed=0)
    n = 2000
    firsts = np.array([env.reset()[0] for _ in range(n)])
    assert set(firsts.tolist()) == {0, 1}
    assert abs(firsts.mean() - 0.75) <= 5 * np.sqrt(0.75 * 0.25 / n)


def test_a_generated_maze_keeps_its_source_and_a_labelled_slip_becomes_its_cell():
    from causalnav.tabular.maze import MazeMap, generate_maze

    source = MazeMap(generator="maze", size=(9, 9), seed=1)
    goals = (GoalSpec("R", 1.0, (0.5, 0.5)), GoalSpec("G", 2.0, (0.5, 0.5)))
    cfg = ScenarioConfig(name="maze", map=source, gamma=0.9, context_prior=(0.5, 0.5), goals=goals,
                         slips=(SlipSpec("1", 1, (0.5, 0.5), 3),))
    assert cfg.map_source == source and cfg.map == generate_maze(source).text
    (cell,) = parse_map(cfg.map).labelled("1")
    assert tuple(cfg.slips[0].state) == tuple(cell)


def test_the_timing_override_reaches_both_model_builders():
    cfg = ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), goals=(GOAL,))
    assert cfg.context_timing == "per_episode"
    for sparse in (False, True):
        assert build_model(cfg, timing="per_step", sparse=sparse).model.timing == "per_step"
        assert build_model(cfg, sparse=sparse).model.timing == "per_episode"


def test_rewards_typed_as_whole_numbers_give_a_float_alphabet():
    cfg = ScenarioConfig(name="s", map=MAP, gamma=0.9, context_prior=(0.5, 0.5), step_reward=0,
                         goals=(GoalSpec("R", 2, (0.5, 0.5), miss_reward=-1),))
    for sparse in (False, True):
        values = build_model(cfg, sparse=sparse).model.reward_values
        assert values.dtype == np.float64 and values.tolist() == [-1.0, 0.0, 2.0]


def test_a_support_name_other_than_observed_or_global_is_refused_not_read_as_observed():
    """model_intervals read every support but "global" as "observed": None (the global support to reward_bounds), or a
    typo such as "Global", silently gave the narrower bounds of the observed support."""
    from causalnav.bounds import model_intervals
    from causalnav.tabular.observational import ObservationalData

    rj = np.array([[[0.3, 0.2], [0.1, 0.4]]] * 2)
    tj = np.array([[[0.5, 0.0], [0.0, 0.5]]] * 2)
    data = ObservationalData(rj, tj, np.array([0.0, 1.0]))
    wide = model_intervals(data, support="global")
    narrow = model_intervals(data, support="observed")
    assert (wide.p_hi > narrow.p_hi).any()  # the two names mean different bounds here
    for bad in (None, "Global", "all"):
        with pytest.raises(ValueError, match=r"support must be 'observed' \(the outcomes seen at each pair\) or 'global'"):
            model_intervals(data, support=bad)


def test_a_two_dimensional_support_mask_is_refused_where_states_and_actions_are_as_many():
    """With S = A a mask of shape (A, K) is also (S, K): broadcasting read it per action, whatever was meant."""
    from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all

    rng = np.random.default_rng(3)
    joint = rng.dirichlet(np.ones(9), size=3).reshape(3, 3, 3)
    per_state = np.array([[1, 1, 1], [1, 1, 1], [1, 1, 1]], bool)
    with pytest.raises(ValueError, match=r"support mask of shape \(3, 3\) is ambiguous with 3 states and 3 actions"):
        transition_bounds_all(joint, support=per_state)
    with pytest.raises(ValueError, match="ambiguous"):
        reward_bounds_all(joint, np.array([0.0, 1.0, 2.0]), support=per_state)
    # Given whole, a per-state mask gives each state's own bounds.
    mask = np.array([[1, 1, 0], [1, 1, 1], [1, 1, 1]], bool)
    joint[0, :, 2] = 0.0
    joint[0] /= joint[0].sum()
    lo, hi = transition_bounds_all(joint, support=np.broadcast_to(mask[:, None, :], (3, 3, 3)))
    for s in range(3):
        want = transition_bounds(joint[s], support=np.broadcast_to(mask[s], (3, 3)))
        np.testing.assert_allclose(lo[s], want[0], atol=1e-12)
        np.testing.assert_allclose(hi[s], want[1], atol=1e-12)


def test_a_record_count_that_cannot_be_behind_the_joint_is_refused():
    """Passing the whole dataset's size for a state's count (joint * n not whole) claimed a confidence the state's records
    do not give: [0.128, 0.755] in place of [0.044, 0.877] for 5,003 against 50 records. Refused on every path."""
    from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all
    from causalnav.bounds.floor import joint_box

    joint = np.array([[7, 13], [19, 11]]) / 50
    values = np.array([0.0, 1.0])
    lo, _ = transition_bounds(joint, n=50, delta=0.05)  # the state's own count is accepted
    message = r"n = 5003 records cannot be behind this joint: joint \* n = 700.42 at \(0, 0\) is not a whole count"
    with pytest.raises(ValueError, match=message):
        transition_bounds(joint, n=5003, delta=0.05)
    with pytest.raises(ValueError, match=message):
        reward_bounds(joint, values, n=5003, delta=0.05)
    with pytest.raises(ValueError, match=message):
        reward_bounds(joint, values, n=5003, delta=0.05, behaviour_floor=0.1)
    with pytest.raises(ValueError, match="at state 1"):
        transition_bounds_all(np.stack([joint, joint]), n=np.array([50, 5003]), delta=0.05)
    with pytest.raises(ValueError, match="at state 0"):
        reward_bounds_all(np.stack([joint, joint]), values, n=49, delta=0.05)
    with pytest.raises(ValueError, match="cannot be behind this joint"):
        joint_box(joint, np.ones((2, 2), bool), n=51, delta=0.05)
    # Float division leaves far less than the tolerance, even at large counts; and no record fits any joint.
    counts = np.array([[123_457, 876_543], [1, 0]])
    transition_bounds(counts / counts.sum(), n=int(counts.sum()), delta=0.05)
    transition_bounds(joint, n=0, delta=0.05)


def test_reward_values_that_are_not_finite_are_refused():
    from causalnav.bounds.batched import reward_bounds_all
    from causalnav.bounds.lp import lp_reward_bounds

    joint = np.array([[0.3, 0.2], [0.1, 0.4]])
    for values in (np.array([0.0, np.nan]), np.array([-np.inf, 1.0])):
        with pytest.raises(ValueError, match=r"reward values must be finite numbers, got (nan|-inf) at index"):
            reward_bounds(joint, values)
        with pytest.raises(ValueError, match="reward values must be finite"):
            reward_bounds(joint, values, behaviour_floor=0.1)
        with pytest.raises(ValueError, match="reward values must be finite"):
            reward_bounds_all(joint[None], values)
        with pytest.raises(ValueError, match="reward values must be finite"):
            lp_reward_bounds(joint, values)
