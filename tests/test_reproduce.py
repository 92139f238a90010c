"""``causalnav reproduce``: every output file, resume, independence from --workers, config errors, scoring."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests_support import assert_readable_plot

from causalnav.configio import ConfigError
from causalnav.experiments.config import load_run_config, scenario_key
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import episodes_to_band, quantile_or_none, score_method
from causalnav.experiments.trials import MEASURE as _MEASURE
from causalnav.experiments.trials import load_finished, run_trials
from causalnav.resources import shipped_configs
from causalnav.tabular.model import learner_optimum
from causalnav.tabular.scenario import build_model

METHODS = ("q", "cbc_q", "ucb_q", "cb_ucb_q")


def _cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "causalnav.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_smoke_run_writes_every_file_and_resumes(tmp_path):
    out = tmp_path / "run"
    proc = _cli("reproduce", "--trials", "2", "--episodes", "25", "--workers", "2", "--out", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"scenarios"} and set(summary["scenarios"]) == {"reward", "transition"}
    for S in summary["scenarios"].values():
        assert set(S) == {"start_state", "V_star", "naive_value", "naive_policy_return", "value_bounds", "band", "trials",
                          "episodes", "methods", "comparisons", "hyper_setting", "hyper", "with_baseline_hyper", "contradicted_bounds",
                          "max_min_policy_return"}
        assert S["contradicted_bounds"] == {}  # valid bounds: no learner's data contradict them
        assert S["start_state"] == [2, 0] and S["band"] == 0.1 and S["trials"] == 2 and S["episodes"] == 25
        lo, hi = S["value_bounds"]
        assert lo <= S["V_star"] <= hi
        assert lo - 1e-9 <= S["max_min_policy_return"] <= S["V_star"] + 1e-9  # the robust-MDP guarantee
        assert S["naive_policy_return"] < S["V_star"]
        assert set(S["methods"]) == set(METHODS)
        for M in S["methods"].values():
            assert set(M) == {"episodes_to_band", "final_abs_error", "final_policy_value", "mean_curve_episodes_to_band",
                              "regret", "episodes_to_optimal_policy", "final_policy_optimal", "final_policy_optimal_ci95",
                              "greedy_regret_anatomy"}
            assert set(M["episodes_to_band"]) == {"median", "q25", "q75"}
            assert M["final_policy_value"] <= S["V_star"] + 1e-9  # no context-blind policy beats V* (per-step / exact case)
    for fig in ("fig4-reward-q-vs-cbc_q", "fig5-reward-ucb_q-vs-cb_ucb_q", "fig6-transition-q-vs-cbc_q",
                "fig7-transition-ucb_q-vs-cb_ucb_q", "regret-ratios-reward", "regret-ratios-transition"):
        assert_readable_plot(out / f"{fig}.png")
    with (out / "curves.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 4 * 25
    assert {"v_hat_mean", "abs_error_mean", "policy_value_mean", "greedy_regret_cum_mean", "online_regret_cum_mean",
            "policy_optimal_fraction"} <= set(rows[0])
    # The numbers, not only the keys: each scenario's V* from its model, and each method's scores and mean
    # curve recomputed from its trial files.
    for key, S in summary["scenarios"].items():
        sc = build_model(load_run_config(f"paper-{key}").scenario)
        assert S["V_star"] == pytest.approx(learner_optimum(sc.model).V[sc.start_state], abs=1e-9)
        for m, M in S["methods"].items():
            files = sorted((out / "trials" / key / m).glob("trial-*.npz"))
            assert len(files) == 2
            vals = np.stack([np.load(f)["values"] for f in files])
            pols = np.stack([np.load(f)["policy_values"] for f in files])
            rets = np.stack([np.load(f)["returns"] for f in files])
            assert M == json.loads(json.dumps(score_method(vals, pols, S["V_star"], S["band"], returns=rets)))
            curve = [float(r["v_hat_mean"]) for r in rows if r["scenario"] == key and r["method"] == m]
            np.testing.assert_allclose(curve, vals.mean(0), rtol=1e-5, atol=1e-9)
    diag = json.loads((out / "diagnostics.json").read_text())
    assert set(diag["scenarios"]) == {"reward", "transition"}
    assert {"episodes_to_band", "final_abs_error", "final_policy_value", "mean_curve_episodes_to_band",
            "regret"} <= set(diag["scenarios"]["reward"]["q_from_q_star"])
    tables = json.loads((out / "tables.json").read_text())
    assert tables["table1"] and tables["table2"]
    for key in ("reward", "transition"):
        cfg = json.loads((out / f"config-{key}.json").read_text())
        assert cfg["learning"]["trials"] == 2 and cfg["learning"]["episodes"] == 25
    trial_files = sorted((out / "trials").rglob("trial-*.npz"))
    reruns = sum(len(load_run_config(c).learning.rerun_with_baseline_values()) for c in ("paper-reward", "paper-transition"))
    # Four learners, the noise-floor diagnostic, and the causal learners rerun with their baseline's values.
    assert len(trial_files) == 2 * (2 * 5 + reruns)
    stamps = {p: p.stat().st_mtime_ns for p in trial_files}

    again = _cli("reproduce", "--trials", "2", "--episodes", "25", "--workers", "1", "--out", str(out), "--no-progress")
    assert again.returncode == 0, again.stderr
    assert {p: p.stat().st_mtime_ns for p in trial_files} == stamps  # finished trials are skipped
    assert json.loads((out / "summary.json").read_text()) == summary


def test_results_do_not_depend_on_workers():
    (run,) = prepare(["paper-transition"], trials=2, episodes=40, seed=None)
    specs = make_specs(run, METHODS, trials=2, purpose=_MEASURE, out=None)
    serial = run_trials(specs, workers=1, desc="", show_progress=False)
    parallel = run_trials(specs, workers=2, desc="", show_progress=False)
    assert len(serial) == len(parallel) == len(specs) > 0
    for a, b in zip(serial, parallel, strict=True):
        for k in ("values", "policy_values", "lengths"):
            np.testing.assert_array_equal(a[k], b[k])
    # Trials are independent streams: no two trials of a method share a curve.
    assert not np.array_equal(serial[0]["values"], serial[1]["values"])


def test_a_stale_trial_is_recomputed(tmp_path):
    (run,) = prepare(["paper-reward"], trials=1, episodes=10, seed=None)
    (spec,) = make_specs(run, ["q"], trials=1, purpose=_MEASURE, out=tmp_path)
    run_trials([spec], workers=1, desc="", show_progress=False)
    assert load_finished(spec.path, spec.fingerprint()) is not None
    (other,) = prepare(["paper-reward"], trials=1, episodes=10, seed=99)
    (spec2,) = make_specs(other, ["q"], trials=1, purpose=_MEASURE, out=tmp_path)
    assert spec2.path == spec.path and spec2.fingerprint() != spec.fingerprint()
    assert load_finished(spec2.path, spec2.fingerprint()) is None


def _config_with(tmp_path: Path, old: str, new: str) -> Path:
    text = (shipped_configs() / "paper-reward.toml").read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old,new,named",
    [
        ("band = 0.1", "bandwidth = 0.1", "bandwidth"),
        ("lr_exponent = ", "learning_rate = ", "learning_rate"),
        ("[learning.ucb]\n", "[learning.ucb]\nbonus = 1.0\n", "bonus"),
    ],
)
def test_a_bad_learning_key_names_the_key(tmp_path, old, new, named):
    path = _config_with(tmp_path, old, new)
    with pytest.raises(ConfigError, match=named):
        load_run_config(path)


def test_a_bad_learning_value_and_the_cli_error(tmp_path):
    text = (shipped_configs() / "paper-reward.toml").read_text()
    path = tmp_path / "bad-value.toml"
    path.write_text(text[: text.index("[learning]")] + "[learning]\n[learning.q]\nepsilon = 2.0\n")
    with pytest.raises(ConfigError, match=r"learning\.q.*epsilon"):
        load_run_config(path)
    bad_key = _config_with(tmp_path, "band = 0.1", "bandwidth = 0.1")
    proc = _cli("reproduce", "--config", str(bad_key), "--trials", "1", "--episodes", "2", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert "bandwidth" in proc.stderr and "Traceback" not in proc.stderr


def test_episodes_to_band_definition():
    v_star, band = 0.0, 0.1
    assert episodes_to_band(np.array([0.0, 0.0]), v_star, band) == 1
    assert episodes_to_band(np.array([1.0, 0.05, 0.5, 0.05, 0.0]), v_star, band) == 4
    assert episodes_to_band(np.array([0.0, 0.0, 0.2]), v_star, band) is None


def test_quantiles_treat_never_as_larger_than_everything():
    assert quantile_or_none([1, 3, 5], 0.5) == 3
    assert quantile_or_none([1, 2, 3, 4], 0.5) == 2.5
    assert quantile_or_none([1, None, None], 0.5) is None
    assert quantile_or_none([1, 2, None], 0.25) == 1.5
    assert quantile_or_none([1, 2, 3, None], 0.5) == 2.5


def test_scenario_keys():
    assert scenario_key("paper-reward") == "reward"
    assert scenario_key("runs/paper-transition-episodic.toml") == "transition-episodic"
    assert scenario_key("my-arena") == "my-arena"


def test_tune_screens_every_learner_on_its_familys_grid(tmp_path):
    from causalnav.experiments.reproduce import tune

    text = (shipped_configs() / "paper-transition.toml").read_text()
    grid = ("[learning.grid]\nq_epsilon = [0.1, 0.3]\nq_lr_exponent = [0.8]\nucb_bonus_scale = [0.001]\n"
            "ucb_horizon = [5.0]\ntrials = 2\n")
    path = tmp_path / "paper-transition.toml"
    path.write_text(text[: text.index("[learning.grid]")] + grid)
    report = tune([str(path)], out=tmp_path, episodes=20, seed=None, workers=1, show_progress=False, log=lambda _: None)
    saved = json.loads((tmp_path / "tuning.json").read_text())
    assert saved == json.loads(json.dumps(report))
    R = saved["transition"]["methods"]
    assert set(R) == set(METHODS)  # the causal learners are tuned too, not given the baseline's values
    for m in ("q", "cbc_q"):
        # Same grid, same budget: the epsilon axis may have been extended past an edge winner, never shrunk.
        assert {0.1, 0.3} <= set(R[m]["axes"]["epsilon"]) and R[m]["axes"]["lr_exponent"] == [0.8]
        assert R[m]["winner"] == R[m]["points"][0]["hyper"]  # points are sorted best first
    assert R["q"]["axes"] == R["cbc_q"]["axes"] or R["q"]["extensions"] != R["cbc_q"]["extensions"]
    for m in ("ucb_q", "cb_ucb_q"):
        assert len(R[m]["points"]) == 1 and not R[m]["winner_on_edge"]  # a one-point grid has no edge


def test_a_mujoco_config_reproduces_on_the_simulators_stand_in_not_on_its_comparison_slips(tmp_path):
    # A MuJoCo config keeps the paper's slips in [scenario] for comparison only; `reproduce` (and the benchmarks built
    # on its `prepare`) must learn in the world of `causalnav run --tune`: the Monte Carlo lifted model, bounded from
    # the simulator's data, with run's episode limit.
    from causalnav.experiments.sim_stages import SimWorld, bound, collect, lift

    path = tmp_path / "tiny-wind.toml"
    path.write_text('extends = "mujoco-wind"\n[simulate]\nmc_rollouts = 6\n[bounds]\nepisodes = 40\n'
                    '[learning]\nmax_steps = 80\n[mujoco]\nmax_steps = 30\n')
    (run,) = prepare([str(path)], trials=1, episodes=2, seed=None)
    cfg = load_run_config(path)
    world = SimWorld.build(cfg, "tiny-wind")
    quiet = lambda _: None  # noqa: E731
    lifted = lift(cfg, world, tmp_path / "run", show_progress=False, log=quiet)
    demos = collect(cfg, world, lifted, tmp_path / "run", name="tiny-wind", show_progress=False, log=quiet)
    bres, _, _ = bound(cfg, world, lifted, demos, tmp_path / "run")
    np.testing.assert_array_equal(run.bounds.scenario.model.P, lifted.scenario.model.P)
    np.testing.assert_array_equal(run.bounds.values.Q_hi, bres.values.Q_hi)
    assert not np.array_equal(run.bounds.scenario.model.P, build_model(cfg.scenario).model.P)  # not the comparison slips
    assert run.learning.max_steps == 30
