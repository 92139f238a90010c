"""``causalnav sweep``: dotted keys, validation that names the key, the tidy table, resume, statistics."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests_support import TINY, assert_readable_plot

from causalnav.configio import ConfigError
from causalnav.experiments.backends import Backend
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import TRIAL_METRICS, score_method, trial_metrics
from causalnav.experiments.sweep import load_sweep, mean_interval, paired_advantage, parse_path, set_path, sweep
from causalnav.experiments.trials import MEASURE, run_trials


def tiny_sweep(folder: Path, text: str = TINY) -> Path:
    path = folder / "tiny.toml"
    path.write_text(text)
    return path


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "causalnav", *args], capture_output=True, text=True, timeout=timeout)


def test_dotted_paths_reach_tables_and_arrays_of_tables():
    assert parse_path("mujoco.wind[0].storm_force") == ["mujoco", "wind", 0, "storm_force"]
    assert parse_path("seed") == ["seed"]
    data = {"mujoco": {"wind": [{"storm_force": [15.0, 17.5]}, {"storm_force": [1.0, 2.0]}]}}
    set_path(data, "mujoco.wind[1].storm_force", [5.0, 6.0])
    set_path(data, "bounds.behaviour_floor", 0.05)  # a missing table is created
    assert data["mujoco"]["wind"][1]["storm_force"] == [5.0, 6.0] and data["mujoco"]["wind"][0]["storm_force"] == [15.0, 17.5]
    assert data["bounds"] == {"behaviour_floor": 0.05}
    with pytest.raises(ValueError, match=r"mujoco\.wind has 2 entries"):
        set_path(data, "mujoco.wind[2].storm_force", 1.0)
    for bad in ("a..b", "a[x]", "1a", "a.b[0]c"):
        with pytest.raises(ValueError, match="not a dotted config key"):
            parse_path(bad)


def test_every_point_is_a_validated_config(tmp_path):
    sw = load_sweep(tiny_sweep(tmp_path))
    assert len(sw.points) == 4 and sw.n_trials() == 4 * 2 * 2
    by = {(p.params["scenario.gamma"], p.params["wind"]): p.config for p in sw.points}
    assert by[(0.95, 1.0)].scenario.gamma == 0.95
    assert by[(0.9, 0.5)].scenario.slips[0].success_probability == (0.85, 0.525)
    assert by[(0.9, 0.5)].scenario.slips[1].success_probability == (0.7, 0.9)
    for cfg in by.values():
        assert cfg.learning.methods == ("q", "cbc_q") and cfg.learning.trials == 2 and cfg.learning.episodes == 30
        assert cfg.bounds.data == "sampled" and cfg.bounds.episodes == 20
    assert len({p.id for p in sw.points}) == 4


@pytest.mark.parametrize("old,new,named", [
    ('"scenario.gamma" = [0.9, 0.95]', '"scenario.gamma" = [0.9, 1.5]', "gamma"),
    ('"scenario.gamma" = [0.9, 0.95]', '"scenario.gama" = [0.9]', "gama"),
    ('"bounds.episodes" = 20', '"bounds.episodes" = "many"', "bounds.episodes"),
    ('"scenario.slips[0].success_probability"', '"scenario.slips[5].success_probability"', r"scenario\.slips has 2 entries"),
    ('"bounds.data" = "sampled"', '"bounds.data" = "exact"', "bounds.episodes is set but bounds.data = 'exact'"),
    ('methods = ["q", "cbc_q"]', 'methods = ["q", "sarsa"]', "sarsa"),
    ('values = [0.5, 1.0]', 'values = [0.5]', r"linked\[0\] \(wind\)\.keys"),
    ('"scenario.gamma" = [0.9, 0.95]', '"scenario.gamma" = []', "non-empty list"),
    ('"learning.episodes" = 30', '"learning.episodes" = 30\n"scenario.gamma" = 0.9', "set by set and by axis"),
    ('trials = 2', 'trails = 2', "trails"),
    ('"learning.episodes" = 30', '"learning.episodes" = 30\n"learning.trials" = 3', "'learning.trials' is set by set and by the sweep's own 'trials'"),
    ('"scenario.gamma" = [0.9, 0.95]', '"scenario.gamma" = [0.9, 0.95]\n"learning.methods" = [["q"], ["cbc_q"]]',
     r"'learning.methods' is set by axis 'learning.methods' and by the sweep's own 'methods', which wins"),
])
def test_a_bad_sweep_names_the_key(tmp_path, old, new, named):
    assert old in TINY
    with pytest.raises(ConfigError, match=named):
        load_sweep(tiny_sweep(tmp_path, TINY.replace(old, new, 1)))


def test_a_bad_sweep_is_one_line_on_the_command_line_and_makes_no_folder(tmp_path):
    path = tiny_sweep(tmp_path, TINY.replace('[0.9, 0.95]', '[0.9, 1.5]'))
    proc = _cli("sweep", str(path), "--out", str(tmp_path / "o"), "--no-progress")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "gamma" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_tiny_sweep_writes_the_table_and_plots_and_resumes(tmp_path):
    import pyarrow.parquet as pq

    path, out = tiny_sweep(tmp_path), tmp_path / "run"
    proc = _cli("sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 16
    for col in ("config", "point", "scenario.gamma", "wind", "scenario.slips[0].success_probability", "seed", "method", "trial",
                *TRIAL_METRICS, "V_star", "value_lo", "value_hi", "records"):
        assert col in rows[0], col
    assert {(r["scenario.gamma"], r["wind"], r["method"], r["trial"]) for r in rows} == {
        (g, w, m, t) for g in ("0.9", "0.95") for w in ("0.5", "1.0") for m in ("q", "cbc_q") for t in ("0", "1")}
    for r in rows:  # the bounds of each point contain its V*
        assert float(r["value_lo"]) - 1e-9 <= float(r["V_star"]) <= float(r["value_hi"]) + 1e-9
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [t["final_abs_error"] for t in table] == [float(r["final_abs_error"]) for r in rows]  # the two files agree
    assert [t["episodes_to_band"] for t in table] == [None if r["episodes_to_band"] == "" else int(r["episodes_to_band"]) for r in rows]
    for png in ("sweep-metrics.png", "sweep-advantage-q-vs-cbc_q.png"):
        assert_readable_plot(out / png)
    assert len(json.loads((out / "sweep.json").read_text())["points"]) == 4

    trial_files = sorted((out / "trials").rglob("trial-*.npz"))
    point_files = sorted((out / "points").rglob("point.npz"))
    assert len(trial_files) == 16 and len(point_files) == 4
    stamps = {p: p.stat().st_mtime_ns for p in trial_files + point_files}
    csv_before = (out / "results.csv").read_text()
    again = _cli("sweep", str(path), "--out", str(out), "--workers", "1", "--no-progress")
    assert again.returncode == 0, again.stderr
    assert {p: p.stat().st_mtime_ns for p in trial_files + point_files} == stamps  # nothing recomputed
    assert (out / "results.csv").read_text() == csv_before


def test_a_point_equal_to_its_base_config_repeats_reproduce_exactly(tmp_path):
    # Seeds follow the trial runner, not the sweep: the point at the base config's own values
    # gives reproduce's trials number for number.
    text = ('configs = ["paper-transition"]\nmethods = ["q", "cbc_q"]\ntrials = 2\n'
            '[set]\n"learning.episodes" = 25\n[grid]\n"scenario.gamma" = [0.9, 0.8]\n')
    res = sweep(tiny_sweep(tmp_path, text), out=tmp_path / "o", backend=Backend("local", workers=1), show_progress=False, log=lambda m: None)
    (run,) = prepare(["paper-transition"], trials=2, episodes=25, seed=None)
    specs = make_specs(run, ["q", "cbc_q"], trials=2, purpose=MEASURE, out=None)
    v_star = float(run.bounds.optimum.V[run.bounds.scenario.start_state])
    expected = [trial_metrics(r, v_star=v_star, band=0.1) for r in run_trials(specs, workers=1, desc="", show_progress=False)]
    got = [{k: row[k] for k in TRIAL_METRICS} for row in res["rows"] if row["scenario.gamma"] == 0.9]
    assert got == expected


def test_trial_metrics_average_to_score_method():
    rng = np.random.default_rng(3)
    values, pols = rng.normal(size=(5, 40)), rng.normal(size=(5, 40))
    per = [trial_metrics({"values": v, "policy_values": p}, v_star=0.2, band=0.5) for v, p in zip(values, pols)]
    agg = score_method(values, pols, 0.2, 0.5)
    assert np.isclose(np.mean([m["final_abs_error"] for m in per]), agg["final_abs_error"])
    assert np.isclose(np.mean([m["final_policy_value"] for m in per]), agg["final_policy_value"])


def test_the_95_percent_interval_covers_the_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(2000):
        _, lo, hi = mean_interval(rng.normal(1.0, 2.0, size=8))
        hits += lo <= 1.0 <= hi
    assert 0.93 <= hits / 2000 <= 0.97


def test_paired_advantage_pairs_trials_and_signs_by_what_is_better():
    rows = [{"point": "p", "trial": 0, "method": "q", "episodes": 100, "episodes_to_band": 50, "final_policy_value": 1.0},
             {"point": "p", "trial": 1, "method": "q", "episodes": 100, "episodes_to_band": None, "final_policy_value": 2.0},
             {"point": "p", "trial": 0, "method": "cbc_q", "episodes": 100, "episodes_to_band": 20, "final_policy_value": 1.5},
             {"point": "p", "trial": 1, "method": "cbc_q", "episodes": 100, "episodes_to_band": 40, "final_policy_value": 1.0}]
    etb = paired_advantage(rows, "q", "cbc_q", "episodes_to_band")
    assert [r["advantage"] for r in etb] == [30.0, 60.0]  # 'never' counts as the budget of 100
    pv = paired_advantage(rows, "q", "cbc_q", "final_policy_value")
    assert [r["advantage"] for r in pv] == [0.5, -1.0]  # higher is better: causal minus baseline


# Its weakest point is a storm the servo holds (a calm corridor), on purpose: the config warns of it.
@pytest.mark.filterwarnings("ignore:mujoco.wind at:causalnav.errors.InputWarning")
def test_a_mujoco_sweep_over_the_storm_force(tmp_path):
    # Storm gusts under the servo's 10 N limit no longer blow the robot back: the corridor
    # at [0, 2] becomes calm, so V* rises; each point's bounds contain its own V*.
    text = ('configs = ["mujoco-wind"]\nmethods = ["q", "cbc_q"]\ntrials = 1\n[set]\n"simulate.mc_rollouts" = 4\n'
            '"simulate.rerun_episodes" = 0\n"bounds.episodes" = 20\n"learning.episodes" = 3\n'
            '[grid]\n"mujoco.wind[0].storm_force" = [[15.0, 17.5], [5.0, 7.5]]\n')
    res = sweep(tiny_sweep(tmp_path, text), out=tmp_path / "o", backend=Backend("local", workers=2), show_progress=False,
                log=lambda m: None)
    by = {r["mujoco.wind[0].storm_force"]: r for r in res["rows"] if r["method"] == "q"}
    strong, weak = by["[15.0, 17.5]"], by["[5.0, 7.5]"]
    assert weak["V_star"] > strong["V_star"] + 0.5
    for r in res["rows"]:
        assert r["value_lo"] - 1e-9 <= r["V_star"] <= r["value_hi"] + 1e-9
        assert r["records"] > 0


def test_a_floor_the_data_contradict_names_the_point_and_keeps_the_finished_ones(tmp_path):
    # Plug-in frequencies from 20 episodes dip below a true floor of 0.1: that point cannot have bounds, and the
    # message must say which of the grid's points it is (the floor's own message names the cell and action).
    path = tiny_sweep(tmp_path, """configs = ["paper-reward"]
methods = ["q", "cbc_q"]
trials = 1
[set]
"bounds.data" = "sampled"
"bounds.episodes" = 20
"learning.episodes" = 5
[grid]
"bounds.behaviour_floor" = [0.0, 0.1]
""")
    out = tmp_path / "o"
    proc = _cli("sweep", str(path), "--out", str(out), "--workers", "1", "--no-progress")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert "point paper-reward at bounds.behaviour_floor = 0.1:" in line and "contradicts" in line and "bounds.delta" in line
    assert len(list((out / "points").rglob("point.npz"))) == 1  # the floor-0 point, computed first, is kept
