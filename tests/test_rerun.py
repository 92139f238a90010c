"""Rerun recordings read back with rerun's own reader: the entities, their timelines and which are static."""

from __future__ import annotations

import numpy as np
import rerun as rr  # a hard dependency: a broken install must fail, not skip


def read_entities(path) -> tuple[dict[str, set[str]], set[str], int]:
    """Entity path -> timelines seen, the static entities, and the number of blueprints in the file."""
    reader = rr.chunk.RrdReader(str(path))
    ents: dict[str, set[str]] = {}
    static: set[str] = set()
    for chunk in reader.stream():
        ents.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
        if chunk.is_static:
            static.add(chunk.entity_path)
    return ents, static, len(reader.blueprints())


def test_record_tabular_run_reads_back(tmp_path):
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.recording import record_tabular_run

    b = compute_bounds(load_run_config("paper-reward"))
    rng = np.random.default_rng(0)
    vals = {m: rng.normal(size=(3, 20)) for m in ("q", "cbc_q")}
    path = record_tabular_run(tmp_path / "reward.rrd", scenario=b.scenario, bounds=b, values=vals, policy_values=vals, v_star=1.0)
    assert path.is_file() and not list(tmp_path.glob(".*.tmp"))
    ents, static, n_blueprints = read_entities(path)
    assert {"/arena/walls", "/arena/goals/red", "/arena/goals/green", "/bounds/V_lo", "/bounds/V_hi"} <= static
    assert ents["/curves/q"] >= {"episode"} and ents["/curves/cbc_q"] >= {"episode"} and "/curves/V_star" in ents
    assert "/policy_value/q" in ents
    assert n_blueprints == 1


def test_import_recording_does_not_import_rerun_or_mujoco():
    import subprocess
    import sys

    code = "import sys, causalnav.experiments.recording; print('rerun' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False False"
