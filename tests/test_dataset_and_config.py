"""Dataset files and run configs: round trips, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest
from tests_support import renames_into

from causalnav.configio import ConfigError
from causalnav.experiments.config import load_run_config
from causalnav.resources import shipped_configs
from causalnav.tabular.dataset import DatasetError, load_dataset, write_dataset
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.scenario import build_model

HEADER = "x,y,action,next_x,next_y,reward\n"


@pytest.fixture(scope="module")
def scenario():
    return build_model(load_run_config("paper-reward").scenario)


def test_dataset_round_trip(tmp_path, scenario, monkeypatch):
    cfg = load_run_config("paper-reward")
    pi = demonstrator_policy(scenario, cfg.demonstrator)
    recs = collect(scenario, pi, episodes=20, episode_length=30, rng=np.random.default_rng(0))
    renamed = renames_into(monkeypatch)
    path = write_dataset(tmp_path / "demo.csv", recs, scenario.arena)
    back = load_dataset(path, scenario.arena, reward_values=scenario.model.reward_values)
    for field in ("state", "action", "next_state", "reward", "episode"):
        np.testing.assert_array_equal(getattr(back, field), getattr(recs, field))
    assert renamed == [path] and not list(tmp_path.glob(".*tmp"))  # written whole, then renamed into place


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("", "empty"),
        (HEADER, "no records"),
        ("x,y,action,next_x,next_y\n0,0,1,0,1\n", "lacks column"),
        ("x,y,action,next_x,next_y,reward,context\n0,0,1,0,1,-1,1\n", "unknown column 'context'"),
        (HEADER + "0,0,1,0,1,-1\n0,0,5,0,1,-1\n", r"line 3: field 'action' is 5"),
        (HEADER + "0,0,1,0,1,nan\n", r"line 2: field 'reward'.*finite"),
        (HEADER + "0,0,1,0,1\n", "line 2 has 5 fields"),
        (HEADER + "2,3,1,2,4,-1\n", r"line 2: fields x, y = \[2, 3\] is not a free cell"),
        (HEADER + "0,0,1,0,9,-1\n", r"next_x, next_y = \[0, 9\]"),
        (HEADER + "0,0.5,1,0,1,-1\n", "field 'y' is '0.5'"),
        (HEADER + "0,0,1,0,1,7\n", r"line 2: reward 7.0 is not in the reward alphabet \[.*\] of the config \(1 such record\); fix"),
        (HEADER + "0,0,1,0,1,7\n0,0,1,0,1,1e9\n", r"line 2: reward 7.0 .* \(2 such records\)"),
    ],
)
def test_bad_dataset_names_what_is_wrong(tmp_path, scenario, body, message):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(DatasetError, match=message):
        load_dataset(path, scenario.arena, reward_values=scenario.model.reward_values)


def test_missing_dataset_file(tmp_path, scenario):
    with pytest.raises(DatasetError, match="does not exist"):
        load_dataset(tmp_path / "nope.csv", scenario.arena)


def _write_config(tmp_path, text):
    path = tmp_path / "c.toml"
    base = (shipped_configs() / "paper-reward.toml").read_text()
    path.write_text(text(base))
    return path


def test_unknown_key_is_named(tmp_path):
    path = _write_config(tmp_path, lambda b: b.replace("[bounds]\n", "[bounds]\nmethd = 'lp'\n"))
    with pytest.raises(ConfigError, match=r"bounds: unknown key 'methd'"):
        load_run_config(path)


def test_wrong_value_is_named(tmp_path):
    path = _write_config(tmp_path, lambda b: b.replace('method = "closed_form"', 'method = "simplex"'))
    with pytest.raises(ConfigError, match=r"bounds.method: 'simplex' is not allowed"):
        load_run_config(path)
    path = _write_config(tmp_path, lambda b: b.replace("context_prior = [0.2, 0.8]", "context_prior = [0.2, 0.9]"))
    with pytest.raises(ConfigError, match="context_prior must be a probability vector"):
        load_run_config(path)


def test_inconsistent_config_is_caught(tmp_path):
    path = _write_config(tmp_path, lambda b: b.replace("hit_probability = [0.6, 0.1]", "hit_probability = [0.6]"))
    with pytest.raises(ConfigError, match="hit_probability has 1 entries but there are 2 contexts"):
        load_run_config(path)


def test_unknown_config_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="paper-reward"):
        load_run_config("no-such-config")


def test_a_missing_path_never_runs_the_shipped_config_of_its_name(tmp_path, monkeypatch):
    """A bare name (with or without .toml) means a shipped config; a path with a folder means the user's file, and a
    missing one is an error that says how to run the shipped namesake, not a quiet run of it."""
    from causalnav.experiments.sweep import resolve_sweep_path

    monkeypatch.chdir(tmp_path)
    base = load_run_config("paper-reward")
    assert load_run_config("paper-reward.toml") == base
    for missing in (tmp_path / "my-runs" / "paper-reward.toml", "my-runs/paper-reward", "./paper-reward.toml"):
        with pytest.raises(ConfigError, match=r"^no config file .*paper-reward(\.toml)? \(a path, so the shipped file of that "
                                              r"name is not used: run it by its bare name, paper-reward\)$"):
            load_run_config(missing)
    with pytest.raises(ConfigError, match=r"^no config file my-runs/variant; shipped configs: \["):
        load_run_config("my-runs/variant")
    assert resolve_sweep_path("sweep-wind-data").name == "sweep-wind-data.toml"
    with pytest.raises(ConfigError, match=r"^no sweep file elsewhere/sweep-wind-data.toml \(a path"):
        resolve_sweep_path("elsewhere/sweep-wind-data.toml")


def test_extends_finds_a_sibling_with_or_without_its_toml_ending(tmp_path):
    (tmp_path / "base.toml").write_text('extends = "paper-reward"\n[learning]\ntrials = 3\n')
    for parent in ("base", "base.toml"):
        (tmp_path / "child.toml").write_text(f'extends = "{parent}"\n[learning]\nepisodes = 7\n')
        child = load_run_config(tmp_path / "child.toml")
        assert (child.learning.trials, child.learning.episodes) == (3, 7)


def test_extends_overrides_only_what_it_gives(tmp_path):
    path = tmp_path / "variant.toml"
    path.write_text('extends = "paper-reward"\n[learning.ucb]\nrunning_minimum = false\n')
    variant, base = load_run_config(path), load_run_config("paper-reward")
    assert variant.learning.ucb.running_minimum is False
    assert variant.learning.ucb.bonus_scale == base.learning.ucb.bonus_scale
    assert variant.scenario == base.scenario and variant.demonstrator == base.demonstrator


def test_extends_cycle_and_bad_override_are_named(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        load_run_config(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('extends = "paper-reward"\n[bounds]\nsuport = "global"\n')
    with pytest.raises(ConfigError, match="unknown key 'suport'"):
        load_run_config(tmp_path / "c.toml")


def test_bounds_config_refuses_bad_values_naming_the_key():
    from causalnav.bounds.config import MAX_RECORDS, BoundsConfig

    with pytest.raises(ValueError, match=r"^bounds.support_radius needs bounds.method = 'closed_form'$"):
        BoundsConfig(method="lp", support_radius=2)
    with pytest.raises(ValueError, match=r"^bounds.theorem1_target_weight must be positive$"):
        BoundsConfig(theorem1_target_weight=0.0)
    with pytest.raises(ValueError, match=r"^bounds.episodes x bounds.episode_length = .* records, over the limit"):
        BoundsConfig(episodes=MAX_RECORDS // 2, episode_length=3)
    assert BoundsConfig(episodes=MAX_RECORDS // 2, episode_length=2).episodes == MAX_RECORDS // 2


def test_collect_never_overwrites_a_dataset_and_writes_the_format_its_name_says(tmp_path, capsys):
    import gzip

    from causalnav.cli import main

    plain, packed = tmp_path / "demo.csv", tmp_path / "demo.csv.gz"
    for path in (plain, packed):
        assert main(["collect", "paper-reward", "--out", str(path), "--episodes", "5", "--seed", "1"]) == 0
    assert gzip.decompress(packed.read_bytes()) == plain.read_bytes()  # the same records, compressed
    before = plain.read_bytes()
    assert main(["collect", "paper-transition", "--out", str(plain), "--episodes", "5"]) == 2
    assert "exists; a dataset is never overwritten" in capsys.readouterr().err and plain.read_bytes() == before
    assert main(["collect", "paper-reward", "--out", str(tmp_path / "demo.parquet"), "--episodes", "5"]) == 2
    assert "give a name ending in .csv, or .csv.gz" in capsys.readouterr().err and not (tmp_path / "demo.parquet").exists()
    assert main(["collect", "paper-reward", "--format", "minari", "--out", str(plain), "--episodes", "5"]) == 2
    assert "is a file; a Minari dataset is a folder" in capsys.readouterr().err and plain.read_bytes() == before
    # The compressed dataset reads back as the plain one.
    arena = build_model(load_run_config("paper-reward").scenario).arena
    a, b = load_dataset(plain, arena), load_dataset(packed, arena)
    for field in ("state", "action", "next_state", "reward"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_declarations_that_do_not_fit_the_arena_are_named_before_any_record_is_read(tmp_path, scenario):
    path = tmp_path / "d.csv"
    path.write_text(HEADER + "2,0,1,2,1,-1\n")
    S = scenario.arena.n_states
    with pytest.raises(ValueError, match=rf"^terminal has shape \(3,\), but the arena has {S} states: give one flag per state, shape \({S},\)$"):
        load_dataset(path, scenario.arena, terminal=np.zeros(3, bool))
    with pytest.raises(ValueError, match=rf"^support has shape \(3, 3\), but the arena has {S} states and 4 actions: give shape \({S}, {S}\) or"):
        load_dataset(path, scenario.arena, support=np.ones((3, 3), bool))
    assert len(load_dataset(path, scenario.arena, terminal=np.zeros(S, bool), support=np.ones((S, 4, S), bool))) == 1
