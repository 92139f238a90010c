"""The dataset loader by the file format's rules: columns found by the header in any order, comments and blank
lines ignored (line numbers still physical), and a repeated column refused."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from causalnav.experiments.config import load_run_config
from causalnav.tabular.dataset import DatasetError, load_dataset, write_dataset
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.scenario import build_model

FIELDS = ("state", "action", "next_state", "reward", "episode")


@pytest.fixture(scope="module")
def scenario():
    return build_model(load_run_config("paper-reward").scenario)


@pytest.fixture(scope="module")
def records(scenario):
    pi = demonstrator_policy(scenario, load_run_config("paper-reward").demonstrator)
    return collect(scenario, pi, episodes=6, episode_length=15, rng=np.random.default_rng(4))


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _write(path, header, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    path.write_text(buf.getvalue())


def _same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("seed", range(3))
def test_columns_are_read_by_the_header_in_any_order(tmp_path, scenario, records, seed):
    path = write_dataset(tmp_path / "a.csv", records, scenario.arena)
    header, *rows = _rows(path)
    order = np.random.default_rng(seed).permutation(len(header))
    assert not np.array_equal(order, np.arange(len(header)))
    _write(tmp_path / "b.csv", [header[i] for i in order], [[r[i] for i in order] for r in rows])
    back = load_dataset(tmp_path / "b.csv", scenario.arena, reward_values=scenario.model.reward_values)
    _same(back, records)
    assert all(getattr(back, f).dtype.kind == "i" for f in ("state", "action", "next_state", "episode"))


def test_optional_columns_may_be_left_out(tmp_path, scenario, records):
    path = write_dataset(tmp_path / "a.csv", records, scenario.arena)
    header, *rows = _rows(path)
    keep = [i for i, h in enumerate(header) if h != "episode"]
    _write(tmp_path / "b.csv", [header[i] for i in keep], [[r[i] for i in keep] for r in rows])
    back = load_dataset(tmp_path / "b.csv", scenario.arena)
    for f in ("state", "action", "next_state", "reward"):
        np.testing.assert_array_equal(getattr(back, f), getattr(records, f))
    assert (back.episode == -1).all()


def test_comments_and_blank_lines_are_ignored_and_errors_count_physical_lines(tmp_path, scenario, records):
    path = write_dataset(tmp_path / "a.csv", records, scenario.arena)
    header, *rows = path.read_text().splitlines()
    text = ["# exported from the robot", "", header, "  # an indented comment", *rows[:3], "", "# a pause", *rows[3:]]
    (tmp_path / "c.csv").write_text("\n".join(text) + "\n")
    _same(load_dataset(tmp_path / "c.csv", scenario.arena), records)
    # A bad record is named by its line in the file, comments and blank lines counted.
    bad = text[:6] + [",".join(["0", "0", "7", "0", "1", "-1", *rows[0].split(",")[6:]])] + text[6:]
    (tmp_path / "d.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(DatasetError, match=r"line 7: field 'action' is 7"):
        load_dataset(tmp_path / "d.csv", scenario.arena)


@pytest.mark.parametrize("header", ["x,y,x,action,next_x,next_y,reward", "x,y,action,next_x,next_y,reward,episode,episode"])
def test_a_repeated_column_is_refused(tmp_path, scenario, header):
    n = len(header.split(","))
    (tmp_path / "r.csv").write_text(header + "\n" + ",".join(["0"] * n) + "\n")
    with pytest.raises(DatasetError, match="repeats a column"):
        load_dataset(tmp_path / "r.csv", scenario.arena)


@pytest.mark.parametrize(
    "row,message",
    [
        ("0,0,1.5,0,1,-1", r"line 2: field 'action' is '1.5', not a whole number"),
        ("0,0,up,0,1,-1", r"line 2: field 'action' is 'up', not a whole number"),
        ("0,0,1,0,1,abc", r"line 2: field 'reward' is 'abc', not a number"),
        ("0,0,1,0,1,inf", r"line 2: field 'reward' is 'inf'; rewards must be finite"),
        ("0,0,1,nan,1,-1", r"line 2: field 'next_x' is 'nan', not a whole number"),
        ("0,0,1,0,x,-1", r"line 2: field 'next_y' is 'x', not a whole number"),
        ("0,1.2,1,0,1,-1", r"line 2: field 'y' is '1.2', not a whole number"),
    ],
)
def test_a_bad_field_is_named_with_its_line(tmp_path, scenario, row, message):
    (tmp_path / "e.csv").write_text("x,y,action,next_x,next_y,reward\n" + row + "\n")
    with pytest.raises(DatasetError, match=message):
        load_dataset(tmp_path / "e.csv", scenario.arena)


def test_a_bad_episode_field_is_named(tmp_path, scenario):
    (tmp_path / "e.csv").write_text("x,y,action,next_x,next_y,reward,episode\n0,0,1,0,1,-1,first\n")
    with pytest.raises(DatasetError, match=r"line 2: field 'episode' is 'first', not a whole number"):
        load_dataset(tmp_path / "e.csv", scenario.arena)


def test_an_unknown_column_lists_the_allowed_ones(tmp_path, scenario):
    (tmp_path / "u.csv").write_text("x,y,action,next_x,next_y,reward,wind\n0,0,1,0,1,-1,1\n")
    with pytest.raises(DatasetError, match=r"columns are x, y, action, next_x, next_y, reward and optionally episode, t"):
        load_dataset(tmp_path / "u.csv", scenario.arena)
