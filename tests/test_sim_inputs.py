"""The simulator's inputs are checked where they enter: the discretiser's positions, actions and lengths, the physics'
controls, forces and the robot leaving the walls, and the MuJoCo config classes built in Python (the loader's checks)."""

from __future__ import annotations

import copy
import dataclasses
import json
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

from causalnav.configio import ConfigError, from_dict
from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import parse_map

WIND_MAP = "R...G\n.###.\n.....\n.....\n..S.."  # mujoco-wind's map, 5 x 5 cells
EXTENT = r"cells \[0, 0\] to \[4, 4\] \(cell_size 1 m\) span x from -0\.5 to 4\.5 m and y from -0\.5 to 4\.5 m"


# ---------------------------------------------------------------------------- the discretiser


def test_lift_path_refuses_a_non_finite_position_quickly_under_a_memory_cap():
    """A NaN position cast to the cell -2**63, and the route to it was walked cell by cell: 24 GB, then the OOM killer.
    Run in a subprocess whose address space is capped at 1.5 GB, so that a regression fails here instead."""
    script = textwrap.dedent(f"""
        import json, resource, time
        import numpy as np
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))
        from causalnav.sim.discretise import lift_path
        from causalnav.tabular.arena import parse_map
        arena = parse_map({WIND_MAP!r})
        out = {{}}
        for name, bad in (("nan", [np.nan, 0.0]), ("inf", [2.0, -np.inf])):
            t = time.perf_counter()
            try:
                lift_path(arena, 1.0, np.array([[2.0, 0.0], bad]), np.array([-1.0]))
                out[name] = ["returned", time.perf_counter() - t]
            except BaseException as exc:
                out[name] = [type(exc).__name__ + ": " + str(exc), time.perf_counter() - t]
        print(json.dumps(out))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, (message, seconds) in out.items():
        assert message.startswith("ValueError: positions[1] = ") and "is not finite" in message, (name, message)
        assert seconds < 0.5, (name, seconds)


@pytest.mark.parametrize("far", [[1e7, 0.0], [2.0, -3.0], [5.0, 2.0], [2.0, 4.6]])
def test_lift_path_refuses_a_position_outside_the_arena_naming_it_and_the_extent(far):
    """1e7 m took 20 s and made 'right' records of cells that do not exist; [2, -3] silently gave no record at all."""
    from causalnav.sim.discretise import lift_path

    arena = parse_map(WIND_MAP)
    t = time.perf_counter()
    with pytest.raises(ValueError, match=rf"positions\[1\] = \[{far[0]}, {far[1]}\] lies outside the arena: its {EXTENT}"):
        lift_path(arena, 1.0, np.array([[2.0, 0.0], far, [2.0, 0.0]]), np.array([-1.0, -1.0]))
    assert time.perf_counter() - t < 0.5
    # The edge of the last cell is still inside (the cell whose centre is nearest, cells_of's rule).
    assert len(lift_path(arena, 1.0, np.array([[2.0, 0.0], [2.0, 0.45], [4.45, 0.0]]), np.array([-1.0, -1.0]))) >= 1


def test_lift_path_refuses_rewards_that_do_not_match_the_steps():
    from causalnav.sim.discretise import lift_path

    arena = parse_map(WIND_MAP)
    with pytest.raises(ValueError, match=r"rewards must have shape \(1,\), one per control step of the 2 positions"):
        lift_path(arena, 1.0, np.array([[2.0, 0.0], [2.0, 1.0]]), np.array([-1.0, -1.0]))
    with pytest.raises(ValueError, match=r"positions must be positions of shape \(N, 2\)"):
        lift_path(arena, 1.0, np.array([[2.0, 0.0, 0.0], [2.0, 1.0, 0.0]]), np.array([-1.0]))


@pytest.mark.parametrize("kwargs, message", [
    ({"start": [[2.0, 0.0], [2.0, 0.0]]}, r"start has 2 positions and action 1 entries: lengths must agree"),
    ({"end": [[2.0, 1.0], [2.0, 1.0]]}, r"end has 2 positions and action 1 entries: lengths must agree"),
    ({"reward": [-1.0, -1.0, -1.0]}, r"reward must have shape \(1,\), one entry per macro-step, got shape \(3,\)"),
    ({"episode": [0, 0]}, r"episode must have shape \(1,\)"),
    ({"action": [7]}, r"action\[0\] = 7 is not a macro-action: actions are 0-based, 0\.\.3"),
    ({"action": [-1]}, r"action\[0\] = -1 is not a macro-action"),
    ({"action": [0.5]}, r"action\[0\] = 0\.5 is not a whole number"),
    ({"action": [np.nan]}, r"action\[0\] = nan is not a whole number"),
    ({"action": [[0]]}, r"action must have shape \(N,\)"),
    ({"start": [[np.nan, 0.0]]}, r"start\[0\] = \[nan, 0\.0\] is not finite"),
    ({"cell_size": -1.0}, r"cell_size must be a positive finite number"),
])
def test_lift_macro_steps_refuses_inputs_that_disagree_naming_the_argument(kwargs, message):
    """A 2-start, 1-action, 3-reward call returned records with arrays of lengths 2, 1, 1, 3; action 7 was a record."""
    from causalnav.sim.discretise import lift_macro_steps

    args = {"cell_size": 1.0, "start": [[2.0, 0.0]], "action": [0], "end": [[2.0, 1.0]], "reward": [-1.0], **kwargs}
    arena = parse_map(WIND_MAP)
    with pytest.raises(ValueError, match=message):
        lift_macro_steps(arena, args.pop("cell_size"), np.asarray(args.pop("start")), np.asarray(args.pop("action")),
                         np.asarray(args.pop("end")), np.asarray(args.pop("reward")), **{k: np.asarray(v) for k, v in args.items()})


@pytest.mark.parametrize("cell_size", [0.0, -1.0, np.nan, np.inf, "1"])
def test_states_of_refuses_a_cell_size_that_is_not_a_positive_number(cell_size):
    """0 gave 'cell [-9223372036854775808, ...]'; -1 mirrored [-2, 0] onto the state at [2, 0]."""
    from causalnav.sim.discretise import simulated_states_of, states_of

    arena = parse_map(WIND_MAP)
    for f in (states_of, simulated_states_of):
        with pytest.raises(ValueError, match=r"cell_size must be a positive finite number \(metres per cell\)"):
            f(arena, np.array([[-2.0, 0.0]]), cell_size)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [1e300, 0.0]])
def test_states_of_names_a_non_finite_or_far_position_without_a_numpy_warning(bad):
    from causalnav.sim.discretise import states_of

    arena = parse_map(WIND_MAP)
    expected = r"position\[1\] = .* is not finite" if not np.isfinite(bad).all() else r"lies in no free cell .*the robot left the arena"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 'invalid value encountered in cast' came with the NaN
        with pytest.raises(ValueError, match=expected):
            states_of(arena, np.array([[2.0, 0.0], bad]), 1.0)


# ---------------------------------------------------------------------------- the physics


@pytest.fixture(scope="module")
def wind():
    cfg = load_run_config("mujoco-wind")
    from causalnav.sim.task import ArenaTask

    return cfg, ArenaTask.build(cfg.scenario, cfg.mujoco).arena


@pytest.mark.parametrize("actuation", ["servo", "motor"])
@pytest.mark.parametrize("setter, value, named", [
    ("set_control", [np.nan, 0.0], "control"), ("set_control", [0.0, np.inf], "control"), ("set_control", [1e11, 0.0], "control"),
    ("set_force", [np.nan, 0.0], "force"), ("set_force", [0.0, -np.inf], "force"), ("set_control", [0.0, 0.0, 0.0], "control"),
    ("reset_to", [np.nan, 0.0], "position"),
])
def test_a_non_finite_input_is_refused_where_it_is_set(wind, actuation, setter, value, named):
    """MuJoCo zeroed a NaN control, printed 'WARNING: Nan, Inf or huge value in CTRL' and stepped on."""
    from causalnav.sim.physics import Physics

    cfg, arena = wind
    ph = Physics.build(arena, cfg.mujoco, actuation=actuation)
    ph.reset_to(np.array([2.0, 0.0]))
    with pytest.raises(ValueError, match=rf"^{named} must be"):
        getattr(ph, setter)(np.array(value))
    assert np.isfinite(ph.data.ctrl).all() and np.isfinite(ph.data.qfrc_applied).all()


def test_step_raises_when_the_robot_leaves_the_walls_or_its_position_is_not_finite(wind, tmp_path, monkeypatch):
    """1e9 N for 50 steps sent the robot to x = 1.6e8 m, and step said nothing."""
    from causalnav.sim.physics import Physics, SimulationError

    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warnings to MUJOCO_LOG.TXT in the working directory
    cfg, arena = wind
    ph = Physics.build(arena, cfg.mujoco)
    ph.reset_to(np.array([2.0, 0.0]))
    ph.set_force([1e9, 0.0])
    with pytest.raises(SimulationError, match=r"passed through a wall: position \[.*\] lies in no free cell.*reduce mujoco\.timestep"):
        ph.step(50)
    for outside in ([-0.6, 0.0], [4.6, 0.0], [2.0, -0.6], [2.0, 4.6]):
        ph.reset_to(np.array([2.0, 0.0]))
        ph.data.qpos[:2] = outside  # a state written past the border's inner face
        with pytest.raises(SimulationError, match="passed through a wall"):
            ph.step(1)
    ph.reset_to(np.array([2.0, 0.0]))
    ph.data.qpos[0] = np.inf
    with pytest.raises(SimulationError, match="diverged|passed through a wall"):
        ph.step(1)
    # Full servo force against the border: the wall holds and step does not complain.
    ph.reset_to(np.array([2.0, 0.0]))
    ph.set_control([2.0, -5.0])
    ph.step(200)
    assert -0.5 < ph.position()[1] < 0.0


def test_a_copys_wall_check_reads_its_own_position(wind):
    """The position check reads cached views of ``qpos``/``qvel``: a copy must read its own data's, not the original's."""
    import pickle

    from causalnav.sim.physics import Physics, SimulationError

    cfg, arena = wind
    ph = Physics.build(arena, cfg.mujoco)
    ph.reset_to(np.array([2.0, 0.0]))
    for other in (copy.deepcopy(ph), pickle.loads(pickle.dumps(ph))):
        other.data.qpos[0] = 9.0
        with pytest.raises(SimulationError, match="passed through a wall"):
            other.step(1)
        ph.step(1)  # the original still stands inside
        ph.data.qpos[0] = 9.0
        with pytest.raises(SimulationError):
            ph.step(1)
        other.reset_to(np.array([2.0, 0.0]))
        other.step(1)  # and the copy does not see the original's
        ph.reset_to(np.array([2.0, 0.0]))


# ---------------------------------------------------------------------------- the config classes


@pytest.mark.parametrize("build, message", [
    (lambda mj, W, M: dataclasses.replace(mj, light_diffuse=((1, 1), (0.5, 0.5))), r"mujoco\.light_diffuse\[0\]: expected 3 entries, got 2"),
    (lambda mj, W, M: dataclasses.replace(mj, light_diffuse=((1, 1, 1), "abc")), r"mujoco\.light_diffuse\[1\]: expected a list of numbers"),
    (lambda mj, W, M: W(cell=(0, 2), direction=(0.0, 1.0, 0.0)), r"mujoco\.wind at \[0, 2\]: direction: expected 2 entries, got 3"),
    (lambda mj, W, M: W(cell=(0, 2), storm_force=(15.0, 16.0, 17.0)), r"mujoco\.wind at \[0, 2\]: storm_force: expected 2 entries, got 3"),
    (lambda mj, W, M: W(cell=(0, 2.5)), r"mujoco\.wind: cell\[1\]: expected a whole number, got 2\.5"),
    (lambda mj, W, M: W(cell=(0, 2, 1)), r"mujoco\.wind: cell: expected 2 entries, got 3"),
    (lambda mj, W, M: M(max_steps=2.5), r"mujoco\.max_steps: expected a whole number, got 2\.5"),
    (lambda mj, W, M: M(render_size=256.0), r"mujoco\.render_size: expected a whole number, got 256\.0"),
    (lambda mj, W, M: M(timestep="0.02"), r"mujoco\.timestep: expected a number, got '0\.02'"),
    (lambda mj, W, M: M(wind=({"cell": [0, 2]},)), r"mujoco\.wind\[0\]: expected a WindCell"),
])
def test_the_config_classes_make_the_loaders_checks(wind, build, message):
    """A 2-entry light colour failed only at env construction (a numpy broadcast error); a 3-entry wind direction and
    max_steps = 2.5 were accepted."""
    from causalnav.sim.config import MujocoConfig, WindCell

    with pytest.raises(ValueError, match=message):
        build(wind[0].mujoco, WindCell, MujocoConfig)


@pytest.mark.parametrize("table, python", [
    ({"max_steps": 2.5}, r"mujoco\.max_steps: expected a whole number, got 2\.5"),
    ({"light_diffuse": [[1.0, 1.0]]}, r"mujoco\.light_diffuse\[0\]: expected 3 entries, got 2"),
])
def test_the_python_messages_are_the_loaders(table, python):
    from causalnav.sim.config import MujocoConfig

    with pytest.raises(ConfigError, match=python):
        from_dict(MujocoConfig, table, where="mujoco")


def test_every_shipped_config_loads():
    from causalnav.resources import shipped_config_names

    for name in shipped_config_names():
        load_run_config(name)


def test_a_storm_weaker_than_the_servo_is_warned_of_naming_both_forces(tmp_path, capsys):
    """storm_force = [5, 6] under the servo's 10 N loaded silently: no storm blew the robot back, and the run had no wind.
    It stays loadable (a sweep over the storm's strength may want a calm corridor), with a warning."""
    from causalnav.errors import InputWarning

    path = tmp_path / "weak.toml"
    path.write_text('extends = "mujoco-wind"\n[[mujoco.wind]]\ncell = [0, 2]\nstorm_probability = [0.3, 0.95]\nstorm_force = [5.0, 6.0]\n')
    message = (r"mujoco\.wind at \[0, 2\]: storm_force's upper end 6 N does not exceed mujoco\.max_force = 10 N, the servo's force "
               r"limit per axis.*little wind; for a wind study make storm_force exceed 10 N, or lower mujoco\.max_force")
    with pytest.warns(InputWarning, match=message):
        assert load_run_config(path).mujoco.wind[0].storm_force == (5.0, 6.0)


def test_a_storm_must_beat_the_servo_on_one_axis():
    """The servo's limit is per axis: a slanted gust of 12 N is 8.5 N on each axis, which the servo holds; equal to the
    limit is not above it; a gust whose upper end beats it, and zero wind (declared: no storm), are left alone."""
    import warnings

    from causalnav.errors import InputWarning
    from causalnav.sim.config import MujocoConfig, WindCell

    def mj(**w):
        return MujocoConfig(wind=(WindCell(cell=(0, 2), **w),))

    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        assert mj(storm_force=(10.5, 12.0)).wind[0].storm_force == (10.5, 12.0)
        assert mj(storm_force=(15.0, 17.5), direction=(0.6, -0.8)).wind  # 14 N on y
        assert mj(storm_force=(8.0, 12.0), calm_force=(0.0, 8.0)).wind  # some gusts beat the servo
        assert mj(storm_force=(0.0, 0.0), calm_force=(0.0, 0.0)).wind  # no wind at all
        assert MujocoConfig(max_force=4.0, wind=(WindCell(cell=(0, 2), storm_force=(5.0, 6.0), calm_force=(0.0, 3.0)),)).max_force == 4.0
    with pytest.warns(InputWarning, match=r"upper end 12 N \(along direction \[1\.0, 1\.0\]: 8\.485 N on its stronger axis\) does not "
                                          r"exceed mujoco\.max_force = 10 N.*exceed 14\.14 N"):
        mj(storm_force=(11.0, 12.0), direction=(1.0, 1.0))
    with pytest.warns(InputWarning, match="does not exceed mujoco.max_force"):
        mj(storm_force=(9.0, 10.0), calm_force=(0.0, 0.0))
