"""`causalnav datasize`: the finite-sample value interval holds V* and narrows with data; a behaviour floor that sampled
frequencies contradict leaves a row without bounds instead of ending the job; the CSV and the plot read back."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from causalnav.experiments.config import load_run_config


@pytest.mark.parametrize("config", ["paper-reward", "paper-reward-floor"])
def test_finite_sample_intervals_hold_v_star_and_narrow_with_data(config):
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.datasize import measure

    cfg = load_run_config(config)
    rows, exact = measure(cfg, [1_000, 30_000], repeats=2, delta=0.05, seed=0)
    b = compute_bounds(cfg)
    v_star = float(b.optimum.V[b.scenario.start_state])
    fs = [r for r in rows if r["kind"] == "finite-sample"]
    assert len(fs) == 4 and not any(r["floor_contradicted"] for r in fs)
    for r in fs:
        assert r["V_lo"] <= v_star <= r["V_hi"] and r["V_lo"] <= exact[0] and exact[1] <= r["V_hi"]
    width = {n: np.median([r["width"] for r in fs if r["n"] == n]) for n in (1_000, 30_000)}
    assert width[30_000] < 0.8 * width[1_000]
    plug = [r for r in rows if r["kind"] == "plug-in"]
    if cfg.bounds.behaviour_floor:
        assert any(r["floor_contradicted"] and np.isnan(r["width"]) for r in plug)  # sampled frequencies dip below 0.1
    else:
        assert not any(r["floor_contradicted"] for r in plug)


def test_the_command_writes_a_csv_that_reads_back_and_refuses_a_bad_floor_in_one_line(tmp_path, capsys):
    from causalnav.cli import main

    out = tmp_path / "ds"
    assert main(["datasize", "paper-reward", "--behaviour-floor", "0.1", "--sizes", "2000", "--repeats", "2", "--no-progress",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "the behaviour floor 0.1 was contradicted by" in printed
    with open(out / "datasize.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["kind"] for r in rows} == {"plug-in", "finite-sample"}
    for r in rows:
        contradicted = r["floor_contradicted"] == "1"
        assert (r["width"] == "") == contradicted
        if not contradicted:
            assert float(r["V_lo"]) <= float(r["V_hi"]) and float(r["width"]) == pytest.approx(float(r["V_hi"]) - float(r["V_lo"]), abs=1e-4)
    assert (out / "datasize.png").stat().st_size > 10_000
    assert main(["datasize", "paper-reward", "--behaviour-floor", "1/3", "--sizes", "100", "--out", str(tmp_path / "bad")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "--behaviour-floor must be a number" in err[0]
    assert not (tmp_path / "bad").exists()
    # A MuJoCo config has no tabular model to draw from (its [scenario] slips are for comparison only): one line, no folder.
    assert main(["datasize", "mujoco-wind", "--sizes", "100", "--out", str(tmp_path / "sim")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "--dataset" in err[0] and "mujoco-wind" in err[0]
    assert not (tmp_path / "sim").exists()


def test_a_users_own_dataset_is_measured_by_subsets_whose_whole_is_the_bounds_commands_answer(tmp_path, capsys):
    """`causalnav datasize CONFIG --dataset FILE`: random subsets of the file's records per size (reproducible under the
    seed, none larger than the file), and the whole file's row equal to what `causalnav bounds` reports for it."""
    import json

    from causalnav.cli import main
    from causalnav.tabular.dataset import write_dataset
    from causalnav.tabular.demonstrator import collect, demonstrator_policy
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("paper-reward")
    sc = build_model(cfg.scenario)
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=60, episode_length=100, rng=np.random.default_rng(5),
                   mode="independent")
    path = write_dataset(tmp_path / "mine.csv", recs, sc.arena)
    args = ["datasize", "paper-reward", "--dataset", str(path), "--sizes", "500", "2000", "--repeats", "2", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    a, b = ((tmp_path / d / "datasize.csv").read_text() for d in "ab")
    assert a == b  # the subsets are drawn from the seed
    with open(tmp_path / "a" / "datasize.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted({int(r["n"]) for r in rows}) == [500, 2000, len(recs)]
    assert len(rows) == 2 * 2 * 2 + 2 and all(r["coverage"] == "" for r in rows)  # no ground truth for a user's records
    whole = {r["kind"]: (float(r["V_lo"]), float(r["V_hi"])) for r in rows if int(r["n"]) == len(recs)}
    capsys.readouterr()
    for kind, delta in (("plug-in", "none"), ("finite-sample", "0.05")):
        assert main(["bounds", "paper-reward", "--dataset", str(path), "--delta", delta, "--json"]) == 0
        lo, hi = json.loads(capsys.readouterr().out)["value_bounds"]
        assert whole[kind] == pytest.approx((lo, hi), abs=1e-5)
    # The reference in every row is the whole file's plug-in interval.
    assert {(float(r["exact_V_lo"]), float(r["exact_V_hi"])) for r in rows} == {whole["plug-in"]}
    assert main(["datasize", "paper-reward", "--dataset", str(path), "--sizes", str(len(recs)), "--out", str(tmp_path / "c")]) == 2
    assert "every size is at least the dataset's" in capsys.readouterr().err and not (tmp_path / "c").exists()
    (tmp_path / "bad.csv").write_text("x,y,action,next_x,next_y,reward\n0,0,9,0,1,-1\n")
    assert main(["datasize", "paper-reward", "--dataset", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "g")]) == 2
    assert "field 'action' is 9" in capsys.readouterr().err and not (tmp_path / "g").exists()
    # Under a behaviour floor the plug-in frequencies can leave the whole file without bounds: then the reference is the
    # whole file's finite-sample interval, never a NaN line.
    assert main([*args, "--behaviour-floor", "0.1", "--out", str(tmp_path / "f")]) == 0
    with open(tmp_path / "f" / "datasize.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    whole = {r["kind"]: r for r in rows if int(r["n"]) == len(recs)}
    assert whole["plug-in"]["floor_contradicted"] == "1"  # seeded: this file's frequencies dip below 0.1 somewhere
    ref = whole["finite-sample"]
    assert ref["floor_contradicted"] == "0"
    assert {(r["exact_V_lo"], r["exact_V_hi"]) for r in rows} == {(ref["V_lo"], ref["V_hi"])}


def test_a_users_dataset_gets_the_bounds_commands_reading_flags_and_warnings(tmp_path, capsys):
    from causalnav.cli import main
    from causalnav.tabular.dataset import write_dataset
    from causalnav.tabular.demonstrator import collect, demonstrator_policy
    from causalnav.tabular.scenario import build_model

    cfg = load_run_config("paper-reward")
    sc = build_model(cfg.scenario)
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=30, episode_length=100, rng=np.random.default_rng(6),
                   mode="independent")
    swapped = type(recs)(state=recs.state, action=np.array([2, 3, 0, 1])[recs.action], next_state=recs.next_state,
                         reward=recs.reward, episode=recs.episode)
    lines = write_dataset(tmp_path / "plain.csv", swapped, sc.arena).read_text().splitlines()
    (tmp_path / "log.csv").write_text("\n".join([f"stamp,{lines[0]}", *(f"{k},{row}" for k, row in enumerate(lines[1:]))]) + "\n")
    assert main(["datasize", "paper-reward", "--dataset", str(tmp_path / "log.csv"), "--ignore-columns", "stamp", "--sizes", "500",
                 "--repeats", "1", "--no-progress", "--out", str(tmp_path / "d")]) == 0
    assert "causalnav datasize: warning: the action labels do not fit the moves" in capsys.readouterr().err
    assert main(["datasize", "paper-reward", "--ignore-columns", "stamp", "--sizes", "500", "--out", str(tmp_path / "e")]) == 2
    assert "add --dataset FILE" in capsys.readouterr().err and not (tmp_path / "e").exists()
    # A size the file cannot give a subset of is left out with a note, not silently.
    assert main(["datasize", "paper-reward", "--dataset", str(tmp_path / "log.csv"), "--ignore-columns", "stamp", "--sizes", "500",
                 "50000", "--repeats", "1", "--no-progress", "--out", str(tmp_path / "f")]) == 0
    assert "size(s) 50000 are not below the dataset's 3000 records and are left out" in capsys.readouterr().err
    # datasize always draws the plug-in curve: --delta none is refused with the reason, in one line, and makes no folder.
    assert main(["datasize", "paper-reward", "--delta", "none", "--out", str(tmp_path / "g")]) == 2
    assert "datasize always draws the plug-in curve" in capsys.readouterr().err and not (tmp_path / "g").exists()
    assert main(["datasize", "paper-reward", "--delta", "2", "--out", str(tmp_path / "g")]) == 2
    assert "must lie strictly between 0 and 1" in capsys.readouterr().err
