"""The MuJoCo testbed: arena geometry, environments (check_env, seeding, hidden context), macro-steps, discretiser."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco  # noqa: F401  (a hard dependency: a broken install must fail the suite, not skip it)
import numpy as np
import pytest
from tests_support import steps_to_truncation

import causalnav  # noqa: F401  (registers the environments)
from causalnav.configio import ConfigError, from_dict
from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import parse_map


def test_merged_wall_boxes_cover_each_wall_cell_once():
    from causalnav.sim.physics import merged_wall_boxes

    arena = parse_map("#..##\n#..##\n.###.\n.....\n..S.#")
    boxes = merged_wall_boxes(arena)
    covered = [(x, y) for x0, y0, x1, y1 in boxes for x in range(x0, x1 + 1) for y in range(y0, y1 + 1)]
    assert sorted(covered) == sorted(arena.walls)
    assert len(boxes) == 4  # the 2x2 block, the left column, the row of three, the single cell
    assert merged_wall_boxes(parse_map("R...G\n.###.\n.....\n.....\n..S..")) == [(1, 3, 3, 3)]


def test_model_has_merged_walls_border_and_markers():
    from causalnav.sim.physics import Physics

    cfg = load_run_config("mujoco-wind")
    from causalnav.sim.task import ArenaTask

    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    ph = Physics.build(task.arena, cfg.mujoco, goals=task.goals_by_name(), wind_cells=list(task.wind_of))
    names = [mujoco.mj_id2name(ph.model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(ph.model.ngeom)]
    assert sum(n.startswith("wall") for n in names) == 1
    assert sum(n.startswith("border") for n in names) == 4
    assert {"goal_red_0", "goal_green_0", "wind_0", "wind_1"} <= set(names)
    assert ph.model.ncam == 1 and ph.model.nlight == 1


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
@pytest.mark.parametrize("config", ["mujoco-wind", "mujoco-lighting"])
def test_check_env_without_warnings(env_id, config):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, config=config)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def _rollout(env_id, config, seed, n=25):
    env = gym.make(env_id, config=config)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out = [np.asarray(obs).tolist()]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append((np.asarray(obs).tolist(), float(r), term, trunc))
        if term or trunc:
            obs, info = env.reset()
            out.append(np.asarray(obs).tolist())
    env.close()
    return out


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
def test_same_seed_same_episodes(env_id):
    assert _rollout(env_id, "mujoco-wind", 3) == _rollout(env_id, "mujoco-wind", 3)
    assert _rollout(env_id, "mujoco-wind", 3) != _rollout(env_id, "mujoco-wind", 4)


def test_context_hidden_from_observation_and_info():
    env = gym.make("causalnav/PointArenaGrid-v1", config="mujoco-lighting")
    obs, info = env.reset(seed=0)
    assert set(info) == {"cell", "sim_time", "off_centre"}
    assert env.observation_space.contains(obs)
    seen = set()
    for seed in range(30):
        env.reset(seed=seed)
        seen.add(env.unwrapped.context)  # the demonstrator's explicit accessor
        obs, r, term, trunc, info = env.step(0)
        assert set(info) == {"cell", "sim_time", "off_centre"}
        assert isinstance(obs, int)
    assert seen == {0, 1}
    env.close()


def test_batched_rollout_matches_single_macro_steps():
    from causalnav.sim.macro import BatchStepper, macro_step
    from causalnav.sim.physics import Physics

    cfg = load_run_config("mujoco-wind").mujoco
    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    ph = Physics.build(arena, cfg)
    rng = np.random.default_rng(0)
    pos = np.array([[2, 0], [0, 2], [0, 2], [2, 2], [4, 2], [1, 2]], float)
    tgt = pos + np.array([[0, 1], [0, 1], [0, 1], [0, 1], [0, 1], [-1, 0]])
    br = rng.normal(0, 0.5, (6, 2))
    gust = np.zeros((6, 2))
    gust[2] = [0, -16]
    end, _, path = BatchStepper(ph).step(pos, np.zeros((6, 2)), tgt, br, gust, trajectory=True)
    assert path.shape == (6, cfg.move_steps + cfg.settle_steps, 2)
    for i in range(6):
        ph.reset_to(pos[i])
        macro_step(ph, tgt[i], br[i], gust[i])
        np.testing.assert_allclose(ph.position(), end[i], atol=1e-9)
    # Calm moves land on the neighbour's centre; the wall at [2, 3] stops the robot; the storm blows it down.
    np.testing.assert_allclose(np.round(end), [[2, 1], [0, 3], [0, 1], [2, 2], [4, 3], [0, 2]])


def test_calm_moves_land_in_the_designed_cell_and_wind_depends_on_context():
    from causalnav.sim.discretise import estimate_lifted_model
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics
    from causalnav.sim.task import ArenaTask

    cfg = load_run_config("mujoco-wind")
    task = ArenaTask.build(cfg.scenario, cfg.mujoco)
    ph = Physics.build(task.arena, cfg.mujoco)
    lm = estimate_lifted_model(task, BatchStepper(ph), rollouts=40, rng=np.random.default_rng(1))
    assert lm.calm_landing_rate >= 0.99
    assert 0.0 <= lm.off_centre_rate < 0.05
    P = lm.model.P
    s, up = task.arena.state_index((0, 2)), 0
    climb, pushed = task.arena.state_index((0, 3)), task.arena.state_index((0, 1))
    assert P[0, s, up, climb] > 0.4 and P[1, s, up, climb] < 0.2  # 0.7 and 0.05 by design
    assert P[1, s, up, pushed] > 0.8
    np.testing.assert_allclose(P.sum(-1), 1.0)


def test_lifting_rules():
    from causalnav.sim.discretise import centre_offset, lift_macro_steps, lift_path, off_centre_rate, states_of

    arena = parse_map("R...G\n.###.\n.....\n.....\n..S..")
    start = np.array([[2.0, 0.0], [0.04, 2.02]])
    end = np.array([[2.01, 0.98], [0.0, 1.1]])
    recs = lift_macro_steps(arena, 1.0, start, np.array([0, 0]), end, np.array([-1.0, -1.0]))
    assert [arena.cell_of(s) for s in recs.state] == [(2, 0), (0, 2)]
    assert [arena.cell_of(s) for s in recs.next_state] == [(2, 1), (0, 1)]
    assert off_centre_rate(end, 1.0, 0.05) == 0.5
    np.testing.assert_allclose(centre_offset(np.array([[0.03, 0.04]]), 1.0), [0.05])
    with pytest.raises(ValueError, match="left the arena"):
        states_of(arena, np.array([[2.0, 3.0]]), 1.0)  # inside the wall
    path = np.array([[2.0, 0.0], [2.0, 0.3], [2.0, 0.7], [2.6, 1.2], [2.6, 1.3]])
    rec = lift_path(arena, 1.0, path, np.array([-0.1, -0.1, -0.1, -0.1]))
    assert [(arena.cell_of(a), int(b) + 1, arena.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)] == [((2, 0), 1, (2, 1)), ((2, 1), 2, (3, 1))]
    np.testing.assert_allclose(rec.reward, [-0.2, -0.1])
    # Jumps over several cells within one control step (a slow control rate): every record is a move to a
    # neighbour, the step's reward on the first; an L-shaped jump goes along y first where x first meets a wall.
    jumps = np.array([[2.0, 0.0], [2.0, 2.1], [0.1, 2.0], [1.0, 3.9]])
    rec = lift_path(arena, 1.0, jumps, np.array([-0.5, -0.25, -2.0]))
    moves = [(arena.cell_of(a), int(b) + 1, arena.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)]
    assert moves == [((2, 0), 1, (2, 1)), ((2, 1), 1, (2, 2)),
                     ((2, 2), 4, (1, 2)), ((1, 2), 4, (0, 2)),
                     ((0, 2), 1, (0, 3)), ((0, 3), 1, (0, 4)), ((0, 4), 2, (1, 4))]
    np.testing.assert_allclose(rec.reward, [-0.5, 0.0, -0.25, 0.0, -2.0, 0.0, 0.0])
    # Both L-shaped routes meet a wall: a staircase through free cells, along x whenever the rest allows it.
    stairs = parse_map("#..\n...\nS.#")  # walls at [0, 2] and [2, 0]
    rec = lift_path(stairs, 1.0, np.array([[0.0, 0.0], [2.0, 2.0]]), np.array([-1.0]))
    assert [(stairs.cell_of(a), int(b) + 1, stairs.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)] == [
        ((0, 0), 2, (1, 0)), ((1, 0), 1, (1, 1)), ((1, 1), 2, (2, 1)), ((2, 1), 1, (2, 2))]
    assert rec.state.dtype.kind == rec.action.dtype.kind == rec.next_state.dtype.kind == "i"
    # The same going right and down (the two axes step in opposite directions).
    down = parse_map("S.#\n...\n#..")  # walls at [2, 2] and [0, 0]
    rec = lift_path(down, 1.0, np.array([[0.0, 2.0], [2.0, 0.0]]), np.array([-1.0]))
    assert [(down.cell_of(a), int(b) + 1, down.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)] == [
        ((0, 2), 2, (1, 2)), ((1, 2), 3, (1, 1)), ((1, 1), 2, (2, 1)), ((2, 1), 3, (2, 0))]
    # No route through free cells (the path crossed a wall): the moves into and out of the wall give no record,
    # the move after it does, with the reward carried on.
    walled = parse_map("S#..\n....")
    rec = lift_path(walled, 1.0, np.array([[0.0, 1.0], [3.0, 1.0], [3.0, 0.0]]), np.array([-1.0, -0.5]))
    assert [(walled.cell_of(a), int(b) + 1, walled.cell_of(c)) for a, b, c in zip(rec.state, rec.action, rec.next_state)] == [
        ((2, 1), 2, (3, 1)), ((3, 1), 3, (3, 0))]
    np.testing.assert_allclose(rec.reward, [-1.0, -0.5])


def test_diverging_simulation_raises_a_clear_error(tmp_path, monkeypatch):
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics, SimulationError

    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    cfg = load_run_config("mujoco-wind").mujoco
    ph = Physics.build(parse_map("..\n.S"), cfg)
    ph.reset_to(np.array([1.0, 0.0]))
    ph.data.qvel[0] = np.nan
    with pytest.raises(SimulationError, match="diverged"):
        ph.step(3)
    bs = BatchStepper(ph)
    z = np.zeros((1, 2))
    with pytest.raises(SimulationError, match="diverged"):
        bs.step(np.array([[1.0, 0.0]]), np.array([[np.nan, 0.0]]), np.array([[1.0, 1.0]]), z, z)
    end, _, _ = bs.step(np.array([[1.0, 0.0]]), z, np.array([[1.0, 1.0]]), z, z)  # the stepper recovers
    np.testing.assert_allclose(end, [[1.0, 1.0]], atol=0.02)


def test_mujoco_config_errors_name_the_key():
    from causalnav.sim.config import MujocoConfig
    from causalnav.sim.task import ArenaTask

    with pytest.raises(ConfigError, match="unknown key 'wnd'"):
        from_dict(MujocoConfig, {"wnd": []}, where="mujoco")
    with pytest.raises(ConfigError, match="max_force"):
        from_dict(MujocoConfig, {"max_force": -1.0}, where="mujoco")
    with pytest.raises(ConfigError, match=r"centre_tolerance = 0.5 m must be less than half of mujoco.cell_size \(0.5 m\)"):
        from_dict(MujocoConfig, {"centre_tolerance": 0.5}, where="mujoco")
    assert from_dict(MujocoConfig, {"centre_tolerance": 0.9, "cell_size": 2.0}, where="mujoco").centre_tolerance == 0.9
    cfg = load_run_config("mujoco-wind")
    bad = from_dict(MujocoConfig, {"wind": [{"cell": [2, 3], "storm_probability": [0.5, 0.5]}]}, where="mujoco")
    with pytest.raises(ValueError, match=r"cell \[2, 3\] is not a free cell"):
        ArenaTask.build(cfg.scenario, bad)
    bad = from_dict(MujocoConfig, {"light_diffuse": [[1.0, 1.0, 1.0]]}, where="mujoco")
    with pytest.raises(ValueError, match="light_diffuse has 1 entries but there are 2 contexts"):
        ArenaTask.build(cfg.scenario, bad)


@pytest.mark.parametrize("name", ["PointArenaGrid", "PointArena"])
def test_the_v0_ids_whose_walls_held_the_robot_are_refused_naming_v1(name):
    # v0's robot took the walls' friction (see the MJCF): its dynamics are not v1's, so the old
    # id must not quietly give the new physics.
    with pytest.warns(DeprecationWarning), pytest.raises(gym.error.DeprecatedEnv, match=f"causalnav/{name}-v1"):
        gym.make(f"causalnav/{name}-v0")


def test_env_without_mujoco_table_is_a_config_error():
    with pytest.raises(ConfigError, match=r"no \[mujoco\] table"):
        gym.make("causalnav/PointArenaGrid-v1", config="paper-reward")


def test_continuous_env_paths_lift_to_records():
    from causalnav.sim.discretise import lift_path

    env = gym.make("causalnav/PointArena-v1", config="mujoco-lighting").unwrapped
    obs, _ = env.reset(seed=0)
    positions, rewards = [obs[:2].astype(float)], []
    for _ in range(40):  # a P-D controller to the centre of [2, 2], two cells up
        a = np.clip(2.0 * (np.array([2.0, 2.0]) - obs[:2]) - 0.8 * obs[2:], -1, 1)
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        assert info == {}
        positions.append(obs[:2].astype(float))
        rewards.append(r)
    rec = lift_path(env.arena, 1.0, np.array(positions), np.array(rewards))
    cells = [(env.arena.cell_of(s), int(a) + 1, env.arena.cell_of(s2)) for s, a, s2 in zip(rec.state, rec.action, rec.next_state)]
    assert cells[:2] == [((2, 0), 1, (2, 1)), ((2, 1), 1, (2, 2))]
    env.close()


def test_the_grid_env_refuses_an_action_it_would_otherwise_truncate():
    env = gym.make("causalnav/PointArenaGrid-v1", config="mujoco-wind")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in 0..3, got 2.5 \(float\)"):
        env.unwrapped.step(2.5)
    with pytest.raises(ValueError, match=r"action must be in 0..3, got 4"):
        env.unwrapped.step(4)
    s, *_ = env.unwrapped.step(np.int64(1))
    assert 0 <= s < env.observation_space.n
    env.close()


def _actions(env_id, n, seed=0):
    rng = np.random.default_rng(seed)
    return [int(rng.integers(4)) if env_id.endswith("Grid-v1") else rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(n)]


def _continue(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((np.asarray(obs).tolist(), float(r), term, trunc, {k: np.asarray(v).tolist() for k, v in info.items()}))
        if term or trunc:
            out.append(np.asarray(env.reset()[0]).tolist())
    return out


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
def test_pickle_and_deepcopy_continue_the_episode_identically(env_id):
    import copy
    import pickle

    env = gym.make(env_id, config="mujoco-wind", render_mode="rgb_array")
    env.reset(seed=4)
    _continue(env, _actions(env_id, 5, seed=1))  # mid-episode, mid-stream
    env.render()  # a live renderer must not stop the copy
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    later = _actions(env_id, 30, seed=2)
    expected = _continue(env, later)
    for clone in clones:
        assert _continue(clone, later) == expected
        assert clone.render().shape == env.render().shape
        clone.close()
    env.close()


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
def test_a_copys_divergence_check_reads_its_own_counters(env_id):
    import copy
    import pickle

    from causalnav.sim.physics import SimulationError

    env = gym.make(env_id, config="mujoco-wind").unwrapped
    env.reset(seed=0)
    for clone in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        clone.physics.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1
        with pytest.raises(SimulationError, match="diverged"):
            clone.physics.check()
        env.physics.check()  # the original's counters are its own: still clean


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
def test_a_step_without_a_running_episode_is_refused(env_id):
    """Before reset(), and after an episode ended (a goal, or the time limit): a clear error, not a silent
    step (the grid env paid the goal's reward again). Built directly, so that the time limit is the environment's own."""
    from causalnav.sim.envs import PointArenaEnv, PointArenaGridEnv

    cfg = load_run_config("mujoco-wind")
    env = (PointArenaGridEnv if env_id.endswith("Grid-v1") else PointArenaEnv)(cfg.scenario, cfg.mujoco)
    a = 0 if env_id.endswith("Grid-v1") else np.zeros(2, dtype=np.float32)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step(a)
    env.reset(seed=0)
    if env_id.endswith("Grid-v1"):
        # The red goal at [0, 4]: left twice from the start [2, 0], then up the left column until it terminates.
        for action in [3, 3] + [0] * 12:
            _, _, term, trunc, _ = env.step(action)
            assert not trunc
            if term:
                break
        assert term
    else:
        trunc = False
        while not trunc:
            _, _, term, trunc, _ = env.step(a)  # standing still: truncated at the time limit
            assert not term
    with pytest.raises(RuntimeError, match=r"after the episode ended \(terminated or truncated\): call reset\(\)"):
        env.step(a)
    env.reset()
    env.step(a)
    env.close()


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1"])
def test_the_spec_states_the_step_limit_and_make_sets_it_exactly(env_id):
    from gymnasium.wrappers import TimeAwareObservation

    from causalnav.sim.envs import PointArenaEnv, PointArenaGridEnv

    grid = env_id.endswith("Grid-v1")
    still = 2 if grid else np.zeros(2, dtype=np.float32)  # down into the border, or no force: never a goal

    cfg = load_run_config("mujoco-wind")
    direct = (PointArenaGridEnv if grid else PointArenaEnv)(cfg.scenario, cfg.mujoco)
    limit = steps_to_truncation(direct, still, 2000)  # the config's limit, as the project's runs build the env
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == gym.spec(env_id).max_episode_steps == limit
    assert steps_to_truncation(env, still, 2000) == limit
    longer = limit + 10
    env = gym.make(env_id, max_episode_steps=longer)  # not capped by a limit inside the environment
    assert env.spec.max_episode_steps == longer == steps_to_truncation(env, still, 2000)
    timed = TimeAwareObservation(gym.make(env_id), flatten=False)
    assert timed.observation_space["time"].high[0] == limit  # read from the spec
    timed.reset(seed=0)
    assert timed.step(still)[0]["time"][0] == 1
    short = (PointArenaGridEnv if grid else PointArenaEnv)(cfg.scenario, cfg.mujoco, max_episode_steps=3)
    assert steps_to_truncation(short, still, 10) == 3
    with pytest.raises(ValueError, match="max_episode_steps must be a positive int"):
        (PointArenaGridEnv if grid else PointArenaEnv)(cfg.scenario, cfg.mujoco, max_episode_steps=0)


def test_render_fps_is_the_simulated_time_per_step():
    """A video of either env plays in real time: render_fps = 1 / the simulated seconds one step advances."""
    grid = gym.make("causalnav/PointArenaGrid-v1")
    point = gym.make("causalnav/PointArena-v1")
    g0 = grid.reset(seed=0)[1]["sim_time"]
    g1 = grid.step(1)[4]["sim_time"]
    assert grid.metadata["render_fps"] == pytest.approx(1.0 / (g1 - g0))  # 1.5 s a macro-step under mujoco-wind
    assert grid.metadata["render_fps"] == pytest.approx(1 / 1.5)
    point.reset(seed=0)
    t0 = point.unwrapped.physics.time
    point.step(np.zeros(2, dtype=np.float32))
    assert point.metadata["render_fps"] == pytest.approx(1.0 / (point.unwrapped.physics.time - t0))
    assert point.metadata["render_fps"] == pytest.approx(10.0)
    from causalnav.sim.envs import PointArenaGridEnv

    assert PointArenaGridEnv.metadata["render_fps"] == 10  # the class's, untouched by the instances


def test_the_continuous_env_refuses_a_non_finite_action():
    env = gym.make("causalnav/PointArena-v1").unwrapped
    env.reset(seed=0)
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]):
        with pytest.raises(ValueError, match=r"action must be finite, got \["):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match=r"action must be 2 numbers .* got shape \(3,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    env.step(np.array([2.0, -3.0], dtype=np.float32))  # finite but out of the box: clipped, as before


def test_the_grid_cell_is_an_int_array_that_a_vector_env_stacks():
    env = gym.make("causalnav/PointArenaGrid-v1")
    _, info = env.reset(seed=0)
    assert info["cell"].dtype == np.int64 and info["cell"].tolist() == [2, 0]
    _, _, _, _, info = env.step(0)
    assert info["cell"].dtype == np.int64 and info["cell"].shape == (2,)
    vec = gym.make_vec("causalnav/PointArenaGrid-v1", num_envs=2, vectorization_mode="sync")
    _, infos = vec.reset(seed=0)
    assert infos["cell"].dtype == np.int64 and infos["cell"].shape == (2, 2)
    vec.close()


@pytest.mark.parametrize("env_id", ["causalnav/PointArenaGrid-v1", "causalnav/PointArena-v1", "causalnav/TabularArena-v0"])
def test_a_config_path_keeps_the_spec_json(env_id):
    from pathlib import Path

    name = "paper-transition" if env_id.endswith("TabularArena-v0") else "mujoco-lighting"
    path = Path(__file__).resolve().parent.parent / "runs" / f"{name}.toml"  # a config given by path, not by name
    env = gym.make(env_id, config=path)
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    assert spec.kwargs["config"] == str(path)
    again = gym.make(spec)  # the JSON spec rebuilds the same env
    assert again.observation_space == env.observation_space
    a = 0 if isinstance(env.action_space, gym.spaces.Discrete) else np.array([0.5, 0.5], dtype=np.float32)
    env.reset(seed=3)
    again.reset(seed=3)
    assert np.asarray(env.step(a)[0]).tolist() == np.asarray(again.step(a)[0]).tolist()


def _coarse(timestep: float = 0.25):
    """mujoco-wind with a time step so coarse that the robot passes through the border wall (soft contacts miss it)."""
    import dataclasses

    cfg = load_run_config("mujoco-wind")
    return cfg, dataclasses.replace(cfg.mujoco, timestep=timestep, control_time=timestep)


def test_a_robot_that_passes_through_a_wall_is_a_simulation_error_that_says_what_to_do():
    """Every path that steps the physics: the batched Monte Carlo model and the demonstrator raised a bare ValueError
    (a traceback out of `causalnav run`), and the continuous env let the robot leave the arena silently, clipping its
    observation to the box (the robot was 10 m outside while the observation said it stood at the border)."""
    from causalnav.sim.collect import collect_demonstrations
    from causalnav.sim.discretise import estimate_lifted_model
    from causalnav.sim.envs import PointArenaEnv, PointArenaGridEnv
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics, SimulationError
    from causalnav.sim.task import ArenaTask

    cfg, coarse = _coarse()
    task = ArenaTask.build(cfg.scenario, coarse)
    stepper = BatchStepper(Physics.build(task.arena, coarse))
    advice = r"passed through a wall.*reduce mujoco\.timestep"
    with pytest.raises(SimulationError, match=advice):
        estimate_lifted_model(task, stepper, rollouts=5, rng=np.random.default_rng(0))
    down = np.zeros((2, task.arena.n_states, 4))
    down[..., 2] = 1.0  # always down, into the border
    with pytest.raises(SimulationError, match=advice):
        collect_demonstrations(task, stepper, down, episodes=3, episode_length=5, mode="trajectories", rng=np.random.default_rng(0))
    with pytest.raises(SimulationError, match=advice):
        collect_demonstrations(task, stepper, down, episodes=3, episode_length=5, mode="independent", rng=np.random.default_rng(0))
    grid = PointArenaGridEnv(cfg.scenario, coarse)
    grid.reset(seed=0)
    with pytest.raises(SimulationError, match=advice):
        for _ in range(5):
            grid.step(2)
    point = PointArenaEnv(cfg.scenario, coarse)
    point.reset(seed=0)
    with pytest.raises(SimulationError, match=advice):
        for _ in range(30):
            obs, *_ = point.step(np.array([0.0, -1.0], dtype=np.float32))
            assert point.observation_space.contains(obs) and abs(obs[1] - point.physics.position()[1]) < 1e-6
    # At the shipped time step the border holds: full force into it, the observation is the true position.
    point = PointArenaEnv(cfg.scenario, cfg.mujoco)
    point.reset(seed=0)
    for _ in range(30):
        obs, *_ = point.step(np.array([0.0, -1.0], dtype=np.float32))
    assert -0.5 < point.physics.position()[1] == pytest.approx(float(obs[1]), abs=1e-6)


@pytest.mark.parametrize("field, value", [("control_time", 0.01), ("control_time", 0.15), ("move_time", 1.01), ("settle_time", 0.07)])
def test_a_phase_time_that_is_not_a_whole_number_of_time_steps_is_refused(field, value):
    """The simulator runs whole time steps: control_time = 0.01 s ran 0.02 s per step of PointArena-v1 while the
    step cost and the episode limit (7500 steps: 150 s of simulated time, not 75 s) were computed for 0.01 s."""
    from causalnav.sim.config import MujocoConfig

    with pytest.raises(ConfigError, match=rf"mujoco\.{field} = {value} s is not a whole number of time steps \(mujoco\.timestep = 0\.02 s\)"):
        from_dict(MujocoConfig, {field: value}, where="mujoco")
    from_dict(MujocoConfig, {field: value, "timestep": 0.01 if field != "control_time" or value != 0.15 else 0.05}, where="mujoco")


def test_each_step_advances_the_simulated_time_the_config_states():
    from causalnav.sim.envs import PointArenaEnv, PointArenaGridEnv

    cfg = load_run_config("mujoco-wind")
    for mj in (cfg.mujoco, from_dict(type(cfg.mujoco), {"timestep": 0.005, "move_time": 0.8, "settle_time": 0.45, "control_time": 0.05}, where="mujoco")):
        grid, point = PointArenaGridEnv(cfg.scenario, mj), PointArenaEnv(cfg.scenario, mj)
        grid.reset(seed=0), point.reset(seed=0)
        grid.step(1), point.step(np.zeros(2, dtype=np.float32))
        assert grid.physics.time == pytest.approx(mj.move_time + mj.settle_time)
        assert point.physics.time == pytest.approx(mj.control_time)


def test_the_robot_slides_along_a_wall_as_its_mjcf_declares_frictionless():
    """The robot's geom says friction 0, but MuJoCo mixes two geoms' contact parameters by taking the larger, so the
    walls' default friction 1 applied: pressed into the border at full force, the robot moved 0.01 m sideways where
    it moves 0.32 m in the open, and at a wind cell a move into the wall was never blown down by a storm (300 of 300
    stayed), unlike every other move from that cell. The robot's priority makes its own contact parameters apply."""
    from causalnav.sim.envs import PointArenaEnv
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics

    cfg = load_run_config("mujoco-wind")
    env = PointArenaEnv(cfg.scenario, cfg.mujoco)
    mj = cfg.mujoco
    moved = []
    for push in (0.0, -1.0):  # none, or the full motor force into the south border
        env.reset(seed=0)
        env.physics.reset_to(np.array([0.0, -0.3]))  # touching the border (its face at -0.5, the radius 0.2)
        env.physics.set_force(np.zeros(2))
        env.physics.set_control(np.array([0.5, push]))
        env.physics.step(25)
        moved.append(env.physics.position()[0])
    # Along the wall as in the open: x(t) of a mass under a constant force F against viscous damping c.
    F, c, m, t = 0.5 * mj.max_force, mj.damping, mj.robot_mass, 25 * mj.timestep
    analytic = F / c * (t - m / c * (1 - np.exp(-c * t / m)))
    assert moved[0] == pytest.approx(analytic, rel=0.01)
    assert moved[1] == pytest.approx(moved[0], rel=0.01)
    # A storm meets a move into the wall as any other move from a wind cell: it blows the robot down a row.
    stepper = BatchStepper(Physics.build(env.arena, mj))  # the grid's position servos
    for cell, into_wall in (((0, 2), (-1, 0)), ((4, 2), (1, 0))):
        start = np.array([cell], dtype=float)
        for gust, lands in ((16.0, (cell[0], 1)), (2.0, cell)):
            end, _, _ = stepper.step(start, np.zeros((1, 2)), start + into_wall, np.zeros((1, 2)), np.array([[0.0, -gust]]))
            assert tuple(np.round(end[0]).astype(int)) == lands, (cell, gust)


def test_a_calm_gust_that_can_outblow_a_storm_is_refused_and_equal_ends_are_not():
    from causalnav.sim.config import MujocoConfig

    with pytest.raises(ConfigError, match=r"mujoco\.wind at \[0, 2\]: calm_force \[0\.0, 16\.0\] reaches above storm_force's lower end 15 N"):
        from_dict(MujocoConfig, {"wind": [{"cell": [0, 2], "calm_force": [0.0, 16.0], "storm_force": [15.0, 17.5]}]}, where="mujoco")
    # Touching ranges, and no wind at all (both zero), are consistent.
    for calm, storm in (([0.0, 15.0], [15.0, 17.5]), ([0.0, 0.0], [0.0, 0.0])):
        w = from_dict(MujocoConfig, {"wind": [{"cell": [0, 2], "calm_force": calm, "storm_force": storm}]}, where="mujoco").wind[0]
        assert list(w.calm_force) == calm and list(w.storm_force) == storm


@pytest.mark.parametrize("entry, named", [({"direction": [float("nan"), -1.0]}, "direction"), ({"direction": [float("inf"), 0.0]}, "direction"),
                                          ({"storm_force": [15.0, float("inf")]}, "storm_force"), ({"calm_force": [float("nan"), 4.0]}, "calm_force")])
def test_a_wind_cell_with_a_non_finite_number_is_refused_naming_the_field(entry, named):
    """A NaN or infinite gust was accepted and surfaced later as 'the simulation diverged: reduce mujoco.timestep', which
    sends the user to the wrong key."""
    from causalnav.sim.config import MujocoConfig

    with pytest.raises(ConfigError, match=rf"mujoco\.wind at \[0, 2\]: {named} must be finite"):
        from_dict(MujocoConfig, {"wind": [{"cell": [0, 2], **entry}]}, where="mujoco")
