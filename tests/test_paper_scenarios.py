"""The paper's two scenarios: Tables 1 and 2 recomputed, the layouts checked against value iteration."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.config import load_run_config
from causalnav.experiments.paper_tables import build_tables
from causalnav.tabular.demonstrator import check_rules_against_value_iteration
from causalnav.tabular.scenario import build_model


@pytest.fixture(scope="module")
def tables():
    return build_tables([load_run_config("paper-reward"), load_run_config("paper-transition")])


def test_rows_agreeing_with_the_paper(tables):
    agree = {(tuple(r["state"]), r["action"], tuple(r.get("next_state") or ())) for r in tables["table1"] + tables["table2"] if r["matches_paper"]}
    assert ((0, 3), 1, ()) in agree and ((1, 4), 4, ()) in agree and ((4, 3), 1, ()) in agree
    assert ((0, 2), 1, (0, 3)) in agree and ((0, 2), 1, (0, 1)) in agree


def test_every_disagreement_is_explained_by_recomputation(tables):
    for row in tables["table1"] + tables["table2"]:
        assert row["matches_paper"] or row["explanation"], row
        # The interventional truth never disagrees: only the demonstrator-dependent columns can.
        assert abs(row["true"] - row["paper"]["true"]) <= 6e-3


def test_true_values_lie_inside_the_bounds(tables):
    for row in tables["table1"] + tables["table2"]:
        assert row["lower"] - 1e-12 <= row["true"] <= row["upper"] + 1e-12


@pytest.mark.parametrize("name", ["paper-reward", "paper-transition"])
def test_value_bounds_contain_v_star_and_naive_policy_is_worse(name):
    res = compute_bounds(load_run_config(name))
    s0 = res.scenario.start_state
    assert np.all(res.values.V_lo <= res.optimum.V + 1e-9) and np.all(res.optimum.V <= res.values.V_hi + 1e-9)
    assert np.all(res.values.Q_lo <= res.optimum.Q + 1e-9) and np.all(res.optimum.Q <= res.values.Q_hi + 1e-9)
    # The paper's Figs. 4 and 6: the naive model is over-optimistic and its policy is worse than V*.
    assert res.naive.V[s0] > res.optimum.V[s0]
    assert res.naive_policy_return[s0] < res.optimum.V[s0] - 0.5
    assert res.paper_values.V_lo[s0] <= res.values.V_lo[s0] and res.paper_values.V_hi[s0] >= res.values.V_hi[s0]


def test_layouts_reproduce_the_printed_policies_under_value_iteration():
    trans = load_run_config("paper-transition")
    assert check_rules_against_value_iteration(build_model(trans.scenario), trans.demonstrator) == []
    reward = load_run_config("paper-reward")
    mismatches = check_rules_against_value_iteration(build_model(reward.scenario), reward.demonstrator)
    # Only the printed 'up' at [1, 4] under u = 1, a bump into the border; it leaves P(a = 4 | [1, 4]) unchanged.
    assert [(m.state, m.context, m.configured) for m in mismatches] == [([1, 4], 1, 1)]
    # With no tolerance an action attaining the maximum still counts as optimal.
    assert check_rules_against_value_iteration(build_model(trans.scenario), trans.demonstrator, tol=0.0) == []


def test_lp_method_gives_the_same_tables(tables):
    configs = [load_run_config(n) for n in ("paper-reward", "paper-transition")]
    configs = [dataclasses.replace(c, bounds=dataclasses.replace(c.bounds, method="lp")) for c in configs]
    lp_tables = build_tables(configs)
    rows, lp_rows = tables["table1"] + tables["table2"], lp_tables["table1"] + lp_tables["table2"]
    assert len(rows) == len(lp_rows) > 0
    for a, b in zip(rows, lp_rows, strict=True):
        assert a["lower"] == pytest.approx(b["lower"], abs=1e-7) and a["upper"] == pytest.approx(b["upper"], abs=1e-7)


def test_tables_cli_prints_one_json_object(tables):
    argv = [sys.executable, "-m", "causalnav.cli", "tables", "--json", "--config", "paper-reward", "--config", "paper-transition"]
    data = json.loads(subprocess.run(argv, capture_output=True, text=True, check=True).stdout)
    assert len(data["table1"]) == 4 and len(data["table2"]) == 4
    # The printed numbers are the library's: the same as building the tables in process.
    assert data == json.loads(json.dumps(tables, default=float))
    for row in data["table1"] + data["table2"]:
        assert {"scenario", "reading", "state", "action", "true", "naive", "lower", "upper", "paper", "matches_paper"} <= set(row)
        assert set(row["paper"]) == {"true", "naive", "lower", "upper"}
    assert all("next_state" in r for r in data["table2"])


def test_tables_cli_with_the_lp_keeps_stdout_one_json_object(tables):
    """With ``--method lp`` HiGHS runs in the process: nothing it prints may reach stdout, where ``--json`` writes
    (the core does not redirect file descriptors; the solver is called with its output off)."""
    argv = [sys.executable, "-m", "causalnav.cli", "tables", "--json", "--method", "lp", "--config", "paper-reward",
            "--config", "paper-transition"]
    out = subprocess.run(argv, capture_output=True, text=True, check=True).stdout
    data = json.loads(out)  # raises on any banner before or after the object
    rows, lp_rows = tables["table1"] + tables["table2"], data["table1"] + data["table2"]
    assert len(rows) == len(lp_rows) == 8
    for a, b in zip(rows, lp_rows, strict=True):
        assert a["lower"] == pytest.approx(b["lower"], abs=1e-7) and a["upper"] == pytest.approx(b["upper"], abs=1e-7)


def test_two_configs_of_one_scenario_each_keep_their_rows(capsys):
    """`causalnav tables --config paper-reward --config paper-reward-floor`: both value lines and both Table 1
    blocks (before, the second config's values overwrote the first's, which share the scenario's name)."""
    from causalnav.cli import main

    assert main(["tables", "--config", "paper-reward", "--config", "paper-reward-floor", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["values"]) == ["paper-reward", "paper-reward-floor"]
    lo, hi = out["values"]["paper-reward"]["value_bounds"]
    lo_f, hi_f = out["values"]["paper-reward-floor"]["value_bounds"]
    assert lo < lo_f <= hi_f < hi  # the floor's interval lies strictly inside
    rows = {name: [r for r in out["table1"] if r["scenario"] == name] for name in out["values"]}
    assert len(rows["paper-reward"]) == len(rows["paper-reward-floor"]) == 4
