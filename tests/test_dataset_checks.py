"""The plausibility checks of a user's dataset: faults that load cleanly (swapped action labels, another reward
convention, data from another arena, trajectories under one context per episode) are found and said, and the
shipped demonstrators' own data raise none of them."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from causalnav.cli import main
from causalnav.experiments.config import load_run_config
from causalnav.tabular.dataset import DatasetError, validate_records, write_dataset
from causalnav.tabular.dataset_checks import action_direction_mismatches, is_trajectory_data, model_mismatches
from causalnav.tabular.demonstrator import collect_with_contexts, demonstrator_policy
from causalnav.tabular.model import learner_optimum
from causalnav.tabular.scenario import build_model


def _data(name: str, mode: str = "independent", episodes: int = 400, seed: int = 0):
    cfg = load_run_config(name)
    sc = build_model(cfg.scenario)
    recs, ctx = collect_with_contexts(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=episodes, episode_length=50,
                                      rng=np.random.default_rng(seed), mode=mode)
    return sc, recs


@pytest.mark.parametrize("name", ["paper-reward", "paper-transition", "paper-goal-slips", "mujoco-wind", "mujoco-lighting"])
@pytest.mark.parametrize("mode", ["independent", "trajectories"])
def test_the_shipped_demonstrators_data_raise_no_check(name, mode):
    sc, recs = _data(name, mode)
    m = sc.model
    assert action_direction_mismatches(recs, sc.arena) == []
    mm = model_mismatches(recs, m)
    assert mm.impossible_moves == 0 and mm.unpaid_rewards == 0
    assert is_trajectory_data(recs) == (mode == "trajectories")
    # Without an episode column (episode -1 throughout) the records' chaining still tells.
    unlabelled = dataclasses.replace(recs, episode=np.full(len(recs), -1))
    assert is_trajectory_data(unlabelled, sc.model.absorbing) == (mode == "trajectories")


def test_swapped_action_labels_are_found_with_the_direction_they_took():
    sc, recs = _data("paper-transition")  # slips at [0, 2] and [4, 2] send most 'up' records there down: only the aggregate tells
    opposite = np.array([2, 3, 0, 1])
    swapped = dataclasses.replace(recs, action=opposite[recs.action])
    found = action_direction_mismatches(swapped, sc.arena)
    assert [(d.action, d.likely) for d in found] == [(1, 3), (2, 4), (3, 1), (4, 2)]
    assert all(d.own_share < 0.1 < 0.9 < d.likely_share and d.moved >= 20 for d in found)
    # Labels off by one (a rotation) are found too; an action with too few moving records is not judged.
    rotated = dataclasses.replace(recs, action=(recs.action + 1) % 4)
    assert {d.action for d in action_direction_mismatches(rotated, sc.arena)} == {1, 2, 3, 4}
    assert action_direction_mismatches(swapped, sc.arena, min_moving=10**9) == []


def test_another_reward_convention_and_another_arena_are_counted():
    sc, recs = _data("paper-reward")
    m = sc.model
    step = recs.reward == -1.0
    zero_per_step = dataclasses.replace(recs, reward=np.where(step, 0.0, recs.reward))
    mm = model_mismatches(zero_per_step, m)
    assert mm.impossible_moves == 0 and mm.unpaid_rewards == int(step.sum()) > 0
    assert mm.paid_there == (-1.0,) and zero_per_step.reward[mm.first_unpaid] == 0.0
    # The transition scenario's slips never happen in the reward scenario's model.
    sc_t, recs_t = _data("paper-transition")
    mm_t = model_mismatches(recs_t, m)
    i = mm_t.first_impossible
    assert mm_t.impossible_moves > 0 and (m.P[:, recs_t.state[i], recs_t.action[i], recs_t.next_state[i]] == 0).all()


def test_a_large_arenas_successor_list_model_is_checked_the_same_way():
    sc, recs = _data("maze-100", episodes=20)
    assert not hasattr(sc.model, "P")  # successor lists (over 2,000 free cells)
    assert model_mismatches(recs, sc.model).unpaid_rewards == 0 == model_mismatches(recs, sc.model).impossible_moves
    step = recs.reward == -1.0
    zero = dataclasses.replace(recs, reward=np.where(step, 0.0, recs.reward))
    mm = model_mismatches(zero, sc.model)
    assert mm.unpaid_rewards == int(step.sum()) > 0 and mm.paid_there == (-1.0,)
    # A jump to a cell that is no successor of the pair.
    far = dataclasses.replace(recs, next_state=(recs.next_state + 37) % sc.model.n_states)
    assert model_mismatches(far, sc.model).impossible_moves > 0.9 * len(recs)


def _bounds_json(capsys, *argv):
    assert main(["bounds", *argv, "--json"]) == 0
    got = capsys.readouterr()
    return json.loads(got.out), got.err


def test_trajectories_under_one_context_per_episode_are_warned_of_and_the_bounds_do_miss_the_truth(tmp_path, capsys):
    sc, recs = _data("paper-transition-episodic", "trajectories", episodes=4000, seed=1)
    path = write_dataset(tmp_path / "epi.csv", recs, sc.arena)
    report, err = _bounds_json(capsys, "paper-transition-episodic", "--dataset", str(path), "--delta", "0.05")
    warning = next(w for w in report["warnings"] if "trajectories" in w)
    assert "can exclude the truth" in warning and warning in err
    # The warning's reason, shown: the interventional truth lies outside the bounds at [0, 2] up.
    P_bar, _ = sc.model.marginal()
    truth = P_bar[sc.state((0, 2)), 0, sc.state((0, 3))]
    pair = next(p for p in report["pairs"] if p["state"] == [0, 2] and p["action"] == 1)
    lo, hi = next(t["bounds"] for t in pair["transitions"] if t["next_state"] == [0, 3])
    assert not lo <= truth <= hi
    # A log without the episode column: the same warning, from the records' chaining.
    lines = path.read_text().splitlines()
    (tmp_path / "noep.csv").write_text("\n".join(",".join(line.split(",")[:6]) for line in lines) + "\n")
    report, _ = _bounds_json(capsys, "paper-transition-episodic", "--dataset", str(tmp_path / "noep.csv"), "--delta", "0.05")
    assert any("trajectories" in w and "can exclude the truth" in w for w in report["warnings"])
    # Independent samples of the same world: no such warning, and the truth inside.
    sc, recs = _data("paper-transition-episodic", "independent", episodes=400, seed=1)
    path = write_dataset(tmp_path / "ind.csv", recs, sc.arena)
    report, _ = _bounds_json(capsys, "paper-transition-episodic", "--dataset", str(path), "--delta", "0.05")
    assert not any("trajectories" in w for w in report["warnings"])
    pair = next(p for p in report["pairs"] if p["state"] == [0, 2] and p["action"] == 1)
    lo, hi = next(t["bounds"] for t in pair["transitions"] if t["next_state"] == [0, 3])
    assert lo <= truth <= hi


def test_the_report_counts_records_per_pair_and_gives_no_estimate_where_there_is_none(tmp_path, capsys):
    sc, recs = _data("paper-reward", episodes=2)  # 100 records: most pairs unseen
    path = write_dataset(tmp_path / "few.csv", recs, sc.arena)
    report, err = _bounds_json(capsys, "paper-reward", "--dataset", str(path))
    assert sum(p["records"] for p in report["pairs"]) == len(recs)
    unseen = {(x, y, a) for x, y, a in report["unobserved_pairs"]}
    assert unseen
    for p in report["pairs"]:
        key = (*p["state"], p["action"])
        assert (p["records"] == 0) == (key in unseen)
        assert (p["naive_reward"] is None) == (key in unseen)
        assert isinstance(p["transitions"], list)
    assert report["warnings"] and report["warnings"][0] in err
    # The printed table's n is the pair's count, and '-' stands where there is no estimate.
    assert main(["bounds", "paper-reward", "--dataset", str(path)]) == 0
    table = capsys.readouterr().out.splitlines()
    first = next(p for p in report["pairs"] if p["records"] == 0)
    row = next(line for line in table if line.startswith(str(first["state"])) and f" {['', 'up', 'right', 'down', 'left'][first['action']]} " in line)
    assert row.split()[3] == "0" and " - " in row


def test_swapped_labels_and_another_convention_are_warned_of_through_the_command(tmp_path, capsys):
    sc, recs = _data("paper-reward")
    opposite = np.array([2, 3, 0, 1])
    path = write_dataset(tmp_path / "swapped.csv", dataclasses.replace(recs, action=opposite[recs.action]), sc.arena)
    report, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(path))
    assert any(w.startswith("the action labels do not fit the moves") for w in report["warnings"])
    path = write_dataset(tmp_path / "zero.csv", dataclasses.replace(recs, reward=np.where(recs.reward == -1.0, 0.0, recs.reward)), sc.arena)
    report, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(path))
    assert any("never pays on their transition" in w and "[-1.0]" in w for w in report["warnings"])
    # The shipped demonstrator's own data: no warning at all, and V* inside.
    path = write_dataset(tmp_path / "demo.csv", recs, sc.arena)
    report, err = _bounds_json(capsys, "paper-reward", "--dataset", str(path))
    assert report["warnings"] == [] and "warning" not in err
    lo, hi = report["value_bounds"]
    assert lo <= learner_optimum(sc.model).V[sc.start_state] <= hi


def test_a_start_in_a_cell_the_data_mark_terminal_names_the_flag_to_fix():
    sc, recs = _data("paper-reward", episodes=20)
    term = sc.model.absorbing[recs.next_state].copy()  # the right flags, but for one
    i = int(np.flatnonzero((recs.state != recs.next_state) & ~term)[0])
    term[i] = True  # one record wrongly says it ended its episode
    marked = dataclasses.replace(recs, terminated=term)
    with pytest.raises(DatasetError) as err:
        validate_records(marked, sc.arena, terminal=sc.model.absorbing, where=lambda k: f"line {k + 2}")
    text = str(err.value)
    assert f"marked terminated by line {i + 2}" in text and f"fix the flag at line {i + 2}" in text
    assert "remove the cell from the config's terminal cells" not in text and "coordinate convention" not in text


def test_a_log_that_marks_every_episode_end_terminated_is_told_about_truncated():
    """Old Gym's done: terminated = 1 at every episode's end, time limits included. Many records then start in cells
    the data mark terminal; the message explains the flag (not the coordinate convention, which cannot cause it)."""
    sc, recs = _data("paper-reward", "trajectories", episodes=60)
    last = np.r_[recs.episode[1:] != recs.episode[:-1], True]
    done = dataclasses.replace(recs, terminated=last | sc.model.absorbing[recs.next_state])
    with pytest.raises(DatasetError) as err:
        validate_records(done, sc.arena, terminal=sc.model.absorbing)
    text = str(err.value)
    assert "terminated = 0 and truncated = 1" in text and "coordinate convention" not in text


def test_many_starts_in_terminal_cells_point_at_the_coordinate_convention():
    sc, recs = _data("paper-reward")
    goal = int(np.flatnonzero(sc.model.absorbing)[0])
    moved = np.arange(len(recs)) % 5 == 0  # a fifth of the records, as a flipped axis would give
    shifted = dataclasses.replace(recs, state=np.where(moved, goal, recs.state))
    with pytest.raises(DatasetError, match="coordinate convention other than the arena's: y grows upwards"):
        validate_records(shifted, sc.arena, terminal=sc.model.absorbing)
    few = dataclasses.replace(recs, state=np.where(np.arange(len(recs)) == 3, goal, recs.state))
    with pytest.raises(DatasetError) as err:
        validate_records(few, sc.arena, terminal=sc.model.absorbing)
    assert "coordinate convention" not in str(err.value) and "remove the cell from the config's terminal cells" in str(err.value)


def test_bounds_reads_a_log_with_its_own_columns_and_positions_in_its_own_cell_size(tmp_path, capsys):
    """`--ignore-columns` leaves a timestamp unread and `--cell-size` lifts a robot's own positions: the same bounds as
    the plain records; the flags refused where they do not apply."""
    import gymnasium as gym

    from causalnav.sim.minari_io import episodes_from_records, write_minari

    sc, recs = _data("paper-reward", "trajectories", episodes=300)
    plain = write_dataset(tmp_path / "plain.csv", recs, sc.arena)
    lines = plain.read_text().splitlines()
    (tmp_path / "log.csv").write_text("\n".join([f"stamp,{lines[0]}", *(f"{0.1 * k:.1f},{row}" for k, row in enumerate(lines[1:]))]) + "\n")
    expected, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(plain))
    got, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(tmp_path / "log.csv"), "--ignore-columns", "stamp")
    assert got["value_bounds"] == expected["value_bounds"] and got["pairs"] == expected["pairs"]

    cells = np.asarray(sc.arena.cells, dtype=float)
    episodes = episodes_from_records(recs, np.zeros(len(recs), dtype=int), start_obs=0.5 * cells[recs.state],
                                     end_obs=0.5 * cells[recs.next_state])
    folder = write_minari(tmp_path / "robot", episodes, dataset_id="me/robot-v0", description="a robot's own log",
                          observation_space=gym.spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float64))
    got, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(folder), "--cell-size", "0.5")
    assert got["value_bounds"] == expected["value_bounds"]
    assert main(["bounds", "paper-reward", "--dataset", str(folder)]) == 2  # lifted with 1 m cells: refused, not misread
    # A CSV of positions in metres (a robot's log: off the cell centres by up to 0.2 m) with --cell-size reads as its cells.
    rng = np.random.default_rng(0)
    header, rows = lines[0].split(","), [row.split(",") for row in lines[1:]]
    cols = [header.index(c) for c in ("x", "y", "next_x", "next_y")]
    for row in rows:
        for c in cols:
            row[c] = f"{0.5 * int(row[c]) + rng.uniform(-0.2, 0.2):.3f}"
    (tmp_path / "metres.csv").write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    got, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(tmp_path / "metres.csv"), "--cell-size", "0.5")
    assert got["value_bounds"] == expected["value_bounds"] and got["pairs"] == expected["pairs"]
    assert main(["bounds", "paper-reward", "--dataset", str(tmp_path / "metres.csv")]) == 2  # without it: cells, and a hint
    assert "if your log holds positions in metres, give the metres per cell" in capsys.readouterr().err
    # A file of cells read as metres at 0.5 m per cell leaves the arena, and the error says where.
    assert main(["bounds", "paper-reward", "--dataset", str(plain), "--cell-size", "0.5"]) == 2
    assert re.search(r"m lie in cell \[\d+, \d+\] at 0.5 m per cell, which is not a free cell of the 5x5 arena",
                     capsys.readouterr().err)
    assert main(["bounds", "paper-reward", "--dataset", str(folder), "--cell-size", "0.5", "--ignore-columns", "stamp"]) == 2
    assert "--ignore-columns applies to a CSV file" in capsys.readouterr().err
    assert main(["bounds", "paper-reward", "--dataset", str(folder), "--cell-size", "-1"]) == 2
    # A Minari dataset of cell indices has no positions to lift: --cell-size would go unused, so it is refused.
    from causalnav.experiments.dataset_io import collect_demonstrator, write_collection

    cfg = load_run_config("paper-reward")
    col = collect_demonstrator(cfg, sc, source="tabular", episodes=20, episode_length=20, mode="trajectories", seed=0)
    cells_folder = write_collection(tmp_path / "cells", col, cfg, sc, fmt="minari", dataset_id="me/cells-v0")
    capsys.readouterr()
    assert main(["bounds", "paper-reward", "--dataset", str(cells_folder), "--cell-size", "0.5"]) == 2
    assert "observations are cell indices" in capsys.readouterr().err


def test_a_pandas_index_column_can_be_left_unread_from_the_command_line(tmp_path, capsys):
    """pandas' to_csv writes its index as a first column with an empty name: `--ignore-columns ''` leaves it unread,
    giving the plain file's bounds, and the error without the flag says so."""
    sc, recs = _data("paper-reward", "trajectories", episodes=100)
    plain = write_dataset(tmp_path / "plain.csv", recs, sc.arena)
    lines = plain.read_text().splitlines()
    (tmp_path / "indexed.csv").write_text("\n".join([f",{lines[0]}", *(f"{k},{row}" for k, row in enumerate(lines[1:]))]) + "\n")
    expected, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(plain))
    assert main(["bounds", "paper-reward", "--dataset", str(tmp_path / "indexed.csv")]) == 2
    assert "an empty column name on line 1" in (err := capsys.readouterr().err) and "--ignore-columns ''" in err
    got, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(tmp_path / "indexed.csv"), "--ignore-columns", "")
    assert got["value_bounds"] == expected["value_bounds"] and got["pairs"] == expected["pairs"]
    # A trailing comma in a list still names nothing: 'stamp,' is the column stamp alone.
    assert main(["bounds", "paper-reward", "--dataset", str(plain), "--ignore-columns", "stamp,"]) == 2
    assert "has no column 'stamp' to ignore" in capsys.readouterr().err


def _rewrite_positions(lines: list[str], change) -> str:
    """The CSV ``lines`` with each record's (x, y) and (next_x, next_y) replaced by ``change(x, y)``."""
    header = lines[0].split(",")
    ix, iy, inx, iny = (header.index(c) for c in ("x", "y", "next_x", "next_y"))
    out = [lines[0]]
    for line in lines[1:]:
        row = line.split(",")
        for cx, cy in ((ix, iy), (inx, iny)):
            row[cx], row[cy] = map(str, change(int(row[cx]), int(row[cy])))
        out.append(",".join(row))
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("fault, change, said", [
    ("y downwards", lambda x, y: (x, 4 - y), "every record lies on free cells if y is read downwards"),
    ("x and y swapped", lambda x, y: (y, x), "every record lies on free cells if x and y are swapped"),
])
def test_a_file_in_another_coordinate_convention_is_named_at_its_first_wall_cell(tmp_path, capsys, fault, change, said):
    """A log whose y grows downwards (or whose x and y are swapped) first fails at a wall cell; the error names the
    convention that would put every record on a free cell, and counts the records it concerns."""
    sc, recs = _data("paper-reward", "trajectories", episodes=100)
    lines = write_dataset(tmp_path / "plain.csv", recs, sc.arena).read_text().splitlines()
    (tmp_path / "other.csv").write_text(_rewrite_positions(lines, change))
    assert main(["bounds", "paper-reward", "--dataset", str(tmp_path / "other.csv")]) == 2
    err = capsys.readouterr().err
    assert "is not a free cell of the 5x5 arena" in err and said in err, (fault, err)
    n_off = sum(not (sc.arena.is_free(change(*sc.arena.cell_of(int(s)))) and sc.arena.is_free(change(*sc.arena.cell_of(int(s2)))))
                for s, s2 in zip(recs.state, recs.next_state))
    assert f"({n_off} such records;" in err
    # One stray record in a right-handed file gets no convention hint: nothing suggests one.
    stray = lines[:2] + [lines[2].replace(lines[2].split(",")[0] + "," + lines[2].split(",")[1], "2,3", 1)] + lines[3:]
    (tmp_path / "stray.csv").write_text("\n".join(stray) + "\n")
    assert main(["bounds", "paper-reward", "--dataset", str(tmp_path / "stray.csv")]) == 2
    err = capsys.readouterr().err
    assert "fields x, y = [2, 3] is not a free cell" in err and "such record" not in err


def test_a_file_of_cells_read_as_metres_is_warned_of_or_named(tmp_path, capsys):
    """--cell-size on a file whose every position is a whole number within the arena's cells: a warning in the report
    (and one line on stderr) when the file still reads, and the way out in the error when it does not."""
    from causalnav.errors import InputWarning
    from causalnav.tabular.dataset import load_dataset

    sc, recs = _data("paper-reward", "trajectories", episodes=100)
    plain = write_dataset(tmp_path / "plain.csv", recs, sc.arena)
    expected, _ = _bounds_json(capsys, "paper-reward", "--dataset", str(plain))
    # At 0.9 m per cell, round(k / 0.9) = k for k = 0..4: the same cells, so only the warning can tell.
    got, err = _bounds_json(capsys, "paper-reward", "--dataset", str(plain), "--cell-size", "0.9")
    assert got["value_bounds"] == expected["value_bounds"]
    warned = [w for w in got["warnings"] if "is a whole number within the arena's cells" in w]
    assert len(warned) == 1 and "leave out --cell-size" in warned[0] and err.count(warned[0]) == 1
    with pytest.warns(InputWarning, match="a 1 in the file is cell 1"):
        load_dataset(plain, sc.arena, cell_size=0.9)
    # Positions off the cell centres (a real robot's) raise nothing, nor does reading cells as cells.
    lines = plain.read_text().splitlines()
    (tmp_path / "metres.csv").write_text(_rewrite_positions(lines, lambda x, y: (f"{0.5 * x + 0.01:.2f}", f"{0.5 * y:.2f}")))
    got, err = _bounds_json(capsys, "paper-reward", "--dataset", str(tmp_path / "metres.csv"), "--cell-size", "0.5")
    assert got["value_bounds"] == expected["value_bounds"] and "whole number within the arena" not in err
    got, err = _bounds_json(capsys, "paper-reward", "--dataset", str(plain))
    assert "whole number within the arena's cells" not in err
    # At 0.5 m per cell the cells leave the arena: the error says to leave the flag out.
    assert main(["bounds", "paper-reward", "--dataset", str(plain), "--cell-size", "0.5"]) == 2
    assert "every record lies on free cells if its numbers are cells: leave out --cell-size" in capsys.readouterr().err


def test_a_contradicted_floor_names_the_largest_floor_the_whole_dataset_admits(tmp_path, capsys):
    """The refusal quoted the largest floor of the state it stopped at; a user who took it was refused at the next
    state, and so on. It now also names the data's own largest floor, which is admitted, and the next one up is not."""
    sc, recs = _data("paper-transition", "independent", episodes=300, seed=4)
    path = write_dataset(tmp_path / "pt.csv", recs, sc.arena)
    assert main(["bounds", "paper-transition", "--dataset", str(path), "--behaviour-floor", "0.2", "--delta", "0.05"]) == 2
    err = capsys.readouterr().err
    here = float(re.search(r"the records at this state admit a floor of at most ([0-9.e-]+)", err).group(1))
    overall = float(re.search(r"at every state together the data admit a floor of at most ([0-9.e-]+)", err).group(1))
    assert 0 < overall <= here < 0.2
    report, _ = _bounds_json(capsys, "paper-transition", "--dataset", str(path), "--behaviour-floor", str(overall), "--delta", "0.05")
    assert report["value_bounds"][0] <= report["value_bounds"][1]
    above = f"{overall + 10.0 ** (math.floor(math.log10(overall)) - 3):.4g}"  # the quoted floor's next 4-digit step
    assert main(["bounds", "paper-transition", "--dataset", str(path), "--behaviour-floor", above, "--delta", "0.05"]) == 2
    assert "contradicts the demonstrator's data" in capsys.readouterr().err
