"""The trial runner: a fingerprint that changes with every input, environment seeds paired across methods,
truncated trial files recomputed, and the bounds command's one-line errors."""

from __future__ import annotations

import copy
import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest
from test_agents import chain_mdp

from causalnav.agents import METHODS, QLearningHyper, UCBQHyper
from causalnav.experiments import trials as trials_module
from causalnav.experiments.seeds import TUNE as _TUNE
from causalnav.experiments.trials import MEASURE as _MEASURE
from causalnav.experiments.trials import TabularEnvFactory, TrialSpec, load_finished, run_trial, run_trials
from causalnav.tabular.model import ContextualMDP, learner_optimum

SPEC_INPUTS = [f.name for f in dataclasses.fields(TrialSpec) if f.name != "path"]


def _base_inputs(model: ContextualMDP | None = None, method: str = "q") -> dict:
    model = model or chain_mdp(stochastic_reward=True)
    Q = learner_optimum(model).Q
    from causalnav.agents import learner

    kind = learner(method).hyper_type
    hyper = QLearningHyper(epsilon=0.2, lr_exponent=0.7) if kind is QLearningHyper else kind(bonus_scale=0.001, horizon=5.0)
    return dict(key="chain", method=method, trial=3, seed=11, purpose=_MEASURE, episodes=40, max_steps=20, hyper=hyper,
                model=model, env=TabularEnvFactory(model, 20), q_lo=Q - 1.0, q_hi=Q + 1.0, start_state=0, q_start=None)


def _perturb(value, rng: np.random.Generator):
    """A different value of the same kind (a changed array entry, a changed field, ...)."""
    if isinstance(value, bool) or isinstance(value, np.bool_):
        return not value
    if isinstance(value, (int, np.integer)):
        return value + 1
    if isinstance(value, float):
        return value * 0.5 + 0.01
    if isinstance(value, str):
        return {"per_episode": "per_step", "per_step": "per_episode"}.get(value, value + "x")
    if isinstance(value, np.ndarray):
        out = value.copy()
        idx = tuple(rng.integers(n) for n in out.shape)
        out[idx] = (not out[idx]) if out.dtype == bool else out[idx] + 0.125
        return out
    raise TypeError(type(value))


def _fp(inputs: dict) -> str:
    return TrialSpec(**inputs).fingerprint()


def _replace_unchecked(obj, **changes):
    """A copy of a frozen dataclass with fields changed, skipping its validation (the hash must not rely on it)."""
    out = copy.copy(obj)
    for k, v in changes.items():
        object.__setattr__(out, k, v)
    return out


def test_fingerprint_is_stable_and_changes_with_every_input_of_a_trial():
    rng = np.random.default_rng(0)
    base = _base_inputs()
    ref = _fp(base)
    assert _fp(copy.deepcopy(base)) == ref  # equal inputs, equal fingerprints
    assert set(SPEC_INPUTS) == set(base)  # every TrialSpec field but path is an input
    changed = {}
    for name in SPEC_INPUTS:
        value = base[name]
        if name == "model":
            for f in dataclasses.fields(ContextualMDP):
                changed[f"model.{f.name}"] = _fp({**base, "model": _replace_unchecked(value, **{f.name: _perturb(getattr(value, f.name), rng)})})
        elif name == "hyper":
            for f in dataclasses.fields(value):
                changed[f"hyper.{f.name}"] = _fp({**base, "hyper": _replace_unchecked(value, **{f.name: _perturb(getattr(value, f.name), rng)})})
            changed["hyper type"] = _fp({**base, "hyper": UCBQHyper()})
        elif name == "method":
            changed[name] = _fp({**base, "method": "cbc_q"})
        elif name == "purpose":
            changed[name] = _fp({**base, "purpose": _TUNE})
        elif name == "env":
            env = value
            changed["env.max_steps"] = _fp({**base, "env": TabularEnvFactory(env.model, env.max_steps + 1)})
            changed["env.model"] = _fp({**base, "env": TabularEnvFactory(_replace_unchecked(env.model, timing="per_episode"), env.max_steps)})
        elif name == "q_start":
            changed["q_start given"] = _fp({**base, "q_start": base["q_lo"]})
            changed["q_start changed"] = _fp({**base, "q_start": _perturb(base["q_lo"], rng)})
        else:
            changed[name] = _fp({**base, name: _perturb(value, rng)})
    same = [k for k, v in changed.items() if v == ref]
    assert not same, f"the fingerprint ignores {same}"
    assert "model.absorbing" in changed and "q_lo" in changed and "q_hi" in changed
    assert changed["q_start given"] != changed["q_start changed"]


def test_environment_seed_is_shared_by_the_methods_and_differs_between_trials(monkeypatch):
    """Trial k of every method meets the same environment stream (paired comparison); the agents' streams,
    and the streams of other trials and of tuning, differ."""
    base = _base_inputs()
    specs = {}
    for m in METHODS:
        kw = {**_base_inputs(method=m)}
        specs[m] = TrialSpec(**kw, path=None)
    env_seeds = {m: s.seeds()[0] for m, s in specs.items()}
    assert len(set(env_seeds.values())) == 1
    agent_draws = {m: s.seeds()[1].random() for m, s in specs.items()}
    assert len(set(agent_draws.values())) == len(METHODS)
    other_trial = TrialSpec(**{**base, "trial": base["trial"] + 1}, path=None)
    tuning = TrialSpec(**{**base, "purpose": _TUNE}, path=None)
    assert len({env_seeds["q"], other_trial.seeds()[0], tuning.seeds()[0]}) == 3

    # And run_trial hands that seed to the training loop, whatever the method.
    seen = {}

    def fake_train(env, agent, *, seed, episodes, **kw):
        seen[agent.name] = seed
        return SimpleNamespace(values=np.zeros(episodes), policy_values=np.zeros(episodes), lengths=np.zeros(episodes, int),
                               returns=np.zeros(episodes), policies=None, policy_episodes=None, contradictions=())

    monkeypatch.setattr(trials_module, "train", fake_train)
    for spec in specs.values():
        run_trial(spec)
    assert set(seen) == set(METHODS) and len(set(seen.values())) == 1
    assert seen["q"] == env_seeds["q"]


def _finished_spec(tmp_path) -> TrialSpec:
    kw = _base_inputs()
    return TrialSpec(**kw, path=str(tmp_path / "trial-000.npz"))


@pytest.mark.parametrize("cut", [0, 10, "half", -1])
def test_a_truncated_trial_file_is_recomputed(tmp_path, cut):
    spec = _finished_spec(tmp_path)
    (first,) = run_trials([spec], workers=1, desc="", show_progress=False)
    data = open(spec.path, "rb").read()
    n = {"half": len(data) // 2, -1: len(data) - 1}.get(cut, cut)
    open(spec.path, "wb").write(data[:n])
    assert load_finished(spec.path, spec.fingerprint()) is None
    (again,) = run_trials([spec], workers=1, desc="", show_progress=False)
    for k in ("values", "policy_values", "lengths"):
        np.testing.assert_array_equal(again[k], first[k])
    assert load_finished(spec.path, spec.fingerprint()) is not None  # rewritten whole


def test_finished_trials_are_reused_and_stale_ones_recomputed(tmp_path, monkeypatch):
    spec = _finished_spec(tmp_path)
    run_trials([spec], workers=1, desc="", show_progress=False)
    calls = []
    monkeypatch.setattr(trials_module, "run_trial", lambda s: calls.append(s) or {"values": np.zeros(1), "policy_values": np.zeros(1), "lengths": np.zeros(1)})
    reused = run_trials([spec], workers=1, desc="", show_progress=False)
    assert calls == [] and reused[0]["values"].shape == (spec.episodes,)
    # The same file under a model with other absorbing states is stale.
    model = spec.model
    moved = _replace_unchecked(model, absorbing=np.array([False, False, True, True]))
    kw = {**_base_inputs(), "model": moved}
    stale = TrialSpec(**kw, path=spec.path)
    run_trials([stale], workers=1, desc="", show_progress=False)
    # Workers get the spec without its path (this process writes the file): compare the inputs.
    assert [c.fingerprint() for c in calls] == [stale.fingerprint()] and calls[0].path is None


def _dataset(tmp_path):
    path = tmp_path / "tiny.csv"
    path.write_text("x,y,action,next_x,next_y,reward\n2,0,1,2,1,-1\n2,1,1,2,2,-1\n")
    return path


@pytest.mark.parametrize(
    "flags,named",
    [
        (["--delta", "1.5"], "--delta 1.5 must lie strictly between 0 and 1"),
        (["--delta", "0"], "--delta 0 must lie strictly between 0 and 1"),
        (["--method", "lp", "--delta", "0.05"], "--method lp gives plug-in bounds only"),
    ],
)
def test_bounds_command_rejects_bad_flags_in_one_line(tmp_path, capsys, flags, named):
    from causalnav.cli import main

    code = main(["bounds", "paper-reward", "--dataset", str(_dataset(tmp_path)), *flags])
    err = capsys.readouterr().err
    assert code == 2
    assert named in err and err.count("\n") == 1 and err.startswith("causalnav bounds: error: ")


def test_finite_sample_bounds_on_thin_data_warn_that_observed_support_is_an_assumption(tmp_path, capsys):
    """With --delta and support 'observed', pairs seen fewer than 30 times are named in a warning (the bounds assume
    their unseen outcomes impossible); global support, or plug-in bounds, give none."""
    from causalnav.cli import main

    data = str(_dataset(tmp_path))  # two records, at [2, 0] and [2, 1], both 'up'
    assert main(["bounds", "paper-reward", "--dataset", data, "--delta", "0.05", "--support", "observed"]) == 0
    err = capsys.readouterr().err
    assert ("2 observed pair(s) have fewer than 30 records (fewest: 1 at [2, 0], action 1), where an outcome of probability "
            f"0.1 goes unseen with probability {0.9 ** 30:.3f} or more; --support global drops the assumption") in err
    for flags in (["--delta", "0.05", "--support", "global"], ["--delta", "none", "--support", "observed"]):
        assert main(["bounds", "paper-reward", "--dataset", data, *flags]) == 0
        assert "support 'observed' assumes" not in capsys.readouterr().err


def test_bounds_command_accepts_a_valid_delta(tmp_path, capsys):
    """A valid --delta is taken, and every finite-sample interval contains the plug-in one of the same records; at a
    pair whose two outcomes were both seen, the finite-sample intervals are strictly wider."""
    from causalnav.cli import main

    data = tmp_path / "two-outcomes.csv"
    data.write_text("x,y,action,next_x,next_y,reward\n2,0,1,2,1,-1\n2,0,1,2,1,-1\n2,0,1,3,0,-1\n2,0,2,3,0,-1\n2,1,1,2,2,-1\n")
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--json"]) == 0
    plug_in = json.loads(capsys.readouterr().out)
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--json"]) == 0
    finite = json.loads(capsys.readouterr().out)
    (lo, hi), (lo_n, hi_n) = plug_in["value_bounds"], finite["value_bounds"]
    assert lo_n <= lo + 1e-9 and hi <= hi_n + 1e-9
    assert len(plug_in["pairs"]) == len(finite["pairs"]) > 0
    for a, b in zip(plug_in["pairs"], finite["pairs"], strict=True):
        assert (a["state"], a["action"]) == (b["state"], b["action"])
        assert b["reward"][0] <= a["reward"][0] <= a["reward"][1] <= b["reward"][1]
    a, b = (next(p for p in r["pairs"] if p["state"] == [2, 0] and p["action"] == 1) for r in (plug_in, finite))
    assert len(a["transitions"]) == len(b["transitions"]) == 2
    for t, u in zip(a["transitions"], b["transitions"], strict=True):
        assert t["next_state"] == u["next_state"]
        assert u["bounds"][0] < t["bounds"][0] <= t["bounds"][1] < u["bounds"][1]


def test_a_given_start_table_is_where_q_learning_starts():
    """The noise-floor diagnostic starts Q-learning at a given table: after one episode V_hat(s0) still shows it
    (every target is r + 0.9 * 50 > 40), where the plain start (Q = 0) cannot rise above the largest reward."""
    kw = {**_base_inputs(), "episodes": 1, "q_start": np.full((4, 4), 50.0)}
    out = run_trial(TrialSpec(**kw, path=None))
    assert out["values"][0] > 40.0
    plain = run_trial(TrialSpec(**{**kw, "q_start": None}, path=None))
    assert plain["values"][0] < 10.0


def test_progress_is_shown_by_default_and_counts_trials(tmp_path, capsys):
    spec = _finished_spec(tmp_path)
    run_trials([spec], workers=1, desc="chain trials")
    err = capsys.readouterr().err
    assert "chain trials" in err and "1/1" in err and "trial" in err.split("chain trials", 1)[1]
    run_trials([spec], workers=1, desc="again", show_progress=False)
    assert "again" not in capsys.readouterr().err


@pytest.mark.parametrize("episodes", [None, 20])
def test_the_unrecorded_pairs_warning_counts_what_the_report_lists(tmp_path, capsys, episodes):
    """The warning's counts are the report's ``unobserved_pairs``, in the singular where there is one."""
    import json
    import re

    from causalnav.cli import main

    if episodes is None:
        data = _dataset(tmp_path)
    else:
        data = tmp_path / "d.csv"
        assert main(["collect", "paper-reward", "--out", str(data), "--episodes", str(episodes)]) == 0
    out = tmp_path / "b.json"
    capsys.readouterr()
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--out", str(out)]) == 0
    unseen = json.loads(out.read_text())["unobserved_pairs"]
    err = capsys.readouterr().err
    m = re.search(r"warning: (\d+) \(state, action\) (pair has|pairs have) no record, at (\d+) (cell|cells) \(", err)
    assert m, err
    n_pairs, n_cells = len(unseen), len({(x, y) for x, y, _ in unseen})
    assert (int(m[1]), int(m[3])) == (n_pairs, n_cells) and n_pairs > 0
    assert (m[2] == "pair has") == (n_pairs == 1) and (m[4] == "cell") == (n_cells == 1)


def test_the_bounds_command_couples_outcomes_and_reports_the_uncoupled_interval(tmp_path, capsys):
    """``--couple-outcomes``: the JSON's value bounds are the coupled ones (plug-in: never wider than apart), beside them the
    uncoupled ones; on the paper's reward scenario, whose pairs never have both an uncertain reward and next state, the same."""
    import json

    from causalnav.cli import main

    data = tmp_path / "d.csv"
    assert main(["collect", "paper-reward", "--out", str(data), "--episodes", "200"]) == 0
    out = tmp_path / "b.json"
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--couple-outcomes", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    (lo, hi), (lo0, hi0) = report["value_bounds"], report["value_bounds_uncoupled"]
    assert lo0 - 1e-9 <= lo <= hi <= hi0 + 1e-9 and (lo, hi) == pytest.approx((lo0, hi0), abs=1e-8)
    assert "reward and next state coupled" in capsys.readouterr().out
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--couple-outcomes", "--method", "lp"]) == 2
    assert "couple_outcomes needs bounds.method = 'closed_form'" in capsys.readouterr().err


def test_the_seed_stream_tags_keep_their_values():
    # Every stored result was drawn with these tags: changing one silently changes the results of its job.
    from causalnav.experiments import seeds

    assert (seeds.TABULAR_DATA, seeds.COLLECT, seeds.MC_LIFT, seeds.SIM_DEMO, seeds.SIM_RECORDING, seeds.DATASIZE) == (1, 2, 1, 2, 3, 7)
    assert (seeds.MEASURE, seeds.TUNE, seeds.BOOTSTRAP, seeds.RECORDING) == (0, 1, 0xB007, 3142789971)


def test_bounds_of_a_mujoco_config_report_no_ground_truth_from_its_comparison_slips(tmp_path, capsys):
    """A MuJoCo config's tabular model is its [scenario] slips, kept for comparison, not the simulator: the naive policy's
    'true return' there would be a wrong number, so the report has none and says why; a tabular config keeps it."""
    from causalnav.cli import main

    data = str(_dataset(tmp_path))
    assert main(["bounds", "mujoco-wind", "--dataset", data, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["naive_policy_return_in_config_model"] is None
    assert main(["bounds", "mujoco-wind", "--dataset", data]) == 0
    assert "no tabular model of the simulator" in capsys.readouterr().out
    assert main(["bounds", "paper-reward", "--dataset", data, "--json"]) == 0
    assert isinstance(json.loads(capsys.readouterr().out)["naive_policy_return_in_config_model"], float)
