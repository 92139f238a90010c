"""The MuJoCo testbed's rules that no observation may break: the hidden context stays hidden (reset and step, both
environments) and is redrawn per step when the config says so; the simulator's bounds (goals terminal, the
support radius at wind cells); the discretiser (diagonal jumps split x-first, the Monte Carlo lifted model)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco  # (a hard dependency: a broken install must fail here, not skip)
import numpy as np
import pytest
from test_bounds_levels import _cp_lower

import causalnav  # noqa: F401  (registers the environments)
from causalnav.experiments.config import load_run_config
from causalnav.sim.task import ArenaTask
from causalnav.tabular.arena import parse_map

ENVS = ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"]


def _force_context(monkeypatch, u: int) -> None:
    """Every context draw returns ``u`` (still consuming the uniform a real draw takes, so the streams stay aligned)."""
    monkeypatch.setattr(ArenaTask, "draw_context", lambda self, rng: (rng.random(), u)[1])


def _listed(info: dict) -> dict:
    """``info`` with its arrays (the grid's ``cell``) as lists, so that traces compare with ``==``."""
    return {k: np.asarray(v).tolist() for k, v in info.items()}


def _trace(env_id: str, config, steps: int, seed: int = 5):
    env = gym.make(env_id, config=config)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=seed)
    out = [("reset", np.asarray(obs).tolist(), _listed(info))]
    for _ in range(steps):
        a = int(rng.integers(4)) if env_id.endswith("Grid-v1") else rng.uniform(-1, 1, 2).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append(("step", np.asarray(obs).tolist(), _listed(info), term, trunc))
        if term or trunc:
            break
    context = env.unwrapped.context
    env.close()
    return out, context


@pytest.mark.parametrize("env_id", ENVS)
def test_observation_and_info_do_not_depend_on_the_hidden_context(monkeypatch, env_id):
    """Under the lighting config the context changes only the light and the payouts, so with one seed and one
    action sequence every observation and info must be the same under u = 0 and u = 1."""
    steps = 8 if env_id.endswith("Grid-v1") else 40
    traces = {}
    for u in (0, 1):
        _force_context(monkeypatch, u)
        traces[u], seen = _trace(env_id, "mujoco-lighting", steps)
        assert seen == u  # the accessor reports the forced context
    assert traces[0] == traces[1]
    # And the wind config at reset (where the robot has not moved yet).
    resets = []
    for u in (0, 1):
        _force_context(monkeypatch, u)
        resets.append(_trace(env_id, "mujoco-wind", 0)[0])
    assert resets[0] == resets[1]


def _timed(name: str, timing: str):
    cfg = load_run_config(name)
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, context_timing=timing))


@pytest.mark.parametrize("env_id", ENVS)
def test_context_is_redrawn_at_every_step_under_per_step_timing(env_id):
    cfg = _timed("mujoco-lighting", "per_step")
    rho1 = cfg.scenario.context_prior[1]
    n = 120
    env = gym.make(env_id, config=cfg)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    us = []
    for _ in range(n):
        a = int(rng.integers(4)) if env_id.endswith("Grid-v1") else rng.uniform(-1, 1, 2).astype(np.float32)
        _, _, term, trunc, _ = env.step(a)
        us.append(env.unwrapped.context)
        if term or trunc:
            env.reset()
    env.close()
    us = np.array(us)
    changes = int((us[1:] != us[:-1]).sum())
    p_change = 2 * rho1 * (1 - rho1)  # two independent draws differ
    # Five standard deviations below the mean of a Binomial(n - 1, p_change) (the pairs overlap, so the
    # true spread is somewhat larger; 5 sigma leaves room).
    assert changes >= (n - 1) * p_change - 5 * np.sqrt((n - 1) * p_change * (1 - p_change))
    assert abs(us.mean() - rho1) <= 5 * np.sqrt(rho1 * (1 - rho1) / n)


@pytest.mark.parametrize("env_id", ENVS)
def test_the_context_read_before_a_step_is_the_one_the_step_uses(monkeypatch, env_id):
    """A context-aware policy reads ``hidden_context()`` (or ``context``) and then acts: under per-step timing (the
    wind config's) the step must use that context, as the tabular environment's accessor promises."""
    used = []
    forces = ArenaTask.forces
    monkeypatch.setattr(ArenaTask, "forces", lambda self, rng, u, cell: (used.append(u), forces(self, rng, u, cell))[1])
    env = gym.make(env_id, config="mujoco-wind")
    assert env.unwrapped.task.per_step
    rng = np.random.default_rng(3)
    read = []
    for ep in range(6):
        env.reset(seed=ep)
        for _ in range(15):
            assert env.unwrapped.hidden_context() == env.unwrapped.context
            read.append(env.unwrapped.hidden_context())
            a = int(rng.integers(4)) if env_id.endswith("Grid-v1") else rng.uniform(-1, 1, 2).astype(np.float32)
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    env.close()
    assert len(used) == len(read) and used == read
    assert 0 < np.mean(read) < 1  # both contexts occurred: the check compared something


@pytest.mark.parametrize("env_id", ENVS)
def test_context_is_held_for_the_episode_under_per_episode_timing(env_id):
    env = gym.make(env_id, config=_timed("mujoco-lighting", "per_episode"))
    rng = np.random.default_rng(2)
    firsts = []
    for ep in range(12):
        env.reset(seed=100 + ep)
        u0 = env.unwrapped.context
        firsts.append(u0)
        for _ in range(5):
            a = int(rng.integers(4)) if env_id.endswith("Grid-v1") else rng.uniform(-1, 1, 2).astype(np.float32)
            _, _, term, trunc, _ = env.step(a)
            assert env.unwrapped.context == u0
            if term or trunc:
                break
    env.close()
    assert len(set(firsts)) == 2  # drawn afresh per episode


# ---------------------------------------------------------------------------- the simulator's bounds


@pytest.fixture(scope="module")
def wind_bounds():
    """The simulator's bounds stage on tabular demonstrator data of the wind config (per-step contexts, trajectories)."""
    from causalnav.experiments.bounds_stage import bounds_from_data
    from causalnav.tabular.demonstrator import collect, demonstrator_policy
    from causalnav.tabular.observational import empirical_joints
    from causalnav.tabular.scenario import build_model
    from causalnav.tabular.support import support_mask

    cfg = load_run_config("mujoco-wind")
    sc = build_model(cfg.scenario)
    m = sc.model
    pi = demonstrator_policy(sc, cfg.demonstrator)
    recs = collect(sc, pi, episodes=300, episode_length=30, rng=np.random.default_rng(3))
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                            reward_values=m.reward_values)
    bres = bounds_from_data(cfg, sc, pi, data)
    return cfg, sc, data, bres, support_mask(sc.arena, cfg.support_radii(sc.arena))


def test_simulator_bounds_treat_goals_as_terminal(wind_bounds):
    _, sc, _, b, _ = wind_bounds
    goals = np.flatnonzero(sc.model.absorbing)
    assert len(goals) == 2
    iv = b.intervals
    for g in goals:
        assert (iv.r_lo[g] == 0).all() and (iv.r_hi[g] == 0).all()
        assert (iv.p_lo[g] == np.eye(sc.model.n_states)[g]).all() and (iv.p_hi[g] == np.eye(sc.model.n_states)[g]).all()
    np.testing.assert_allclose(b.values.V_lo[goals], 0.0, atol=1e-9)
    np.testing.assert_allclose(b.values.V_hi[goals], 0.0, atol=1e-9)


def test_simulator_bounds_allow_every_cell_within_the_radius_at_wind_cells_only(wind_bounds):
    cfg, sc, data, b, reach = wind_bounds
    arena = sc.arena
    windy = {arena.state_index(w.cell) for w in cfg.mujoco.wind}
    assert cfg.bounds.support_radius_at == "wind_cells" and windy
    p_hi = b.intervals.p_hi
    observed = data.transition_joint > 0  # (S, A, S)
    for s in np.flatnonzero(data.counts > 0):
        if sc.model.absorbing[s]:
            continue
        for a in range(sc.model.n_actions):
            if s in windy:  # prior knowledge: any cell within the radius, and whatever was seen
                allowed = reach[s] | observed[s].any(0)
            elif observed[s, a].any():
                allowed = observed[s, a]
            else:
                allowed = reach[s]
            np.testing.assert_array_equal(p_hi[s, a] > 0, allowed, err_msg=f"state {arena.cell_of(s)}, action {a + 1}")
    # The radius is real prior knowledge here: at a wind cell it allows moves never seen under that action.
    s = min(windy)
    assert any((reach[s] & ~observed[s, a]).any() for a in range(sc.model.n_actions))


def test_simulator_bounds_split_delta_over_states_and_contain_the_truth(wind_bounds):
    cfg, sc, data, b, reach = wind_bounds
    S = data.n_states
    iv = b.intervals
    windy = [sc.arena.state_index(w.cell) for w in cfg.mujoco.wind]
    for s in windy:
        n = int(data.counts[s])
        mask = iv.p_hi[s] > 0
        level = cfg.bounds.delta / (2 * S) / (2 * mask.sum())
        for a in range(sc.model.n_actions):
            hit = np.rint(data.transition_joint[s, a] * n).astype(int)
            for k in np.flatnonzero(mask[a]):
                assert iv.p_lo[s, a, k] == pytest.approx(_cp_lower(int(hit[k]), n, level), abs=1e-9)
    P_bar, r_bar = sc.model.marginal()
    live = (data.counts > 0) & ~sc.model.absorbing
    assert np.all(iv.p_lo[live] <= P_bar[live] + 1e-12) and np.all(P_bar[live] <= iv.p_hi[live] + 1e-12)
    assert np.all(iv.r_lo[live] <= r_bar[live] + 1e-12) and np.all(r_bar[live] <= iv.r_hi[live] + 1e-12)


# ---------------------------------------------------------------------------- the discretiser


def test_a_diagonal_jump_is_lifted_through_the_cell_entered_first_along_x():
    from causalnav.sim.discretise import lift_path

    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    path = np.array([[1.0, 1.0], [2.0, 2.0], [1.0, 1.0], [1.1, 1.0], [2.0, 1.0]])
    rec = lift_path(arena, 1.0, path, np.array([-0.25, -0.5, -0.125, -1.0]))
    got = [(arena.cell_of(a), int(b) + 1, arena.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)]
    assert got == [((1, 1), 2, (2, 1)), ((2, 1), 1, (2, 2)), ((2, 2), 4, (1, 2)), ((1, 2), 3, (1, 1)), ((1, 1), 2, (2, 1))]
    # The reward gathered since the cell was entered goes with the first record of a jump; the rest carry 0.
    np.testing.assert_allclose(rec.reward, [-0.25, 0.0, -0.5, 0.0, -1.125])
    assert rec.state.dtype.kind == rec.action.dtype.kind == "i" and (rec.episode == -1).all()
    # A jump whose x-first corner is a wall ([1, 3]) went through the other corner ([0, 4]): the robot cannot have been
    # in the wall. (It had no record at all, so the records did not chain: [0, 3] was left and [1, 4] never entered.)
    corner = lift_path(arena, 1.0, np.array([[0.0, 3.0], [1.0, 4.0], [2.0, 4.0]]), np.array([-1.0, -2.0]))
    got = [(arena.cell_of(a), int(b) + 1, arena.cell_of(c)) for a, b, c in zip(corner.state, corner.action, corner.next_state)]
    assert got == [((0, 3), 1, (0, 4)), ((0, 4), 2, (1, 4)), ((1, 4), 2, (2, 4))]
    np.testing.assert_allclose(corner.reward, [-1.0, 0.0, -2.0])
    assert (corner.next_state[:-1] == corner.state[1:]).all()  # the records chain


def test_macro_steps_lift_to_records_with_integer_fields():
    from causalnav.sim.discretise import lift_macro_steps

    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    start = np.array([[2.0, 0.0], [2.0, 1.02]])
    end = np.array([[2.0, 1.0], [1.97, 2.1]])
    recs = lift_macro_steps(arena, 1.0, start, np.array([0.0, 0.0]), end, np.array([-1.0, 10.0]))
    assert recs.action.dtype.kind == "i" and recs.action.tolist() == [0, 0]
    assert recs.reward.tolist() == [-1.0, 10.0]
    np.testing.assert_array_equal(recs.episode, [-1, -1])
    with_ep = lift_macro_steps(arena, 1.0, start, np.array([0, 0]), end, np.array([-1.0, -1.0]), episode=np.array([4.0, 4.0]))
    assert with_ep.episode.tolist() == [4, 4] and with_ep.episode.dtype.kind == "i"
    empty = lift_macro_steps(arena, 1.0, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    assert len(empty) == 0 and empty.state.dtype.kind == "i"
    assert all(len(getattr(empty, f)) == 0 for f in ("state", "action", "next_state", "reward", "episode"))


class _GridStepper:
    """A stand-in for the MuJoCo stepper: a calm macro-step lands on the target cell's centre (or stays, blocked by
    a wall); a gust stronger than the servo pushes the robot one cell along the gust (or keeps it, blocked)."""

    def __init__(self, arena, cell_size: float, servo_limit: float):
        self.arena, self.cs, self.limit = arena, cell_size, servo_limit

    def step(self, start, vel, target, breeze, gust):
        start_c = np.round(start / self.cs).astype(int)
        out = []
        for c, t, g in zip(start_c, np.round(target / self.cs).astype(int), gust):
            if np.linalg.norm(g) > self.limit:
                t = c + np.round(g / np.linalg.norm(g)).astype(int)
            out.append(t if self.arena.is_free(tuple(t)) else c)
        return np.array(out, dtype=float) * self.cs, None, None


@pytest.mark.parametrize("cell_size", [1.0, 0.5])
def test_lifted_model_estimates_the_stepper_it_is_given(cell_size):
    from causalnav.sim.discretise import estimate_lifted_model

    cfg = load_run_config("mujoco-wind")
    cfg = dataclasses.replace(cfg, mujoco=dataclasses.replace(cfg.mujoco, cell_size=cell_size))
    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    arena, cs = task.arena, cfg.mujoco.cell_size
    rollouts = 300
    done = []
    lm = estimate_lifted_model(task, _GridStepper(arena, cs, 10.0), rollouts=rollouts, rng=np.random.default_rng(0),
                               progress=lambda d, n: done.append((d, n)))
    m = lm.model
    assert done == [(1, 2), (2, 2)]
    assert lm.calm_landing_rate == 1.0 and lm.off_centre_rate == 0.0
    assert m.absorbing.dtype == bool and lm.rollouts == rollouts and lm.scenario.config is cfg.scenario
    np.testing.assert_allclose(m.P.sum(-1), 1.0)
    windy = {tuple(w.cell): w for w in cfg.mujoco.wind}
    for s, cell in enumerate(arena.cells):
        if task.is_goal(s):
            assert m.absorbing[s] and (m.P[:, s, :, s] == 1).all()
            assert (lm.counts[:, s] == 0).all()
            continue
        assert not m.absorbing[s]
        np.testing.assert_array_equal(lm.counts[:, s].sum(-1), rollouts)
        for a in range(4):
            designed = arena.state_index(arena.move(cell, a + 1))
            if cell not in windy:
                assert (m.P[:, s, a, designed] == 1).all()
                continue
            pushed = arena.state_index(arena.move(cell, 3))  # the gusts blow down
            for u in range(2):
                p_storm = windy[cell].storm_probability[u]
                if designed == pushed:
                    assert m.P[u, s, a, designed] == 1
                else:
                    tol = 5 * np.sqrt(p_storm * (1 - p_storm) / rollouts) + 1e-12
                    assert abs(m.P[u, s, a, pushed] - p_storm) <= tol
                    assert m.P[u, s, a, designed] == pytest.approx(1 - m.P[u, s, a, pushed])
    # Payout laws: entering a goal pays by the task's rules, any other move the step reward.
    values = list(m.reward_values)
    start = arena.state_index(arena.start)
    for s2 in task.goal_of:
        for u in range(2):
            for v, p in task.reward_law(u, s2).items():
                assert m.reward_probs[u, start, 0, s2, values.index(v)] == pytest.approx(p)
    assert m.reward_probs[0, start, 0, start, values.index(cfg.scenario.step_reward)] == 1.0
    assert (m.start == np.eye(arena.n_states)[start]).all()


def test_bounds_coverage_counts_and_names_the_uncovered_pairs():
    from causalnav.bounds import ModelIntervals
    from causalnav.sim.discretise import bounds_coverage
    from causalnav.tabular.scenario import build_model

    sc = build_model(load_run_config("paper-transition").scenario)
    m = sc.model
    P_bar, r_bar = m.marginal()
    iv = ModelIntervals(r_bar - 0.1, r_bar + 0.1, np.clip(P_bar - 0.1, 0, 1), np.clip(P_bar + 0.1, 0, 1))
    live = int((~m.absorbing).sum()) * m.n_actions
    assert bounds_coverage(m, iv, sc.arena) == {"pairs": live, "covered": live, "uncovered": []}
    s = sc.state((0, 2))
    r_hi = iv.r_hi.copy()
    r_hi[s, 0] = r_bar[s, 0] - 0.01  # reward bound misses
    p_lo = iv.p_lo.copy()
    p_lo[s, 3, :] = np.where(P_bar[s, 3] > 0, P_bar[s, 3] + 0.01, 0)  # transition bound misses
    g = int(np.flatnonzero(m.absorbing)[0])
    p_lo[g, :, :] = 1.0  # a goal's rows do not count
    cov = bounds_coverage(m, ModelIntervals(iv.r_lo, r_hi, p_lo, iv.p_hi), sc.arena)
    assert cov["pairs"] == live and cov["covered"] == live - 2
    assert cov["uncovered"] == [[0, 2, 1], [0, 2, 4]]


@pytest.mark.parametrize("cell_size", [1.0, 0.5])
def test_positions_map_to_the_cell_whose_centre_is_nearest(cell_size):
    from causalnav.sim.discretise import cells_of, states_of

    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    pos = np.array([[0.0, 0.0], [0.4, 0.45], [3.6, 2.2], [4.0, 4.0]]) * cell_size
    np.testing.assert_array_equal(cells_of(pos, cell_size), [[0, 0], [0, 0], [4, 2], [4, 4]])
    np.testing.assert_array_equal(states_of(arena, pos, cell_size), [arena.state_index(c) for c in [(0, 0), (0, 0), (4, 2), (4, 4)]])
    assert states_of(arena, pos[:1], cell_size).tolist() == [0]
    for outside in ([5.0, 2.0], [-1.0, 2.0], [2.0, 5.0], [2.0, -1.0]):
        with pytest.raises(ValueError, match="left the arena"):
            states_of(arena, np.array([outside]) * cell_size, cell_size)


def test_a_bound_equal_to_the_truth_covers_it():
    from causalnav.bounds import ModelIntervals
    from causalnav.sim.discretise import bounds_coverage
    from causalnav.tabular.scenario import build_model

    sc = build_model(load_run_config("paper-transition").scenario)
    P_bar, r_bar = sc.model.marginal()
    live = int((~sc.model.absorbing).sum()) * sc.model.n_actions
    tight = ModelIntervals(r_bar.copy(), r_bar.copy(), P_bar.copy(), P_bar.copy())
    assert bounds_coverage(sc.model, tight, sc.arena, tol=0.0) == {"pairs": live, "covered": live, "uncovered": []}
    assert bounds_coverage(sc.model, tight, sc.arena)["covered"] == live


def test_off_centre_means_strictly_further_than_the_tolerance():
    from causalnav.sim.discretise import off_centre_rate

    ends = np.array([[0.25, 0.0], [2.0, 1.5], [3.0, 3.0], [1.0, 0.5]])  # offsets 0.25, 0.5, 0, 0.5
    assert off_centre_rate(ends, 1.0, 0.25) == 0.5
    assert off_centre_rate(ends, 1.0, 0.5) == 0.0
    assert off_centre_rate(np.zeros((0, 2)), 1.0, 0.25) == 0.0


def test_a_position_outside_the_arena_is_named_even_after_one_in_state_zero():
    from causalnav.sim.discretise import states_of

    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    assert arena.state_index((0, 0)) == 0
    with pytest.raises(ValueError, match=r"position \[5\.0, 2\.0\] lies in no free cell \(cell \[5, 2\]\)"):
        states_of(arena, np.array([[0.0, 0.0], [5.0, 2.0]]), 1.0)


class _OffCentreStepper(_GridStepper):
    """The grid stepper, but every macro-step ends a little off its cell's centre (within the cell)."""

    def step(self, start, vel, target, breeze, gust):
        end, _, _ = super().step(start, vel, target, breeze, gust)
        return end + 0.2 * self.cs, None, None


def test_the_off_centre_rate_counts_every_context():
    from causalnav.sim.discretise import estimate_lifted_model

    cfg = load_run_config("mujoco-wind")
    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    assert 0.2 * np.sqrt(2) * cfg.mujoco.cell_size > cfg.mujoco.centre_tolerance
    lm = estimate_lifted_model(task, _OffCentreStepper(task.arena, cfg.mujoco.cell_size, 10.0), rollouts=3, rng=np.random.default_rng(0))
    assert task.n_contexts == 2 and lm.off_centre_rate == 1.0


def test_the_lifted_model_has_the_same_float_prior_as_the_tabular_one():
    from causalnav.sim.discretise import lifted_scenario
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("mujoco-wind")
    scen = dataclasses.replace(cfg.scenario, context_prior=(0, 1))  # typed as whole numbers
    task = ArenaTask.build(scen, cfg.mujoco)
    S = task.arena.n_states
    counts = np.zeros((2, S, 4, S))
    counts[:, np.arange(S), :, np.arange(S)] = 1.0  # every move stays put
    lifted = lifted_scenario(task, counts).model
    assert lifted.rho.dtype == build_model(scen).model.rho.dtype == np.float64
    np.testing.assert_array_equal(lifted.rho, [0.0, 1.0])


@pytest.mark.parametrize("env_id", ENVS)
@pytest.mark.parametrize("config", ["mujoco-wind", "mujoco-lighting"])
def test_a_context_fixed_at_reset_holds_for_the_whole_episode(env_id, config):
    """reset(options={"context": u}) (evaluation: a recording or a value per context): the context stays u at every
    step, under per-step timing too (mujoco-wind), the room light is u's, and a bad option is refused before any reset."""
    env = gym.make(env_id, config=config)
    task = env.unwrapped.task
    for u in range(task.n_contexts):
        env.reset(seed=3, options={"context": u})
        physics = env.unwrapped.physics
        room = mujoco.mj_name2id(physics.model, mujoco.mjtObj.mjOBJ_LIGHT, "room")
        assert tuple(physics.model.light_diffuse[room]) == pytest.approx(task.light(u))
        for t in range(12):
            assert env.unwrapped.hidden_context() == u
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                break
    drawn = set()
    for k in range(40):
        env.reset(seed=k)
        drawn.add(env.unwrapped.hidden_context())
    assert drawn == set(range(task.n_contexts))  # without the option, the prior again
    with pytest.raises(ValueError, match=r"options\['context'\] must be a whole number in 0\.\.1"):
        env.reset(options={"context": task.n_contexts})
    env.close()


def test_the_gust_law_is_the_configs_in_both_samplers_and_moves_the_robot_by_its_stated_force():
    """Per wind cell and context: storms at storm_probability[u], magnitudes uniform in their range, along the cell's
    unit direction; the breeze N(0, breeze_std^2) per axis everywhere; no gust elsewhere. Then the physics: a gust's
    newtons move the free robot (motor actuation, no command) as m x'' = F - c x' says."""
    from causalnav.sim.physics import Physics

    cfg = load_run_config("mujoco-wind")
    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    n = 4000
    rng = np.random.default_rng(0)
    for w in cfg.mujoco.wind:
        d = np.asarray(w.direction) / np.linalg.norm(w.direction)
        for u in range(task.n_contexts):
            single = np.array([task.forces(rng, u, w.cell)[1] for _ in range(n)])
            breeze, batch = task.forces_batch(rng, np.full(n, u), np.tile(w.cell, (n, 1)))
            for g in (single, batch):
                mag = g @ d
                np.testing.assert_allclose(g, mag[:, None] * d[None, :], atol=1e-12)  # along the direction
                storm = mag > cfg.mujoco.max_force
                p = w.storm_probability[u]
                assert abs(storm.mean() - p) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-12
                for sel, (lo, hi) in ((storm, w.storm_force), (~storm, w.calm_force)):
                    assert ((mag[sel] >= lo) & (mag[sel] <= hi)).all()
                    if sel.sum() > 100:  # uniform: mean and spread of U(lo, hi)
                        assert abs(mag[sel].mean() - (lo + hi) / 2) <= 5 * (hi - lo) / np.sqrt(12 * sel.sum())
            assert abs(breeze.std() - cfg.mujoco.breeze_std) <= 0.05 * cfg.mujoco.breeze_std
    calm_cell = (2, 0)
    assert not task.forces(rng, 0, calm_cell)[1].any()
    assert not task.forces_batch(rng, np.zeros(3, int), np.tile(calm_cell, (3, 1)))[1].any()
    # A storm gust alone on the robot at rest: the displacement of a damped mass under a constant force.
    ph = Physics.build(task.arena, cfg.mujoco, actuation="motor")
    F = np.array([16.0, 0.0])  # along the free middle row, from [0, 2]: 1.9 m in 0.8 s, clear of the walls
    ph.reset_to(np.array([0.0, 2.0]))
    ph.set_control(np.zeros(2))
    ph.set_force(F)
    ph.step(40)  # 0.8 s: well past the integrator's first-steps lag (5 % at 0.2 s)
    c, m, t = cfg.mujoco.damping, cfg.mujoco.robot_mass, ph.time
    np.testing.assert_allclose(ph.position() - [0.0, 2.0], F / c * (t - m / c * (1 - np.exp(-c * t / m))), rtol=0.01, atol=1e-9)


def test_the_simulators_lifted_model_at_the_wind_cells_is_the_gust_law():
    """Real physics, not a stand-in: calm gusts never move the robot off its course and a storm always blows it down,
    so from a wind cell every move lands a row below its designed cell (below the wind cell for a climb, which the
    storm stops) with the storm probability, within Monte Carlo error, and in its designed cell otherwise; moves into
    the border included (with the walls' friction they were never blown)."""
    from causalnav.sim.discretise import estimate_lifted_model
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics

    cfg = load_run_config("mujoco-wind")
    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    arena = task.arena
    n = 150
    lm = estimate_lifted_model(task, BatchStepper(Physics.build(arena, cfg.mujoco)), rollouts=n, rng=np.random.default_rng(7))
    for w in cfg.mujoco.wind:
        s = arena.state_index(w.cell)
        for a in range(4):
            designed = arena.move(w.cell, a + 1)
            blown = (designed[0], min(designed[1], w.cell[1]) - 1)  # a row below where the move goes, or below the cell
            for u in range(task.n_contexts):
                p = w.storm_probability[u]
                got = lm.model.P[u, s, a]
                assert abs(got[arena.state_index(blown)] - p) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-12, (w.cell, a + 1, u)
                assert got[arena.state_index(blown)] + got[arena.state_index(designed)] == pytest.approx(1.0), (w.cell, a + 1, u)
