"""Smoke run of ``causalnav run`` through a subprocess with tiny budgets: every output, coverage, resume, the .rrd."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco  # noqa: F401  (a hard dependency: a broken install must fail, not skip)
import numpy as np
import pytest

from causalnav.experiments.scoring import score_method

RUNS = Path(__file__).resolve().parent.parent / "runs"


def tiny_config(tmp_path: Path, name: str) -> Path:
    text = (RUNS / f"{name}.toml").read_text()
    text = text.replace("mc_rollouts = 300", "mc_rollouts = 12\nrerun_episodes = 1").replace("[mujoco]\n", "[mujoco]\nrender_size = 64\n")
    text = text.replace("episodes = 1000\nepisode_length = 30", "episodes = 40\nepisode_length = 20")
    assert "mc_rollouts = 12" in text and "episodes = 40" in text
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def _run(args, **kw):
    return subprocess.run([sys.executable, "-m", "causalnav.cli", "run", *map(str, args)], capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize("name", ["mujoco-wind", "mujoco-lighting"])
def test_causalnav_run_smoke(tmp_path, name):
    cfg = tiny_config(tmp_path, name)
    out = tmp_path / "out"
    proc = _run([cfg, "--out", out, "--trials", 1, "--episodes", 3, "--workers", 1, "--no-progress"])
    assert proc.returncode == 0, proc.stderr
    for f in ("config.json", "lifted_model.npz", "dataset.csv", "bounds.npz", "summary.json", "curves.csv",
              f"{name}-q-vs-cbc_q.png", f"{name}-ucb_q-vs-cb_ucb_q.png", f"regret-ratios-{name}.png", f"{name}.rrd"):
        assert (out / f).is_file(), f
    S = json.loads((out / "summary.json").read_text())
    assert set(S["methods"]) == {"q", "cbc_q", "ucb_q", "cb_ucb_q"}
    for m, M in S["methods"].items():  # the scores are those of the trial files
        (f,) = sorted((out / "trials" / m).glob("trial-*.npz"))
        with np.load(f) as z:
            assert M == json.loads(json.dumps(score_method(z["values"][None], z["policy_values"][None], S["V_star"], S["band"],
                                                           returns=z["returns"][None])))
    cov = S["bounds_coverage"]
    # The bounds claim all pairs at once (with probability >= 1 - delta): every non-goal pair is covered.
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.scenario import build_model

    live = int((~build_model(load_run_config(cfg).scenario).model.absorbing).sum())
    assert cov["pairs"] == 4 * live and cov["covered"] == cov["pairs"] and cov["uncovered"] == []
    assert S["lifted_model"]["calm_landing_rate"] >= 0.99
    lo, hi = S["value_bounds"]
    assert lo <= S["V_star"] <= hi
    with np.load(out / "bounds.npz") as b:
        s0 = 2  # [2, 0], the start, is state 2 (cells sorted by y, then x)
        assert [b["V_lo"][s0], b["V_hi"][s0]] == pytest.approx([lo, hi]) and b["V_star"][s0] == pytest.approx(S["V_star"])
        assert (b["V_lo"] <= b["V_star"] + 1e-9).all() and (b["V_star"] <= b["V_hi"] + 1e-9).all()

    # The dataset is the documented file format, and has no context column.
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.dataset import load_dataset

    header = (out / "dataset.csv").read_text().splitlines()[0]
    assert header == "x,y,action,next_x,next_y,reward,episode,terminated,truncated"
    assert len(load_dataset(out / "dataset.csv", load_run_config(cfg).scenario.arena())) == S["bounds"]["records"]

    # The recording has the entities of the issue.
    import rerun as rr

    reader = rr.chunk.RrdReader(str(out / f"{name}.rrd"))
    ents, static = {}, set()
    for chunk in reader.stream():
        ents.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
        if chunk.is_static:
            static.add(chunk.entity_path)
    n_bp = len(reader.blueprints())
    assert {"/arena/floor", "/arena/goals/red", "/bounds/value/cells", "/bounds/q/cells", "/context/about"} <= static
    assert any(e.startswith("/demonstrator/") for e in static)
    assert "sim_time" in ents["/arena/robot"] and "sim_time" in ents["/context/u"] and "sim_time" in ents["/camera/replay"]
    assert "episode" in ents["/curves/q_vs_cbc_q/cbc_q"] and "episode" in ents["/policy/cbc_q"]
    assert n_bp == 1

    # Resumable: a rerun with the same --out keeps the finished trials and the dataset.
    stamp = {p: p.stat().st_mtime_ns for p in [out / "dataset.csv", *sorted((out / "trials").rglob("*.npz"))]}
    proc = _run([cfg, "--out", out, "--trials", 1, "--episodes", 3, "--workers", 1, "--no-progress", "--rerun", "off"])
    assert proc.returncode == 0, proc.stderr
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp
    assert json.loads((out / "summary.json").read_text())["methods"] == S["methods"]

    # A file cut short (a crash, a full disk) is recomputed, not fatal: a trial and the lifted model.
    trial = out / "trials" / "q" / "trial-000.npz"
    for f in (trial, out / "lifted_model.npz"):
        f.write_bytes(f.read_bytes()[:50])
    proc = _run([cfg, "--out", out, "--trials", 1, "--episodes", 3, "--workers", 1, "--no-progress", "--rerun", "off"])
    assert proc.returncode == 0, proc.stderr
    assert np.load(trial)["values"].shape == (3,)
    assert json.loads((out / "summary.json").read_text())["methods"] == S["methods"]


def test_run_errors_are_one_line(tmp_path):
    proc = _run(["paper-reward", "--out", tmp_path])
    assert proc.returncode == 2 and "needs a [mujoco] table" in proc.stderr and "Traceback" not in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text((RUNS / "mujoco-wind.toml").read_text().replace("mc_rollouts = 300", "mc_rolouts = 300"))
    proc = _run([bad, "--out", tmp_path])
    assert proc.returncode == 2 and "unknown key 'mc_rolouts'" in proc.stderr and "Traceback" not in proc.stderr
    # A time step too coarse for the robot's speed carries it through the border wall: one line that says what to change.
    coarse = tmp_path / "coarse.toml"
    coarse.write_text(tiny_config(tmp_path, "mujoco-wind").read_text().replace("[mujoco]\n", "[mujoco]\ntimestep = 0.25\ncontrol_time = 0.25\n"))
    proc = _run([coarse, "--out", tmp_path / "coarse", "--trials", 1, "--episodes", 1, "--no-progress", "--rerun", "off"])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "the robot passed through a wall" in proc.stderr and "reduce mujoco.timestep" in proc.stderr


def test_a_macro_action_too_short_to_reach_the_next_cell_is_said_with_what_to_change(tmp_path):
    """move_time = 0.1 s: a calm move covers a tenth of a cell, every move stays put and V* is the cost of never
    arriving; the run went on and printed only 'calm landing rate 0.3056' in its table. Now the lifted-model stage
    says what is wrong and what to change, on a fresh run and on a resumed one; the shipped config says nothing."""
    import dataclasses

    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.sim_stages import SimWorld, lift

    base = load_run_config("mujoco-wind")
    base = dataclasses.replace(base, simulate=dataclasses.replace(base.simulate, mc_rollouts=4))
    short = dataclasses.replace(base, mujoco=dataclasses.replace(base.mujoco, move_time=0.1))
    for cfg, warned in ((base, False), (short, True)):
        out = tmp_path / str(warned)
        out.mkdir()
        for _ in ("fresh", "resumed"):
            said: list[str] = []
            lifted = lift(cfg, SimWorld.build(cfg, "t"), out, show_progress=False, log=said.append)
            found = [m for m in said if "calm moves" in m]
            assert (lifted.calm_landing_rate < 0.99) == warned
            if warned:
                assert len(found) == 1, said
                assert f"only {100 * lifted.calm_landing_rate:.1f}% of calm moves" in found[0] and "mujoco.move_time" in found[0]
            else:
                assert found == [], said


def test_a_resumed_run_records_the_same_demonstrator_episodes_as_a_fresh_one(tmp_path):
    """A fresh run's recording shows the first episodes of its dataset; a resumed run (the dataset read back, its
    physics paths gone) drew new episodes from another seed stream, so the same --out gave another .rrd (a 20-step
    episode became an 8-step one). Now the resumed run replays the demonstrator stage's own stream."""
    import dataclasses

    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.sim_stages import SimWorld, collect, demonstrations_for_recording, lift

    cfg = load_run_config(tiny_config(tmp_path, "mujoco-wind"))
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, episodes=15))
    world = SimWorld.build(cfg, "t")
    out = tmp_path / "out"
    out.mkdir()
    lifted = lift(cfg, world, out, show_progress=False, log=lambda _: None)
    fresh = collect(cfg, world, lifted, out, name="t", show_progress=False, log=lambda _: None)
    resumed = collect(cfg, world, lifted, out, name="t", show_progress=False, log=lambda _: None)
    assert fresh.collected is not None and resumed.collected is None  # read back: no physics paths
    a, b = demonstrations_for_recording(cfg, world, fresh), demonstrations_for_recording(cfg, world, resumed)
    assert a is fresh.collected
    assert sorted(a.paths) == sorted(b.paths) and a.paths
    for ep in a.paths:
        assert [k for k, _ in a.paths[ep]] == [k for k, _ in b.paths[ep]]
        for (_, p), (_, q) in zip(a.paths[ep], b.paths[ep]):
            np.testing.assert_array_equal(p, q)
    for field in ("contexts", "start", "end"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(a.records.action, b.records.action)
    np.testing.assert_array_equal(a.records.reward, b.records.reward)


def test_a_result_that_cannot_be_written_names_the_result_not_a_temporary_file(tmp_path):
    """A folder where the run writes dataset.csv: the error named '.dataset.csv.on2wu355.tmp', a file the user never
    sees and which no longer exists; it names dataset.csv, and leaves no temporary file behind."""
    from causalnav.atomicio import atomic_write_text

    target = tmp_path / "dataset.csv"
    target.mkdir()
    with pytest.raises(IsADirectoryError) as caught:
        atomic_write_text(target, "x")
    assert caught.value.filename == str(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset.csv"]
    cfg = tiny_config(tmp_path, "mujoco-wind")
    out = tmp_path / "out"
    (out / "dataset.csv").mkdir(parents=True)
    proc = _run([cfg, "--out", out, "--trials", 1, "--episodes", 1, "--no-progress", "--rerun", "off"])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().endswith(f"cannot use {out / 'dataset.csv'}: Is a directory"), proc.stderr
    assert (out / "lifted_model.npz").is_file()  # what was written before is kept


def test_the_lifted_model_is_recomputed_when_the_robots_mjcf_changes(tmp_path, monkeypatch):
    """The stage's fingerprint held the configs, not the robot's MJCF: a run folder made before a change of the robot's
    physics (as the frictionless robot) resumed on the old Monte Carlo model, and with it the old dataset, bounds and
    trials (which all follow the model's fingerprint), silently."""
    import dataclasses

    import causalnav.resources as resources
    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.sim_stages import SimWorld, lift

    cfg = load_run_config("mujoco-wind")
    cfg = dataclasses.replace(cfg, simulate=dataclasses.replace(cfg.simulate, mc_rollouts=2))
    world = SimWorld.build(cfg, "t")
    said: list[str] = []
    first = lift(cfg, world, tmp_path, show_progress=False, log=said.append)
    assert lift(cfg, world, tmp_path, show_progress=False, log=said.append).fingerprint == first.fingerprint
    assert sum("lifted model:" in m for m in said) == 1  # read back, not recomputed
    shipped = resources.mjcf_asset("point_robot.xml").read_text(encoding="utf-8")
    changed = tmp_path / "point_robot.xml"
    changed.write_text(shipped.replace('damping="5"', 'damping="6"'), encoding="utf-8")
    monkeypatch.setattr(resources, "mjcf_asset", lambda name: changed)
    again = lift(cfg, world, tmp_path, show_progress=False, log=said.append)
    assert again.fingerprint != first.fingerprint and sum("lifted model:" in m for m in said) == 2


@pytest.mark.parametrize("damage", ["first-lines", "cut-mid-line", "one-value-edited", "cut-with-old-metadata"])
def test_a_dataset_changed_since_it_was_written_is_kept_aside_and_computed_again(tmp_path, damage):
    """Resume trusted dataset.csv beside a matching fingerprint: a file cut to its first lines was bounded from
    those lines (and every trial recomputed on the other bounds), one cut mid-line stopped with 'line 45 has 2 fields'.
    The stage now checks the file against dataset.json (its record count and sha256; a dataset.json from before
    the hash, its count), says so in one line, keeps the file in superseded/ and writes the demonstrator's again."""
    import json

    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.runfolder import SUPERSEDED
    from causalnav.experiments.sim_stages import SimWorld, bound, collect, lift

    cfg = load_run_config(tiny_config(tmp_path, "mujoco-wind"))
    world = SimWorld.build(cfg, "t")
    out = tmp_path / "out"
    out.mkdir()
    quiet = lambda _: None  # noqa: E731
    lifted = lift(cfg, world, out, show_progress=False, log=quiet)
    collect(cfg, world, lifted, out, name="t", show_progress=False, log=quiet)
    ds, meta_path = out / "dataset.csv", out / "dataset.json"
    original, meta = ds.read_bytes(), json.loads(meta_path.read_text())
    lines = original.splitlines(keepends=True)
    assert meta["records"] == len(lines) - 1 > 100
    if damage == "first-lines":
        damaged = b"".join(lines[:50])
    elif damage == "one-value-edited":
        damaged = b"".join([*lines[:10], lines[10].replace(b"-1.0", b"-2.0"), *lines[11:]])
        assert damaged != original and len(damaged.splitlines()) == len(lines)
    else:
        damaged = original[: len(b"".join(lines[:45])) + 3]  # within line 46
    if damage == "cut-with-old-metadata":
        meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "sha256"}))
    ds.write_bytes(damaged)
    said: list[str] = []
    demos = collect(cfg, world, lifted, out, name="t", show_progress=False, log=said.append)
    (notice,) = [m for m in said if "changed or damaged" in m]
    assert notice.startswith(f"{ds} was changed or damaged since it was written (") and "computed again" in notice
    if damage != "one-value-edited":
        assert f"records {meta['records']}" in notice
    (kept,) = (out / SUPERSEDED).iterdir()
    assert str(kept) in notice and (kept / "dataset.csv").read_bytes() == damaged  # nothing lost
    assert ds.read_bytes() == original and demos.collected is not None  # the demonstrator's own records again
    assert bound(cfg, world, lifted, demos, out)[2] == meta["records"]
    said.clear()
    collect(cfg, world, lifted, out, name="t", show_progress=False, log=said.append)  # now whole: read back, no word
    assert said == [] and len(list((out / SUPERSEDED).iterdir())) == 1


def test_the_wind_configs_support_comment_says_what_its_radius_is_for(tmp_path):
    """The comment above support_radius = 2 said no macro-step carries the robot further than one cell; a storm
    carries it two (a move down from a wind cell ends two rows down), which is why the radius is 2."""
    import dataclasses

    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.sim_stages import SimWorld, lift
    from causalnav.tabular.support import within_moves

    lines = (RUNS / "mujoco-wind.toml").read_text().splitlines()
    at = lines.index("support_radius = 2")
    above = []
    for ln in reversed(lines[:at]):
        if not ln.startswith("#"):
            break
        above.insert(0, ln)
    comment = " ".join(above)
    assert "further than one cell" not in comment and "further than two cells" in comment, comment
    # What the comment says, in the physics: some move from a wind cell ends two moves away, none further.
    cfg = load_run_config("mujoco-wind")
    cfg = dataclasses.replace(cfg, simulate=dataclasses.replace(cfg.simulate, mc_rollouts=20))
    world = SimWorld.build(cfg, "t")
    counts = lift(cfg, world, tmp_path, show_progress=False, log=lambda _: None).counts  # (U, S, A, S)
    arena = world.task.arena
    reached = counts.sum(axis=(0, 2)) > 0  # (S, S)
    one, two = within_moves(arena, 1).toarray(), within_moves(arena, 2).toarray()
    assert not (reached & ~two).any()
    farther = {arena.cell_of(s) for s, s2 in zip(*np.nonzero(reached & ~one))}
    assert farther and farther <= {tuple(w.cell) for w in cfg.mujoco.wind}


@pytest.mark.parametrize("command", [["run", "mujoco-wind"], ["reproduce", "paper-reward"]])
def test_a_ray_cluster_that_cannot_be_joined_is_refused_before_any_stage_or_folder(tmp_path, monkeypatch, capsys, command):
    """An address where something answers but no Ray cluster is (the reachability probe passes): the run made its folder,
    computed the lifted model and the dataset, and only then said 'cannot join the Ray cluster'. It now joins first."""
    import socket

    import causalnav.experiments.backends as backends
    import causalnav.experiments.simulate as simulate
    from causalnav.cli import main

    class NoCluster:
        @staticmethod
        def is_initialized():
            return False

        @staticmethod
        def init(**kwargs):
            raise ConnectionError(f"Failed to connect to Ray cluster at {kwargs['address']}")

    def no_stage_work(*args, **kwargs):
        raise AssertionError("a stage ran before the cluster was joined")

    monkeypatch.setattr(backends, "_import_ray", lambda: NoCluster)
    monkeypatch.setattr(simulate, "lift", no_stage_work)
    out = tmp_path / "run"
    with socket.socket() as listener:  # something that answers, as a wrong service at the address would
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        code = main([*command, "--backend", "ray", "--address", address, "--trials", "1", "--episodes", "2", "--rerun", "off",
                     "--no-progress", "--out", str(out)])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1, err
    assert f"--address {address}: cannot join the Ray cluster" in err[0]
    assert not out.exists()
