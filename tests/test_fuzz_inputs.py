"""Generated bad and good inputs to the command line: datasets, configs, flags and Minari datasets.

Every case runs ``causalnav.cli.main(argv)`` in-process and states whether it must be
accepted (exit 0) or rejected (exit 2 with exactly one line on stderr, naming the file,
line or key: ``expect`` is a fragment of that line). No case may raise or print a traceback.
"""

from __future__ import annotations

import gzip
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from causalnav.cli import main

# --------------------------------------------------------------------------- inputs

#: A compact transition scenario (walls, slips, rules, paper rows): the config cases mutate it.
BASE_CONFIG = '''\
seed = 0

[scenario]
name = "fuzz"
gamma = 0.9
context_prior = [0.2, 0.8]
context_timing = "per_step"
step_reward = -1.0
map = """
R...G
.###.
.....
.....
..S..
"""

[[scenario.goals]]
label = "R"
reward = 10.0
hit_probability = [1.0, 1.0]

[[scenario.goals]]
label = "G"
reward = 5.0
hit_probability = [1.0, 1.0]

[[scenario.slips]]
state = [0, 2]
action = 1
success_probability = [0.7, 0.05]
failure_action = 3

[demonstrator]
epsilon = 0.3
default = "value_iteration"
rules = [
  { state = [0, 2], actions = [1, 2] },
  { state = [4, 2], actions = [4, 1] },
]

[bounds]
method = "closed_form"
support = "observed"

[paper]
name = "table2"
quantity = "transition"
rows = [
  { state = [0, 2], action = 1, next_state = [0, 3], true = 0.18, naive = 0.46, lower = 0.10, upper = 0.88 },
]

[learning]
trials = 2
episodes = 10
'''

# The paper-reward arena: goals R [0, 4] and G [4, 4], walls [2, 3] and [3, 3], start [2, 0];
# reward alphabet {-1, 0, 5, 10}.
HEADER = "x,y,action,next_x,next_y,reward"
GOOD_ROWS = ["2,0,1,2,1,-1", "2,1,1,2,2,-1", "2,2,4,1,2,-1", "1,2,1,1,3,-1", "1,3,1,1,4,-1", "1,4,4,0,4,10", "0,3,1,0,4,-1", "4,3,1,4,4,5"]


def csv_text(rows=GOOD_ROWS, header=HEADER) -> str:
    return "\n".join([header, *rows]) + "\n"


@dataclass(frozen=True)
class Case:
    id: str
    category: str
    make: Callable[[Path], list[str]]
    """Writes the case's files under a folder and returns the argv."""
    ok: bool
    expect: str = ""
    """A fragment the one error line must contain (case-insensitive)."""
    needs: str = ""


def _write(path: Path, data: bytes | str) -> Path:
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    return path


def dataset_case(id: str, data: bytes | str | Callable[[Path], Path], ok: bool, expect: str = "", config: str = "paper-reward", extra=()) -> Case:
    def make(tmp: Path) -> list[str]:
        p = data(tmp) if callable(data) else _write(tmp / "data.csv", data)
        return ["bounds", config, "--dataset", str(p), *extra]

    return Case(id, "dataset", make, ok, expect)


def config_case(id: str, text: str | bytes | Callable[[str], str], ok: bool, expect: str = "") -> Case:
    def make(tmp: Path) -> list[str]:
        body = text(BASE_CONFIG) if callable(text) else text
        cfg = _write(tmp / "fuzz.toml", body)
        return ["collect", str(cfg), "--out", str(tmp / "c.csv"), "--episodes", "2", "--episode-length", "5"]

    return Case(id, "config", make, ok, expect)


def replace(old: str, new: str) -> Callable[[str], str]:
    def f(base: str) -> str:
        assert old in base, f"fuzz mutation target {old!r} not in the base config"
        return base.replace(old, new, 1)

    return f


def cli_case(id: str, argv: Callable[[Path], list[str]] | list[str], ok: bool, expect: str = "", needs: str = "") -> Case:
    return Case(id, "cli", argv if callable(argv) else (lambda tmp: list(argv)), ok, expect, needs)


def _dataset_cases() -> list[Case]:
    cases = []
    good = csv_text()
    # Encodings and file formats.
    cases += [
        dataset_case("utf8", good, True),
        dataset_case("utf8-bom", "\ufeff" + good, True),
        dataset_case("crlf", good.replace("\n", "\r\n"), True),
        dataset_case("cr-only", good.replace("\n", "\r"), True),
        dataset_case("bom-crlf", "\ufeff" + good.replace("\n", "\r\n"), True),
        dataset_case("latin1-comment", b"# recorded at the caf\xe9\n" + good.encode(), True),
        dataset_case("gzip", lambda tmp: _write(tmp / "data.csv.gz", gzip.compress(good.encode())), True),
        dataset_case("non-utf8-byte", good.encode().replace(b"2,1,1,2,2,-1", b"2,1,1,2,2,-1\xff"), False, "line 3"),
        dataset_case("latin1-header", ("x,y,action,next_x,next_y,r\xe9ward\n" + "\n".join(GOOD_ROWS)).encode("latin-1"), False, "line 1"),
        dataset_case("utf16-bom", good.encode("utf-16"), False, "utf-16"),
        dataset_case("utf16-no-bom", good.encode("utf-16-le"), False, "NUL"),
        dataset_case("utf32", good.encode("utf-32"), False, "utf-16 or utf-32"),
        dataset_case("gzip-truncated", lambda tmp: _write(tmp / "d.csv.gz", gzip.compress(good.encode())[:30]), False, "gzip"),
        dataset_case("2MB-field", csv_text([*GOOD_ROWS, "2,0,1,2,1," + "9" * 2_000_000]), False, "characters long"),
        dataset_case("NUL-byte", good.replace("2,1,1", "2,1\x00,1"), False, "NUL"),
        dataset_case("random-bytes", np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes(), False, "data.csv"),
        dataset_case("empty", "", False, "empty"),
        dataset_case("only-comments", "# nothing\n# here\n", False, "empty"),
        dataset_case("blank-lines-only", "\n\n  \n", False, "empty"),
        dataset_case("header-only", HEADER + "\n", False, "no records"),
        dataset_case("missing-file", lambda tmp: tmp / "nope.csv", False, "does not exist"),
        dataset_case("directory", lambda tmp: tmp, False, "not a minari dataset"),
    ]
    # Headers and shapes.
    cases += [
        dataset_case("missing-column", csv_text([r.rsplit(",", 1)[0] for r in GOOD_ROWS], "x,y,action,next_x,next_y"), False, "lacks column"),
        dataset_case("context-column", csv_text([r + ",1" for r in GOOD_ROWS], HEADER + ",context"), False, "unknown column 'context'"),
        dataset_case("repeated-column", csv_text([r + ",1" for r in GOOD_ROWS], HEADER + ",episode,episode"), False, "line"),
        dataset_case("no-header", "\n".join(GOOD_ROWS) + "\n", False, "must be the header"),
        dataset_case("too-few-fields", csv_text([*GOOD_ROWS, "2,0,1,2,1"]), False, "line 10 has 5 fields"),
        dataset_case("too-many-fields", csv_text([*GOOD_ROWS, "2,0,1,2,1,-1,7"]), False, "line 10 has 7 fields"),
        dataset_case("unbalanced-quote", csv_text([*GOOD_ROWS, '2,0,"1,2,1,-1']), False, "line 10"),
        dataset_case("trailing-comma", csv_text([r + "," for r in GOOD_ROWS], HEADER + ","), False, "an empty column name"),
        dataset_case("reordered-columns", csv_text([",".join(reversed(r.split(","))) for r in GOOD_ROWS], ",".join(reversed(HEADER.split(",")))), True),
        dataset_case("spaces", csv_text([r.replace(",", " , ") for r in GOOD_ROWS], HEADER.replace(",", ", ")), True),
        dataset_case("quoted", csv_text(['"' + r.replace(",", '","') + '"' for r in GOOD_ROWS]), True),
        dataset_case("blank-and-comment-lines", csv_text([*GOOD_ROWS[:3], "", "# a comment", "   ", *GOOD_ROWS[3:]]), True),
        dataset_case("reward-spellings", csv_text(["2,0,1,2,1,-1.0", "2,1,1,2,2,-1e0", "1,4,4,0,4,1e1", "4,3,1,4,4,+5.000"]), True),
        dataset_case("episode-and-t", csv_text([f"{r},0,{t}" for t, r in enumerate(GOOD_ROWS)], HEADER + ",episode,t"), True),
    ]
    # Gymnasium's end-of-episode flags.
    flags = {"1,4,4,0,4,10": "1,0", "0,3,1,0,4,-1": "1,0", "4,3,1,4,4,5": "1,0"}
    flagged = [f"{r},{flags.get(r, '0,0')}" for r in GOOD_ROWS]
    fh = HEADER + ",terminated,truncated"
    cases += [
        dataset_case("flags", csv_text(flagged, fh), True),
        dataset_case("flags-words", csv_text([f"{r},{'true,false' if r in flags else 'False,FALSE'}" for r in GOOD_ROWS], fh), True),
        dataset_case("flags-truncated", csv_text([*flagged, "2,0,1,2,1,-1,0,1"], fh), True),
        dataset_case("flags-yes", csv_text([*flagged, "2,0,1,2,1,-1,yes,0"], fh), False, "field 'terminated'"),
        dataset_case("flags-2", csv_text([*flagged, "2,0,1,2,1,-1,0,2"], fh), False, "field 'truncated'"),
        dataset_case("goal-entered-not-terminated", csv_text([*flagged, "1,4,4,0,4,10,0,0"], fh), False, "terminated = 0"),
        dataset_case("own-terminal-cell", csv_text([*flagged, "2,1,2,3,1,-1,1,0"], fh), True),
        dataset_case("starts-in-own-terminal", csv_text([*flagged, "2,1,2,3,1,-1,1,0", "3,1,1,3,2,-1,0,0"], fh), False, "marked terminated"),
        dataset_case("t-non-numeric", csv_text([f"{r},abc" for r in GOOD_ROWS], HEADER + ",t"), False, "field 't'"),
        dataset_case("t-negative", csv_text([f"{r},-1" for r in GOOD_ROWS], HEADER + ",t"), False, "field 't'"),
        dataset_case("episode-negative", csv_text([f"{r},-5" for r in GOOD_ROWS], HEADER + ",episode"), False, "field 'episode'"),
        dataset_case("episode-float", csv_text([f"{r},0.5" for r in GOOD_ROWS], HEADER + ",episode"), False, "field 'episode'"),
    ]
    # Every numeric field, spelled wrong (the last record: line 10).
    bad_values = ["abc", "", "0_2", "nan", "inf", "1e400", "1.5", "\uff12", "0x1", '"1,0"', "--1", "\u0661", "1 2"]
    fields = HEADER.split(",")
    for j, name in enumerate(fields):
        for v in bad_values:
            if name == "reward" and v == "1.5":
                v = "2.5"
            row = "2,0,1,2,1,-1".split(",")
            row[j] = v
            cases.append(dataset_case(f"field-{name}-{v.encode('unicode_escape').decode()[:8]}", csv_text([*GOOD_ROWS, ",".join(row)]), False, "line 10"))
    # Cells, moves, rewards and terminal states against the config.
    cases += [
        dataset_case("action-0", csv_text([*GOOD_ROWS, "2,0,0,2,1,-1"]), False, "field 'action' is 0"),
        dataset_case("action-5", csv_text([*GOOD_ROWS, "2,0,5,2,1,-1"]), False, "field 'action' is 5"),
        dataset_case("cell-outside", csv_text([*GOOD_ROWS, "5,0,1,5,1,-1"]), False, "[5, 0] is not a free cell"),
        dataset_case("cell-negative", csv_text([*GOOD_ROWS, "-1,0,2,0,0,-1"]), False, "[-1, 0]"),
        dataset_case("cell-wall", csv_text([*GOOD_ROWS, "2,3,1,2,4,-1"]), False, "[2, 3] is not a free cell"),
        dataset_case("next-wall", csv_text([*GOOD_ROWS, "2,2,1,2,3,-1"]), False, "[2, 3] is not a free cell"),
        dataset_case("non-adjacent", csv_text([*GOOD_ROWS, "0,0,1,0,2,-1"]), False, "2 moves away"),
        dataset_case("diagonal", csv_text([*GOOD_ROWS, "0,0,2,1,1,-1"]), False, "line 10: transition [0, 0] --right--> [1, 1]"),
        dataset_case("through-wall", csv_text([*GOOD_ROWS, "2,2,1,2,4,-1"]), False, "4 moves away"),
        dataset_case("across-arena", csv_text([*GOOD_ROWS, "0,0,2,4,3,-1"]), False, "leaves the declared support"),
        dataset_case("reward-1000", csv_text([*GOOD_ROWS, "2,0,1,2,1,1000"]), False, "not in the reward alphabet"),
        dataset_case("reward-near", csv_text([*GOOD_ROWS, "2,0,1,2,1,-1.0001"]), False, "not in the reward alphabet"),
        dataset_case("reward-7", csv_text([*GOOD_ROWS, "2,0,1,2,1,7"]), False, "line 10"),
        dataset_case("starts-in-goal", csv_text([*GOOD_ROWS, "0,4,3,0,3,-1"]), False, "starts in [0, 4]"),
        dataset_case("starts-in-declared-terminal", lambda tmp: _terminal_config_dataset(tmp), False, "starts in [1, 1]", config="__terminal__"),
        dataset_case("wider-support-declared", csv_text([*GOOD_ROWS, "4,2,4,3,1,-1"]), True, config="__wind2__"),
        dataset_case("wider-support-elsewhere", csv_text([*GOOD_ROWS, "2,0,1,1,1,-1"]), False, "declared radius 1", config="__wind2__"),
        dataset_case("compare-context-csv", good, False, "no context column", extra=("--compare-context",)),
    ]
    return cases


def _terminal_config_dataset(tmp: Path) -> Path:
    return _write(tmp / "data.csv", csv_text([*GOOD_ROWS, "1,1,1,1,2,-1"]))


def _config_cases() -> list[Case]:
    C = config_case
    cases = [
        C("base", BASE_CONFIG, True),
        C("bom", "\ufeff" + BASE_CONFIG, True),
        C("crlf", BASE_CONFIG.replace("\n", "\r\n"), True),
        C("bom-crlf", "\ufeff" + BASE_CONFIG.replace("\n", "\r\n"), True),
        C("extends", 'extends = "paper-reward"\n[learning]\ntrials = 3\n', True),
        C("terminal-cell", replace('step_reward = -1.0\n', 'step_reward = -1.0\nterminal = [[1, 1]]\n'), True),
        C("gamma-0.5", replace("gamma = 0.9", "gamma = 0.5"), True),
        C("big-seed", replace("seed = 0", "seed = 123456789012345678901234567890"), True),
        C("unicode-note", replace('name = "fuzz"', 'name = "fuzz"\nlayout_note = "Café, 東京, ☂"'), True),
    ]
    for v in ("1.5", "0", "1", "-0.1", "nan", "inf", "-inf", '"0.9"', "1e400", "true"):
        cases.append(C(f"gamma-{v}", replace("gamma = 0.9", f"gamma = {v}"), False, "gamma"))
    cases += [
        C("seed-negative", replace("seed = 0", "seed = -1"), False, "seed"),
        C("seed-float", replace("seed = 0", "seed = 1.5"), False, "seed"),
        C("step-reward-inf", replace("step_reward = -1.0", "step_reward = inf"), False, "step_reward"),
        C("step-reward-nan", replace("step_reward = -1.0", "step_reward = nan"), False, "step_reward"),
        C("goal-reward-nan", replace("reward = 10.0", "reward = nan"), False, "reward"),
        C("goal-reward-inf", replace("reward = 10.0", "reward = -inf"), False, "reward"),
        C("miss-reward-nan", replace("reward = 10.0", "reward = 10.0\nmiss_reward = nan"), False, "miss_reward"),
        C("hit-probability-1.5", replace("hit_probability = [1.0, 1.0]", "hit_probability = [1.5, 1.0]"), False, "hit probabilities"),
        C("hit-probability-nan", replace("hit_probability = [1.0, 1.0]", "hit_probability = [nan, 1.0]"), False, "hit probabilities"),
        C("hit-probability-short", replace("hit_probability = [1.0, 1.0]", "hit_probability = [1.0]"), False, "2 contexts"),
        C("goals-empty", lambda b: b.split("[[scenario.goals]]")[0].replace('step_reward = -1.0', 'step_reward = -1.0\ngoals = []') + "[demonstrator]" + b.split("[demonstrator]")[1], False, "goals is empty"),
        C("goal-label-off-map", replace('label = "R"', 'label = "X"'), False, "labelled 'X'"),
        C("goal-label-twice", replace('label = "G"', 'label = "R"'), False, "share the label"),
        C("goal-unreachable", replace("R...G\n.###.", "R#..G\n####."), False, "cannot be reached"),
        C("goal-behind-goal", replace("R...G\n.###.", "RG..#\n.###."), False, "cannot be reached"),
        C("prior-sum", replace("context_prior = [0.2, 0.8]", "context_prior = [0.5, 0.6]"), False, "context_prior"),
        C("prior-nan", replace("context_prior = [0.2, 0.8]", "context_prior = [nan, 1.0]"), False, "context_prior"),
        C("prior-negative", replace("context_prior = [0.2, 0.8]", "context_prior = [-0.2, 1.2]"), False, "context_prior"),
        C("prior-empty", replace("context_prior = [0.2, 0.8]", "context_prior = []"), False, "context_prior"),
        C("context-names", replace('context_timing = "per_step"', 'context_timing = "per_step"\ncontext_names = ["a"]'), False, "context_names"),
        C("timing-unknown", replace('context_timing = "per_step"', 'context_timing = "sometimes"'), False, "context_timing"),
        C("map-no-start", replace("..S..", "....."), False, "start cell"),
        C("map-two-starts", replace("..S..", ".SS.."), False, "found 2"),
        C("map-ragged", replace("..S..", "..S."), False, "row 5 has 4 cells"),
        C("map-unknown-char", replace("..S..", "..S.*"), False, "unknown character '*'"),
        C("map-empty", replace('map = """\nR...G\n.###.\n.....\n.....\n..S..\n"""', 'map = ""'), False, "map is empty"),
        # A map above the dense model's 2,000 cells: its successor-list model samples records too.
        C("map-large", replace('map = """\nR...G\n.###.\n.....\n.....\n..S..\n"""', 'map = """\nR' + "." * 58 + "G\n" + ("." * 60 + "\n") * 58 + "S" + "." * 59 + '\n"""'), True),
        C("name-empty", replace('name = "fuzz"', 'name = ""'), False, "name"),
        C("name-path", replace('name = "fuzz"', 'name = "../escape"'), False, "file names"),
        C("slip-on-wall", replace("state = [0, 2]\naction = 1", "state = [2, 3]\naction = 1"), False, "slip at [2, 3]"),
        C("slip-outside", replace("state = [0, 2]\naction = 1", "state = [9, 9]\naction = 1"), False, "slip at [9, 9]"),
        C("slip-action-5", replace("failure_action = 3", "failure_action = 5"), False, "1-4"),
        C("slip-probability", replace("success_probability = [0.7, 0.05]", "success_probability = [1.7, 0.05]"), False, "slip"),
        C("slip-twice", lambda b: b.replace("[demonstrator]", "[[scenario.slips]]\nstate = [0, 2]\naction = 1\nsuccess_probability = [0.5, 0.5]\nfailure_action = 3\n\n[demonstrator]"), False, "two slips"),
        C("rule-on-wall", replace("{ state = [4, 2], actions = [4, 1] }", "{ state = [2, 3], actions = [4, 1] }"), False, "rule at [2, 3]"),
        C("rule-outside", replace("{ state = [4, 2], actions = [4, 1] }", "{ state = [-1, 2], actions = [4, 1] }"), False, "rule at [-1, 2]"),
        C("rule-actions-count", replace("actions = [4, 1]", "actions = [4]"), False, "2 contexts"),
        C("rule-action-0", replace("actions = [4, 1]", "actions = [0, 1]"), False, "1-4"),
        C("rule-twice", replace("{ state = [4, 2], actions = [4, 1] }", "{ state = [0, 2], actions = [4, 1] }"), False, "two rules"),
        C("paper-row-on-wall", replace("{ state = [0, 2], action = 1, next_state = [0, 3]", "{ state = [1, 3], action = 1, next_state = [0, 3]"), False, "[1, 3]"),
        C("paper-next-on-wall", replace("next_state = [0, 3]", "next_state = [3, 3]"), False, "[3, 3]"),
        C("paper-row-nan", replace("true = 0.18", "true = nan"), False, "true"),
        C("paper-row-action", replace("action = 1, next_state", "action = 7, next_state"), False, "action"),
        C("epsilon-1.5", replace("epsilon = 0.3", "epsilon = 1.5"), False, "epsilon"),
        C("epsilon-nan", replace("epsilon = 0.3", "epsilon = nan"), False, "epsilon"),
        C("default-7", replace('default = "value_iteration"', "default = 7"), False, "default"),
        C("delta-1.5", replace('support = "observed"', 'support = "observed"\ndelta = 1.5'), False, "delta"),
        C("delta-nan", replace('support = "observed"', 'support = "observed"\ndelta = nan'), False, "delta"),
        C("lp-with-delta", replace('method = "closed_form"', 'method = "lp"\ndelta = 0.05'), False, "lp"),
        C("bounds-episodes-0", replace('support = "observed"', 'support = "observed"\nepisodes = 0'), False, "episodes"),
        C("bounds-records-cap", replace('support = "observed"', 'support = "observed"\nepisodes = 1000000000'), False, "limit"),
        C("weight-nan", replace('support = "observed"', 'support = "observed"\ntheorem1_target_weight = nan'), False, "theorem1_target_weight"),
        C("trials-1e9", replace("trials = 2", "trials = 1000000000"), False, "cap"),
        C("trials-0", replace("trials = 2", "trials = 0"), False, "trials"),
        C("episodes-negative", replace("episodes = 10", "episodes = -1"), False, "episodes"),
        C("episode-cells-cap", replace("episodes = 10", "episodes = 100000000"), False, "cap"),
        C("band-nan", replace("episodes = 10", "episodes = 10\nband = nan"), False, "band"),
        C("methods-unknown", replace("episodes = 10", 'episodes = 10\nmethods = ["sarsa"]'), False, "sarsa"),
        C("lr-exponent", lambda b: b + "\n[learning.q]\nlr_exponent = 0.3\n", False, "lr_exponent"),
        C("horizon-inf", lambda b: b + "\n[learning.ucb]\nhorizon = inf\n", False, "horizon"),
        C("grid-trials-cap", lambda b: b + "\n[learning.grid]\ntrials = 1000000000\n", False, "grid.trials"),
        C("terminal-on-wall", replace('step_reward = -1.0\n', 'step_reward = -1.0\nterminal = [[2, 3]]\n'), False, "terminal cell [2, 3]"),
        C("terminal-at-start", replace('step_reward = -1.0\n', 'step_reward = -1.0\nterminal = [[2, 0]]\n'), False, "start cell"),
        C("unknown-key", replace("gamma = 0.9", "gamma = 0.9\ngama = 0.9"), False, "unknown key 'gama'"),
        C("unknown-table", lambda b: b + "\n[bonds]\ndelta = 0.1\n", False, "unknown key 'bonds'"),
        C("wrong-type", replace("gamma = 0.9", 'gamma = "high"'), False, "gamma"),
        C("missing-scenario", "seed = 0\n", False, "scenario"),
        C("empty-file", "", False, "scenario"),
        C("toml-syntax", replace("gamma = 0.9", "gamma = = 0.9"), False, "not valid TOML"),
        C("non-utf8-byte", BASE_CONFIG.encode().replace(b'name = "fuzz"', b'name = "fu\xffzz"'), False, "not UTF-8"),
        C("latin1-comment", ("# caf\xe9\n" + BASE_CONFIG).encode("latin-1"), False, "line 1"),
        C("utf16", BASE_CONFIG.encode("utf-16"), False, "UTF-16"),
        C("gzip", gzip.compress(BASE_CONFIG.encode()), False, "gzip"),
        C("NUL", BASE_CONFIG.replace("seed = 0", "seed = 0\x00"), False, "NUL"),
        C("extends-missing", 'extends = "no-such-config"\n', False, "no-such-config"),
        C("extends-not-string", "extends = 3\n", False, "extends"),
        C("mujoco-wind-on-wall", 'extends = "mujoco-wind"\n[[mujoco.wind]]\ncell = [2, 3]\nstorm_probability = [0.5, 0.5]\n', False, "not a free cell"),
        C("mujoco-cell-size-inf", 'extends = "mujoco-wind"\n[mujoco]\ncell_size = inf\n', False, "cell_size"),
        C("bounds-support-radius-0", 'extends = "mujoco-wind"\n[bounds]\nsupport_radius = 0\n', False, "support_radius"),
        C("mujoco-damping-nan", 'extends = "mujoco-wind"\n[mujoco]\ndamping = nan\n', False, "damping"),
    ]
    return cases


def _read_only_dir() -> Path | None:
    """A folder no one may write in, for this user: /sys for root, else a chmod 555 folder."""
    for cand in (Path("/sys"),):
        if cand.is_dir():
            try:
                fd, p = tempfile.mkstemp(dir=cand)
            except OSError:
                return cand
            os.close(fd)
            os.unlink(p)
    if os.geteuid() != 0:
        d = Path(tempfile.mkdtemp())
        d.chmod(0o555)
        return d
    return None


def _cli_cases() -> list[Case]:
    def data(tmp: Path) -> str:
        return str(_write(tmp / "data.csv", csv_text()))

    def bounds(*extra: str, config: str = "paper-reward"):
        return lambda tmp: ["bounds", config, "--dataset", data(tmp), *extra]

    def collect(*extra: str, config: str = "paper-reward", out: Callable[[Path], str] | None = None):
        return lambda tmp: ["collect", config, "--out", out(tmp) if out else str(tmp / "c.csv"), "--episodes", "2", "--episode-length", "5", *extra]

    def a_file(tmp: Path) -> str:
        return str(_write(tmp / "a-file", "x"))

    def under_file(tmp: Path) -> str:
        return str(Path(a_file(tmp)) / "out.csv")

    def read_only(tmp: Path) -> str:
        d = _read_only_dir()
        if d is None:
            pytest.skip("no read-only folder for this user")
        return str(d / "causalnav-fuzz" / "out.csv")

    L = cli_case
    cases = [L("help", ["--help"], True), L("bounds-help", ["bounds", "--help"], True)]
    for v in ("1.5", "0", "1", "-1", "nan", "inf", "abc", "0_05", "", "1e-400"):
        cases.append(L(f"bounds-delta-{v or 'empty'}", bounds("--delta", v), False, "--delta"))
    for v in ("-0.1", "0.26", "nan", "inf", "abc", "", "1/4"):
        cases.append(L(f"bounds-floor-{v or 'empty'}", bounds("--behaviour-floor", v), False, "--behaviour-floor"))
    cases += [
        L("bounds-floor-0.05-finite", bounds("--behaviour-floor", "0.05", "--delta", "0.05"), True),
        L("bounds-floor-plug-in-contradicted", bounds("--behaviour-floor", "0.25", "--delta", "none"), False, "(on the command line: --behaviour-floor and --delta)"),
        L("bounds-delta-0.05", bounds("--delta", "0.05"), True),
        L("bounds-delta-none", bounds("--delta", "none"), True),
        # (A good `--method lp` run is left out: the LP takes about a minute on a loaded CI machine.)
        L("bounds-lp-delta", bounds("--method", "lp", "--delta", "0.05"), False, "--method lp"),
        L("bounds-lp-config-delta", bounds("--method", "lp", config="__wind2__"), False, "bounds.delta"),
        L("bounds-method-unknown", bounds("--method", "simplex"), False, "--method"),
        L("bounds-support-unknown", bounds("--support", "everything"), False, "--support"),
        L("bounds-no-dataset", ["bounds", "paper-reward"], False, "--dataset"),
        L("bounds-unknown-config", bounds(config="no-such-config"), False, "no-such-config"),
        L("bounds-config-is-dir", lambda tmp: ["bounds", str(tmp), "--dataset", data(tmp)], False, "config"),
        L("bounds-out-json", lambda tmp: [*bounds()(tmp), "--out", str(tmp / "r" / "report.json")], True),
        L("bounds-out-dir", lambda tmp: [*bounds()(tmp), "--out", str(tmp)], False, "is a folder"),
        L("bounds-out-under-file", lambda tmp: [*bounds()(tmp), "--out", under_file(tmp)], False, "which is a file"),
        L("bounds-out-empty", lambda tmp: [*bounds()(tmp), "--out", ""], False, "--out is empty"),
        L("bounds-out-read-only", lambda tmp: [*bounds()(tmp), "--out", read_only(tmp)], False, "cannot write"),
        L("collect", collect(), True),
        L("collect-seed", collect("--seed", "5"), True),
        L("collect-independent", collect("--mode", "independent"), True),
        L("collect-seed-negative", collect("--seed", "-1"), False, "--seed"),
        L("collect-seed-text", collect("--seed", "one"), False, "--seed"),
        L("collect-episodes-0", lambda tmp: ["collect", "paper-reward", "--out", str(tmp / "c.csv"), "--episodes", "0"], False, "--episodes"),
        L("collect-episodes-negative", lambda tmp: ["collect", "paper-reward", "--out", str(tmp / "c.csv"), "--episodes", "-3"], False, "--episodes"),
        L("collect-episodes-text", lambda tmp: ["collect", "paper-reward", "--out", str(tmp / "c.csv"), "--episodes", "many"], False, "--episodes"),
        L("collect-episode-length-0", lambda tmp: ["collect", "paper-reward", "--out", str(tmp / "c.csv"), "--episode-length", "0"], False, "--episode-length"),
        L("collect-records-cap", lambda tmp: ["collect", "paper-reward", "--out", str(tmp / "c.csv"), "--episodes", "100000000", "--episode-length", "50"], False, "limit"),
        L("collect-no-out", ["collect", "paper-reward", "--episodes", "2"], False, "--out is required"),
        L("collect-out-dir", collect(out=lambda tmp: str(tmp)), False, "is a folder"),
        L("collect-out-slash", collect(out=lambda tmp: str(tmp / "new") + "/"), False, "path separator"),
        L("collect-out-under-file", collect(out=under_file), False, "which is a file"),
        L("collect-out-empty", collect(out=lambda tmp: ""), False, "--out is empty"),
        L("collect-out-read-only", collect(out=read_only), False, "cannot write"),
        L("collect-mode-unknown", collect("--mode", "random"), False, "--mode"),
        L("collect-source-mujoco-no-table", collect("--source", "mujoco"), False, "[mujoco]"),
        L("collect-dataset-id-csv", collect("--dataset-id", "x/y-v0"), False, "--format minari"),
        L("collect-minari-out-nonempty", lambda tmp: ["collect", "paper-reward", "--format", "minari", "--out", str(tmp), "--episodes", "2", "--dataset-id", "fuzz/x-v0"] if _write(tmp / "keep.txt", "x") else [], False, "not empty", needs="minari"),
        L("collect-minari-out-file", lambda tmp: ["collect", "paper-reward", "--format", "minari", "--out", a_file(tmp), "--episodes", "2"], False, "is a file", needs="minari"),
        L("collect-minari-bad-id", lambda tmp: ["collect", "paper-reward", "--format", "minari", "--out", str(tmp / "m"), "--episodes", "2", "--dataset-id", "bad id!"], False, "dataset id", needs="minari"),
        L("collect-minari", lambda tmp: ["collect", "paper-reward", "--format", "minari", "--out", str(tmp / "m"), "--episodes", "2"], True, needs="minari"),
        L("reproduce-seed-negative", lambda tmp: ["reproduce", "--seed", "-1", "--out", str(tmp / "r")], False, "--seed"),
        L("reproduce-trials-0", lambda tmp: ["reproduce", "--trials", "0", "--out", str(tmp / "r")], False, "--trials"),
        L("reproduce-trials-1e9", lambda tmp: ["reproduce", "--trials", "1000000000", "--out", str(tmp / "r")], False, "cap"),
        L("reproduce-episodes-0", lambda tmp: ["reproduce", "--episodes", "0", "--out", str(tmp / "r")], False, "--episodes"),
        L("reproduce-workers-0", lambda tmp: ["reproduce", "--workers", "0", "--out", str(tmp / "r")], False, "--workers"),
        L("reproduce-out-file", lambda tmp: ["reproduce", "--out", a_file(tmp)], False, "is a file"),
        L("reproduce-out-under-file", lambda tmp: ["reproduce", "--out", under_file(tmp)], False, "which is a file"),
        L("reproduce-out-empty", ["reproduce", "--out", ""], False, "--out is empty"),
        L("reproduce-out-read-only", lambda tmp: ["reproduce", "--out", str(Path(read_only(tmp)).parent)], False, "cannot write"),
        L("reproduce-unknown-config", lambda tmp: ["reproduce", "--config", "no-such-config", "--out", str(tmp / "r")], False, "no-such-config"),
        L("run-seed-negative", lambda tmp: ["run", "mujoco-wind", "--seed", "-1", "--out", str(tmp / "r")], False, "--seed"),
        L("run-out-file", lambda tmp: ["run", "mujoco-wind", "--out", a_file(tmp)], False, "is a file"),
        L("run-no-mujoco", lambda tmp: ["run", "paper-reward", "--out", str(tmp / "r")], False, "[mujoco]"),
        L("tables-lp-config-delta", ["tables", "--config", "mujoco-wind", "--method", "lp"], False, "--method lp"),
        L("tables-unknown-config", ["tables", "--config", "no-such-config"], False, "no-such-config"),
        L("no-command", [], False, "COMMAND"),
        L("unknown-command", ["fly"], False, "invalid choice"),
        L("unknown-flag", ["tables", "--colour"], False, "--colour"),
    ]
    return cases


def _minari_cases() -> list[Case]:
    def make_dataset(kind: str):
        def make(tmp: Path) -> Path:
            import gymnasium as gym

            from causalnav.experiments.config import load_run_config
            from causalnav.sim.minari_io import Episode, cell_observation_space, write_minari
            from causalnav.tabular.scenario import build_model

            arena = build_model(load_run_config("paper-reward").scenario).arena
            s = [arena.state_index(c) for c in ((2, 0), (2, 1), (2, 2))]
            obs, space, rewards = np.array(s), cell_observation_space(arena), np.array([-1.0, -1.0])
            if kind == "box3":
                obs, space = np.zeros((3, 3)), gym.spaces.Box(-10, 10, (3,), dtype=np.float64)
            elif kind == "discrete5":
                space = gym.spaces.Discrete(5)
            elif kind == "outside":
                obs, space = np.array([[2.0, 0.0], [2.0, 1.0], [7.0, 1.0]]), gym.spaces.Box(-10, 10, (2,), dtype=np.float64)
            elif kind == "positions":
                obs, space = np.array([[2.02, -0.01], [1.97, 1.03], [2.0, 2.0]]), gym.spaces.Box(-10, 10, (2,), dtype=np.float64)
            elif kind == "reward":
                rewards = np.array([-1.0, 3.0])
            ep = Episode(observations=obs, actions=np.array([0, 0]), rewards=rewards, terminations=np.array([False, False]),
                         truncations=np.array([False, True]), contexts=np.array([0, 1]))
            return write_minari(tmp / "m", [ep], dataset_id="fuzz/m-v0", observation_space=space, description="fuzz")

        return make

    def case(id, kind, ok, expect="", extra=()):
        return Case(id, "minari", lambda tmp: ["bounds", "paper-reward", "--dataset", str(make_dataset(kind)(tmp)), *extra], ok, expect, "minari")

    def metadata_garbage(tmp: Path) -> list[str]:
        (tmp / "m" / "data").mkdir(parents=True)
        _write(tmp / "m" / "data" / "metadata.json", "{not json")
        return ["bounds", "paper-reward", "--dataset", str(tmp / "m")]

    return [
        case("cells", "cells", True),
        case("cells-compare-context", "cells", True, extra=("--compare-context",)),
        case("positions", "positions", True),
        case("box3", "box3", False, "Box"),
        case("discrete5", "discrete5", False, "Discrete(5)"),
        case("outside", "outside", False, "episode 0, observation 2"),
        case("reward", "reward", False, "episode 0, step 1"),
        Case("metadata-garbage", "minari", metadata_garbage, False, "cannot be read as a Minari dataset", "minari"),
        Case("by-id", "minari", lambda tmp: ["bounds", "paper-reward", "--dataset", _by_id(tmp, make_dataset("cells"))], True, "", "minari"),
        Case("unknown-id", "minari", lambda tmp: ["bounds", "paper-reward", "--dataset", "fuzz/none-v0"], False, "does not exist", "minari"),
    ]


def _by_id(tmp: Path, make) -> str:
    root = Path(os.environ["MINARI_DATASETS_PATH"])
    src = make(tmp)
    (root / "fuzz").mkdir(parents=True, exist_ok=True)
    src.rename(root / "fuzz" / "m-v0")
    return "fuzz/m-v0"


CASES = _dataset_cases() + _config_cases() + _cli_cases() + _minari_cases()


# --------------------------------------------------------------------------- the test

SPECIAL_CONFIGS = {
    "__terminal__": 'extends = "paper-reward"\n[scenario]\nterminal = [[1, 1]]\n',
    "__wind2__": 'extends = "paper-reward"\n[bounds]\ndelta = 0.05\nsupport_radius = 2\nsupport_radius_at = "wind_cells"\n[mujoco]\n'
                 '[[mujoco.wind]]\ncell = [4, 2]\nstorm_probability = [0.5, 0.5]\n',
}


def test_enough_cases_in_every_category():
    counts = {c: sum(1 for k in CASES if k.category == c) for c in ("dataset", "config", "cli", "minari")}
    assert sum(counts.values()) >= 150 and min(counts.values()) >= 10, counts
    assert len({(k.category, k.id) for k in CASES}) == len(CASES), "case ids repeat"


@pytest.mark.parametrize("case", CASES, ids=[f"{c.category}:{c.id}" for c in CASES])
def test_input(case: Case, tmp_path: Path, capsys, monkeypatch):
    if case.needs == "minari":
        pytest.importorskip("minari")
        pytest.importorskip("h5py")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari-root"))
    monkeypatch.chdir(tmp_path)
    argv = case.make(tmp_path)
    for i, a in enumerate(argv):
        if a in SPECIAL_CONFIGS:
            argv[i] = str(_write(tmp_path / f"{a.strip('_')}.toml", SPECIAL_CONFIGS[a]))
    code = main(argv)  # an exception here is the traceback the user would have seen
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if case.ok:
        assert code == 0, f"rejected a good input: {err}"
    else:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2, f"exit code {code} for a bad input; stderr: {err}"
        assert len(lines) == 1, f"expected one line, got {len(lines)}: {err}"
        assert case.expect.lower() in lines[0].lower(), f"{case.expect!r} not in: {lines[0]}"
        if case.category == "config":
            assert "fuzz.toml" in lines[0], f"the config file is not named: {lines[0]}"
        if case.category == "dataset":
            named = argv[argv.index("--dataset") + 1]
            assert named in lines[0], f"the dataset {named} is not named: {lines[0]}"
