"""The command line through a subprocess, and imports that must stay light."""

from __future__ import annotations

import json
import subprocess
import sys


def _run(*args, check=True):
    return subprocess.run([sys.executable, "-m", "causalnav.cli", *args], capture_output=True, text=True, check=check)


def test_collect_then_bounds_round_trip(tmp_path):
    data = tmp_path / "demo.csv"
    _run("collect", "paper-transition", "--out", str(data), "--episodes", "200", "--mode", "independent", "--seed", "3")
    out = _run("bounds", "paper-transition", "--dataset", str(data), "--delta", "0.05", "--json")
    report = json.loads(out.stdout)
    # The truths, computed from the scenario itself: V*(s0) of the context-marginal MDP, P(. | [0, 2], do(up)).
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.model import learner_optimum
    from causalnav.tabular.scenario import build_model

    sc = build_model(load_run_config("paper-transition").scenario)
    v_star = learner_optimum(sc.model).V[sc.start_state]
    P_bar, _ = sc.model.marginal()
    lo, hi = report["value_bounds"]
    assert lo <= v_star <= hi
    pair = next(p for p in report["pairs"] if p["state"] == [0, 2] and p["action"] == 1)
    up = next(t for t in pair["transitions"] if t["next_state"] == [0, 3])
    truth = P_bar[sc.state((0, 2)), 0, sc.state((0, 3))]  # the report's action 1 (up) is index 0
    assert 0 < truth < 1 and up["bounds"][0] <= truth <= up["bounds"][1]


def test_bad_input_gives_a_one_line_error_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,action,next_x,next_y,reward\n0,0,9,0,1,-1\n")
    out = _run("bounds", "paper-reward", "--dataset", str(bad), check=False)
    assert out.returncode == 2
    assert "line 2: field 'action' is 9" in out.stderr and "Traceback" not in out.stderr
    out = _run("tables", "--config", "no-such-config", check=False)
    assert out.returncode == 2 and "shipped configs" in out.stderr


def test_version_is_the_installed_distributions():
    """``causalnav --version`` prints the version the package metadata (pyproject.toml) carries."""
    from importlib.metadata import version

    out = _run("--version")
    assert out.stdout.strip() == f"causalnav {version('causalnav')}"
