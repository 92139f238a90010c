"""A run folder's earlier results are kept: a run with other inputs copies them aside before it writes, a run that
would leave another study's results beside its own is refused, and the same run again only resumes."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from causalnav.errors import UserError
from causalnav.experiments.reproduce import reproduce
from causalnav.experiments.runfolder import INPUTS_NAME, SUPERSEDED, claim_run_folder, differences

TINY = dict(trials=1, episodes=20, workers=1, show_progress=False, rerun=False)


@pytest.fixture(scope="module")
def reward_run(tmp_path_factory):
    """One tiny paper-reward run, made once; each test works on its own copy."""
    folder = tmp_path_factory.mktemp("reward-run")
    reproduce(["paper-reward"], out=folder, log=lambda _: None, **TINY)
    return folder


def _copy_of(run, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(run, out)
    return out


def _files(folder):
    """Every file below ``folder`` but the kept copies, with its bytes."""
    out = {}
    for root, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if d != SUPERSEDED]
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = open(p, "rb").read()
    return out


def test_the_same_run_again_resumes_and_keeps_no_copy(reward_run, tmp_path):
    tmp_path = _copy_of(reward_run, tmp_path)
    logs = []
    first = _files(tmp_path)
    reproduce(["paper-reward"], out=tmp_path, log=logs.append, **TINY)
    assert not (tmp_path / SUPERSEDED).exists()
    assert not any("held a run with other inputs" in m for m in logs)
    again = _files(tmp_path)
    for name in first:
        if name.startswith("trials"):
            assert again[name] == first[name], name  # reused, not recomputed


def test_other_inputs_keep_the_earlier_run_whole_and_reuse_its_unchanged_trials(reward_run, tmp_path):
    tmp_path = _copy_of(reward_run, tmp_path)
    before = _files(tmp_path)
    trial = next(n for n in before if n.startswith("trials") and n.endswith("trial-000.npz"))
    inode = os.stat(tmp_path / trial).st_ino
    logs = []
    reproduce(["paper-reward"], out=tmp_path, log=logs.append, **{**TINY, "trials": 2})
    (kept,) = (tmp_path / SUPERSEDED).iterdir()
    assert _files(kept) == before  # every earlier file, byte for byte
    notice = next(m for m in logs if "held a run with other inputs" in m)
    assert "configs.reward.learning.trials: 1 -> 2" in notice and str(kept) in notice
    after = json.loads((tmp_path / "summary.json").read_text())
    assert after["scenarios"]["reward"]["trials"] == 2
    assert json.loads((kept / "summary.json").read_text())["scenarios"]["reward"]["trials"] == 1
    # Trial 0's inputs did not change: its file is the same file, not a recomputed one.
    assert os.stat(tmp_path / trial).st_ino == inode
    assert json.loads((tmp_path / INPUTS_NAME).read_text())["inputs"]["configs"]["reward"]["learning"]["trials"] == 2
    # A second change keeps a second copy, of the folder's own files only (not of the first copy).
    second_before = _files(tmp_path)
    claim_run_folder(tmp_path, command="reproduce", studies=["reward"], inputs={"changed": True}, log=lambda _: None)
    second = [k for k in (tmp_path / SUPERSEDED).iterdir() if k != kept]
    assert len(second) == 1 and _files(second[0]) == second_before and not (second[0] / SUPERSEDED).exists()


def test_a_run_that_leaves_out_a_study_or_is_another_command_is_refused_and_writes_nothing(reward_run, tmp_path):
    tmp_path = _copy_of(reward_run, tmp_path)
    before = _files(tmp_path)
    with pytest.raises(UserError, match=r"holds a `reproduce` run of reward \(run-inputs.json\); this run leaves out reward"):
        reproduce(["paper-transition"], out=tmp_path, log=lambda _: None, **TINY)
    with pytest.raises(UserError, match=r"holds a `reproduce` run of reward .*this is a `sweep` run: give another --out"):
        claim_run_folder(tmp_path, command="sweep", studies=["sweep-wind-data"], inputs={})
    with pytest.raises(UserError, match=r"holds a `reproduce` run of reward .*this is a `reproduce --tune` run"):
        claim_run_folder(tmp_path, command="reproduce --tune", studies=["reward"], inputs={})  # the same study
    assert _files(tmp_path) == before and not (tmp_path / SUPERSEDED).exists()


def test_more_studies_in_the_same_folder_keep_the_earlier_and_add_to_it(reward_run, tmp_path):
    tmp_path = _copy_of(reward_run, tmp_path)
    summary = reproduce(["paper-reward", "paper-transition"], out=tmp_path, log=lambda _: None, **TINY)
    assert set(summary["scenarios"]) == {"reward", "transition"}
    assert len(list((tmp_path / SUPERSEDED).iterdir())) == 1


def test_a_folder_without_recorded_inputs_is_kept_before_it_is_written(tmp_path):
    (tmp_path / "summary.json").write_text('{"from": "an older causalnav"}')
    (tmp_path / "trials").mkdir()
    (tmp_path / "trials" / "x.npz").write_bytes(b"old")
    logs = []
    kept = claim_run_folder(tmp_path, command="reproduce", studies=["reward"], inputs={"a": 1}, log=logs.append)
    assert _files(kept) == {"summary.json": b'{"from": "an older causalnav"}', os.path.join("trials", "x.npz"): b"old"}
    assert "did not record its inputs" in logs[0]
    # An empty folder, or the lock alone, holds nothing to keep.
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / ".lock").write_text("")
    assert claim_run_folder(fresh, command="reproduce", studies=["reward"], inputs={"a": 1}) is None
    assert claim_run_folder(fresh, command="reproduce", studies=["reward"], inputs={"a": 1}) is None


def test_a_kept_copy_survives_the_new_run_rewriting_its_files(tmp_path):
    """Hard links share bytes, so the copy is only safe because results are replaced by a rename: check that."""
    from causalnav.atomicio import atomic_save_npz, atomic_write_json

    atomic_write_json(tmp_path / "summary.json", {"run": 1})
    atomic_save_npz(tmp_path / "trials" / "t.npz", x=np.arange(3))
    kept = claim_run_folder(tmp_path, command="reproduce", studies=["reward"], inputs={"run": 1})
    atomic_write_json(tmp_path / "summary.json", {"run": 2})
    atomic_save_npz(tmp_path / "trials" / "t.npz", x=np.arange(5))
    assert json.loads((kept / "summary.json").read_text()) == {"run": 1}
    with np.load(kept / "trials" / "t.npz") as z:
        np.testing.assert_array_equal(z["x"], np.arange(3))


def test_differences_name_the_changed_paths():
    old = {"configs": {"reward": {"learning": {"trials": 1, "methods": ["q"]}, "seed": 0}}}
    new = {"configs": {"reward": {"learning": {"trials": 2, "methods": ["q"]}, "seed": 3}}}
    assert differences(old, new) == ["configs.reward.learning.trials: 1 -> 2", "configs.reward.seed: 0 -> 3"]
    assert differences({"a": 1}, {"b": 1}) == ["a: 1 -> '(absent)'", "b: '(absent)' -> 1"]
    assert differences({"x": list(range(10))}, {"x": list(range(10))}) == []
    assert len(differences({str(k): k for k in range(10)}, {str(k): -k - 1 for k in range(10)})) == 4


def test_a_resumed_run_names_why_its_trial_files_are_recomputed(reward_run, tmp_path, capsys):
    """One input changed (the episodes): the folder's notice named it, but the trial runner's next line guessed
    'computed from other inputs, by an older causalnav (trial format 5 now) or are unreadable'. Each file now
    records its settings and trial format, so the line names the cause: here the changed setting, for every file."""
    tmp_path = _copy_of(reward_run, tmp_path)
    capsys.readouterr()
    reproduce(["paper-reward"], out=tmp_path, log=lambda _: None, **{**TINY, "episodes": 25})
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if "trial file(s)" in ln]
    n = len(list((tmp_path / SUPERSEDED).rglob("trial-*.npz")))
    assert n > 0 and f"{n} trial file(s) in the run folder are recomputed: {n} computed from other inputs (episodes: 20 -> 25)" in line
    assert "older causalnav" not in line and "unreadable" not in line and " or " not in line


def test_each_cause_of_a_stale_trial_file_is_named_apart(tmp_path):
    """Unreadable, another trial format, other settings, other bounds with the same settings, and a file from before
    trial files recorded their settings: each is told apart from what the file records."""
    import dataclasses

    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import FINGERPRINT_VERSION, MEASURE, run_trials, why_stale

    (run,) = prepare(["paper-reward"], trials=1, episodes=10, seed=None)
    (spec,) = make_specs(run, ["q"], trials=1, purpose=MEASURE, out=tmp_path)
    run_trials([spec], workers=1, desc="", show_progress=False)
    path = tmp_path / "t.npz"

    def cause(change=None, **spec_changes):
        with np.load(spec.path) as z:
            arrays = {k: z[k] for k in z.files}
        if change is not None:
            change(arrays)
        np.savez(path, **arrays)
        other = dataclasses.replace(spec, **spec_changes)
        return why_stale(path, other, other.fingerprint())

    assert cause(episodes=12) == "computed from other inputs (episodes: 10 -> 12)"
    assert cause(q_lo=spec.q_lo - 1.0) == "computed from other causal bounds or another model (the same learner settings)"

    def older(a):
        a["trial_format"] = np.array(FINGERPRINT_VERSION - 1)
        a["fingerprint"] = np.array("from-an-older-format")

    assert cause(older) == f"written by an older causalnav (trial format {FINGERPRINT_VERSION - 1}; {FINGERPRINT_VERSION} now)"
    legacy = cause(lambda a: [a.pop("settings"), a.pop("trial_format")], episodes=12)
    assert legacy.startswith("written before trial files recorded their settings")
    path.write_bytes(b"not a zip file")
    assert why_stale(path, spec, spec.fingerprint()).startswith("unreadable")
    assert cause(lambda a: a.pop("values")).startswith("unreadable")  # its own fingerprint, a result array missing
