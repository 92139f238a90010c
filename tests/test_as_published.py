"""The two readings of the paper: the printed policy (paper-reward, paper-transition) and the printed numbers (*-as-published)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from causalnav.configio import to_dict
from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.config import load_run_config
from causalnav.tabular.demonstrator import check_rules_against_value_iteration, with_contexts_swapped
from causalnav.tabular.scenario import build_model

#: shipped config -> (its as-published reading, the cell where the demonstrator's contexts are swapped)
READINGS = {"paper-reward": ("paper-reward-as-published", (3, 4)), "paper-transition": ("paper-transition-as-published", (4, 2))}


def _tables_json(*configs: str) -> dict:
    argv = [sys.executable, "-m", "causalnav.cli", "tables", "--json"]
    for name in configs:
        argv += ["--config", name]
    return json.loads(subprocess.run(argv, capture_output=True, text=True, check=True).stdout)


def test_as_published_configs_match_every_printed_row():
    data = _tables_json("paper-reward-as-published", "paper-transition-as-published")
    rows = data["table1"] + data["table2"]
    assert len(data["table1"]) == 4 and len(data["table2"]) == 4
    assert [r for r in rows if not r["matches_paper"]] == []
    assert {r["scenario"] for r in data["table1"]} == {"paper-reward-as-published"}
    assert {r["scenario"] for r in data["table2"]} == {"paper-transition-as-published"}


def test_default_tables_show_both_readings_side_by_side():
    data = _tables_json()
    rows = data["table1"] + data["table2"]
    shipped = [r for r in rows if r["scenario"] in READINGS]
    published = [r for r in rows if r["scenario"] not in READINGS]
    assert len(shipped) == 8 and len(published) == 8
    # The printed policy reproduces 5 of the 8 rows; each other one is explained by the swap.
    assert sum(r["matches_paper"] for r in shipped) == 5
    assert all(r["matches_paper"] or r["explanation"] for r in shipped)
    assert all(r["matches_paper"] for r in published)
    # Every row says which reading it is, and the two readings say different things.
    readings = {r["scenario"]: r["reading"] for r in rows}
    assert all(readings.values()) and len(set(readings.values())) == 4


def test_text_output_labels_each_reading():
    out = subprocess.run([sys.executable, "-m", "causalnav.cli", "tables"], capture_output=True, text=True, check=True).stdout
    for shipped, (published, _) in READINGS.items():
        for name in (shipped, published):
            cfg = load_run_config(name)
            assert f"from {name} " in out and cfg.paper.reading in out


@pytest.mark.parametrize("shipped", sorted(READINGS))
def test_as_published_differs_only_by_the_swapped_demonstrator_and_the_map(shipped):
    published, cell = READINGS[shipped]
    base, alt = load_run_config(shipped), load_run_config(published)
    # The as-published rules are exactly the ones `causalnav tables` uses to explain the disagreeing rows.
    assert alt.demonstrator == with_contexts_swapped(base.demonstrator, cell)
    assert alt.scenario.name == published and alt.scenario.layout_note and alt.scenario.layout_note != base.scenario.layout_note

    def rest(cfg):
        """Everything but the demonstrator, the scenario's name, notes and map, and the reading's label."""
        d = to_dict(cfg)
        d.pop("demonstrator")
        d["scenario"] = {k: v for k, v in d["scenario"].items() if k not in ("name", "layout_note", "map")}
        d["paper"] = {k: v for k, v in d["paper"].items() if k != "reading"}
        return d

    assert rest(alt) == rest(base)
    # Only the reward reading changes the map (it drops the two wall cells).
    assert (alt.scenario.map == base.scenario.map) == (shipped == "paper-transition")
    # The swapped demonstrator is not the value-iteration one: its actions at `cell` disagree under both contexts.
    mismatches = check_rules_against_value_iteration(build_model(alt.scenario), alt.demonstrator)
    assert sorted(m.context for m in mismatches if tuple(m.state) == cell) == [0, 1]


def test_open_arena_needs_the_swap_for_the_naive_gap():
    """Fig. 4's gap: in the open arena the printed policy leaves the naive planner optimal; the swap does not."""
    published = load_run_config("paper-reward-as-published")
    assert "#" not in published.scenario.map
    printed = dataclasses.replace(published, demonstrator=load_run_config("paper-reward").demonstrator)
    for cfg, has_gap in ((published, True), (printed, False)):
        res = compute_bounds(cfg)
        s0 = res.scenario.start_state
        gap = res.optimum.V[s0] - res.naive_policy_return[s0]
        assert gap >= -1e-9  # no policy beats V*
        assert (gap > 0.5) == has_gap, (cfg.demonstrator, gap)


@pytest.mark.parametrize("name", ["paper-reward-as-published", "paper-transition-as-published"])
def test_as_published_value_bounds_contain_v_star(name):
    res = compute_bounds(load_run_config(name))
    s0 = res.scenario.start_state
    assert np.all(res.values.V_lo <= res.optimum.V + 1e-9) and np.all(res.optimum.V <= res.values.V_hi + 1e-9)
    assert res.naive.V[s0] > res.optimum.V[s0] and res.naive_policy_return[s0] < res.optimum.V[s0] - 0.5
