"""The dataset loader by the file format's rules: columns found by the header in any order, comments and blank
lines ignored (line numbers still physical), and a repeated column refused."""

from __future__ import annotations

import csv
import gzip
import io

import numpy as np
import pytest

from causalnav.experiments.config import load_run_config
from causalnav.tabular import dataset as dataset_module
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


@pytest.mark.parametrize("header, twice", [("x,y,x,action,next_x,next_y,reward", "'x'"),
                                           ("x,y,action,next_x,next_y,reward,Episode,episode", "'episode'")])
def test_a_repeated_column_is_refused_by_name(tmp_path, scenario, header, twice):
    n = len(header.split(","))
    (tmp_path / "r.csv").write_text(header + "\n" + ",".join(["0"] * n) + "\n")
    with pytest.raises(DatasetError, match=rf"repeats column\(s\) {twice} \(names are read without regard to case\)"):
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


@pytest.mark.parametrize(
    "text, message",
    [
        ("x,y,action,next_x,next_y,reward,episode\n0,0,1,0,1,-1,first\n", r"line 2: field 'episode' is 'first', not a whole number"),
        ("x,y,action,next_x,next_y,reward,wind\n0,0,1,0,1,-1,1\n", r"columns are x, y, action, next_x, next_y, reward and optionally episode, t"),
        ("x;y;action;next_x;next_y;reward\n0;0;1;0;1;-1\n", r"the file's separator is not a comma"),
    ],
    ids=["bad episode field", "unknown column lists the allowed ones", "another separator"],
)
def test_a_bad_file_says_what_is_wrong(tmp_path, scenario, text, message):
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(DatasetError, match=message):
        load_dataset(tmp_path / "bad.csv", scenario.arena)


def test_a_log_column_left_unread_and_headers_in_any_case_give_the_same_records(tmp_path, scenario, records):
    plain = write_dataset(tmp_path / "plain.csv", records, scenario.arena)
    rows = _rows(plain)
    _write(tmp_path / "log.csv", ["Timestamp", *[c.upper() for c in rows[0]], ""],
           [[f"{1.5 * k:.1f}", *row, str(k)] for k, row in enumerate(rows[1:])])
    back = load_dataset(tmp_path / "log.csv", scenario.arena, ignore_columns=["timestamp", ""])
    _same(back, records)
    # Unread columns must be named: the first unknown one, then the empty name, are refused with what to do.
    with pytest.raises(DatasetError, match=r"unknown column 'timestamp'.*--ignore-columns"):
        load_dataset(tmp_path / "log.csv", scenario.arena)
    with pytest.raises(DatasetError, match=r"an empty column name .*trailing comma, or an index column"):
        load_dataset(tmp_path / "log.csv", scenario.arena, ignore_columns=["timestamp"])
    with pytest.raises(DatasetError, match=r"column 'reward' cannot be ignored"):
        load_dataset(tmp_path / "log.csv", scenario.arena, ignore_columns=["timestamp", "", "Reward"])
    with pytest.raises(DatasetError, match=r"has no column 'stamp' to ignore"):
        load_dataset(tmp_path / "log.csv", scenario.arena, ignore_columns=["stamp"])
    with pytest.raises(DatasetError, match=r"has no columns 'battery', 'stamp' to ignore"):
        load_dataset(tmp_path / "log.csv", scenario.arena, ignore_columns=["stamp", "battery", "timestamp"])
    # Every unknown column is named at once, not one per try.
    _write(tmp_path / "two.csv", ["Timestamp", "battery", *rows[0]], [["0.5", "97", *row] for row in rows[1:3]])
    with pytest.raises(DatasetError, match=r"unknown columns 'timestamp', 'battery' on line 1"):
        load_dataset(tmp_path / "two.csv", scenario.arena)
    # A context column stays refused in any case.
    (tmp_path / "ctx.csv").write_text("x,y,action,next_x,next_y,reward,Context\n0,0,1,0,1,-1,1\n")
    with pytest.raises(DatasetError, match=r"unknown column 'context'.*no context column"):
        load_dataset(tmp_path / "ctx.csv", scenario.arena)


FULL_HEADER = "x,y,action,next_x,next_y,reward,episode,t,terminated,truncated\n"
# Every spelling of a flag, x = 0, state 0 and action 1 (up): all well-formed.
FULL_ROWS = [
    "0,0,1,0,1,-1,0,0,false,0",
    "0,1,2,1,1,-1,0,1,FALSE,0",
    "1,1,4,0,1,-1,0,2,0,False",
    "0,1,1,0,2,-1,0,3,0,0",
    "0,2,1,0,3,-1,0,4,0,0",
    "0,3,1,0,4,10,0,5,True,0",
    "0,0,3,0,0,-1,1,0,0,1",
    "0,0,4,0,0,-1,1,1,0,true",
]


def _full_file(tmp_path):
    path = tmp_path / "full.csv"
    path.write_text(FULL_HEADER + "\n".join(FULL_ROWS) + "\n")
    return path


def _expected_full(arena):
    fields = [r.split(",") for r in FULL_ROWS]
    flag = lambda v: v.lower() in ("1", "true")  # noqa: E731
    return {
        "state": [arena.state_index((int(f[0]), int(f[1]))) for f in fields],
        "action": [int(f[2]) - 1 for f in fields],
        "next_state": [arena.state_index((int(f[3]), int(f[4]))) for f in fields],
        "reward": [float(f[5]) for f in fields],
        "episode": [int(f[6]) for f in fields],
        "terminated": [flag(f[8]) for f in fields],
        "truncated": [flag(f[9]) for f in fields],
    }


def _check_full(back, arena):
    for f, want in _expected_full(arena).items():
        np.testing.assert_array_equal(getattr(back, f), want, err_msg=f)
    assert back.terminated.dtype == bool and back.truncated.dtype == bool
    assert all(getattr(back, f).dtype.kind == "i" for f in ("state", "action", "next_state", "episode"))


def test_a_well_formed_file_never_needs_the_row_by_row_reader(tmp_path, scenario, monkeypatch):
    """The whole-column reader takes every well-formed file (all columns, any flag spelling, cell [0, 0], action 1);
    the slow row-by-row reader is only there to name a bad field."""
    def slow(*args, **kwargs):
        raise AssertionError("a well-formed file fell back to the row-by-row reader")
    monkeypatch.setattr(dataset_module, "_parse_slow", slow)
    back = load_dataset(_full_file(tmp_path), scenario.arena, terminal=scenario.model.absorbing)
    _check_full(back, scenario.arena)


def test_the_row_by_row_reader_reads_the_same_records(tmp_path, scenario, monkeypatch):
    path = _full_file(tmp_path)
    fast = load_dataset(path, scenario.arena, terminal=scenario.model.absorbing)
    monkeypatch.setattr(dataset_module, "_parse_fast", lambda *args, **kwargs: None)
    slow = load_dataset(path, scenario.arena, terminal=scenario.model.absorbing)
    _check_full(fast, scenario.arena)
    _check_full(slow, scenario.arena)


@pytest.mark.parametrize("chunk", [1, 3, 7])
def test_the_whole_column_reader_in_blocks_reads_the_same_records_and_a_late_bad_line_is_still_named(tmp_path, scenario,
                                                                                                     monkeypatch, chunk):
    path = _full_file(tmp_path)
    whole = load_dataset(path, scenario.arena, terminal=scenario.model.absorbing)
    monkeypatch.setattr(dataset_module, "FAST_CHUNK", chunk)

    def slow(*args, **kwargs):
        raise AssertionError("a well-formed file fell back to the row-by-row reader")

    with monkeypatch.context() as m:
        m.setattr(dataset_module, "_parse_slow", slow)
        blocks = load_dataset(path, scenario.arena, terminal=scenario.model.absorbing)
    for f in ("state", "action", "next_state", "reward", "episode", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(blocks, f), getattr(whole, f))
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines, "0,0,1,0,1,-1,0,0,0,9"]) + "\n")  # a bad flag in the last block
    with pytest.raises(DatasetError, match=rf"line {len(lines) + 1}: field 'truncated' is '9'"):
        load_dataset(path, scenario.arena, terminal=scenario.model.absorbing)


@pytest.mark.parametrize(
    "text,message",
    [
        ("x,y,action,next_x,next_y,reward\na,0,1,0,1,-1\n", r"line 2: field 'x' is 'a', not a whole number"),
        ("x,y,action,next_x,next_y,reward,t\n0,0,1,0,1,-1,-1\n", r"line 2: field 't' is '-1'; steps are numbered from 0"),
        ("x,y,action,next_x,next_y,reward,t\n0,0,1,0,1,-1,0\n0,1,1,0,2,-1,x\n", r"line 3: field 't' is 'x', not a whole number"),
        ("x,y,action,next_x,next_y,reward,truncated\n0,0,1,0,1,-1,maybe\n", r"line 2: field 'truncated' is 'maybe'; write 0 or 1"),
        ("x,y,action,next_x,next_y,reward,terminated\n0,0,1,0,1,-1,yes\n", r"line 2: field 'terminated' is 'yes'; write 0 or 1"),
    ],
)
def test_a_bad_optional_or_x_field_is_named_with_its_line(tmp_path, scenario, text, message):
    (tmp_path / "o.csv").write_text(text)
    with pytest.raises(DatasetError, match=message):
        load_dataset(tmp_path / "o.csv", scenario.arena)


def test_a_utf16_file_is_named_as_such(tmp_path, scenario):
    (tmp_path / "w.csv").write_bytes("x,y,action,next_x,next_y,reward\n0,0,1,0,1,-1\n".encode("utf-16"))
    with pytest.raises(DatasetError, match=r"w\.csv: the file is UTF-16 or UTF-32; save it as UTF-8"):
        load_dataset(tmp_path / "w.csv", scenario.arena)


def test_a_comment_in_another_encoding_is_skipped_and_lines_still_count(tmp_path, scenario):
    body = b"# caf\xe9 log, exported in Latin-1\n\nx,y,action,next_x,next_y,reward\n0,0,1,0,1,-1\n0,1,2,1,1,-1\n"
    (tmp_path / "l.csv").write_bytes(body)
    back = load_dataset(tmp_path / "l.csv", scenario.arena)
    a = scenario.arena
    assert back.state.tolist() == [a.state_index((0, 0)), a.state_index((0, 1))]
    assert back.next_state.tolist() == [a.state_index((0, 1)), a.state_index((1, 1))]
    assert back.action.tolist() == [0, 1]
    (tmp_path / "m.csv").write_bytes(body + b"0,0,7,0,1,-1\n")
    with pytest.raises(DatasetError, match=r"line 6: field 'action' is 7"):
        load_dataset(tmp_path / "m.csv", scenario.arena)
    (tmp_path / "n.csv").write_bytes(body + b"0,0,1,0,1,\xff\n")
    with pytest.raises(DatasetError, match=r"line 6: byte 0xff is not UTF-8"):
        load_dataset(tmp_path / "n.csv", scenario.arena)


def test_a_gzipped_file_over_the_size_limit_is_refused(tmp_path, scenario, monkeypatch):
    text = b"x,y,action,next_x,next_y,reward\n0,0,1,0,1,-1\n0,1,2,1,1,-1\n"
    (tmp_path / "g.csv.gz").write_bytes(gzip.compress(text))
    monkeypatch.setattr(dataset_module, "MAX_GZIP_BYTES", len(text))
    assert len(load_dataset(tmp_path / "g.csv.gz", scenario.arena)) == 2
    monkeypatch.setattr(dataset_module, "MAX_GZIP_BYTES", len(text) - 1)
    with pytest.raises(DatasetError, match=rf"decompresses to more than {len(text) - 1} bytes"):
        load_dataset(tmp_path / "g.csv.gz", scenario.arena)


TERM_HEADER = "x,y,action,next_x,next_y,reward,terminated\n"


@pytest.mark.parametrize(
    "rows,declared,message",
    [
        (["0,3,1,0,4,10,0"], True, r"line 2: the record enters \[0, 4\], a terminal state of the config, but says terminated = 0; set it to 1 \(1 such record\)$"),
        (["0,3,1,0,4,10,1", "0,3,1,0,4,10,0"], False, r"line 3: the record enters \[0, 4\], a state .*line 2 marks terminated, but says terminated = 0"),
        (["0,4,3,0,3,-1,0"], True, r"line 2: the record starts in \[0, 4\], a terminal state of the config \(a goal or scenario\.terminal\)"),
        (["0,3,1,0,4,10,1", "0,4,3,0,3,-1,0"], False, r"line 3: the record starts in \[0, 4\], which is marked terminated by .*line 2 \(which enters it with terminated = 1\)"),
    ],
)
def test_a_terminated_column_is_checked_against_the_terminal_cells(tmp_path, scenario, rows, declared, message):
    (tmp_path / "t.csv").write_text(TERM_HEADER + "\n".join(rows) + "\n")
    terminal = scenario.model.absorbing if declared else None
    with pytest.raises(DatasetError, match=message):
        load_dataset(tmp_path / "t.csv", scenario.arena, terminal=terminal)
