"""Minari datasets: the round trip reads back what was written, and a Minari dataset from the simulator gives the bounds its CSV gives."""

from __future__ import annotations

import json
import sys

import h5py  # noqa: F401  (the test extra installs Minari's hdf5 storage: a missing one must fail, not skip)
import minari
import numpy as np
import pytest

from causalnav.cli import main
from causalnav.experiments.config import load_run_config
from causalnav.experiments.dataset_io import collect_demonstrator, load_records, write_collection
from causalnav.tabular.dataset import DatasetError
from causalnav.tabular.scenario import build_model

FIELDS = ("state", "action", "next_state", "reward", "terminated", "truncated")


def _same_records(a, b) -> None:
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("mode", ["trajectories", "independent"])
def test_tabular_round_trip_reads_back_what_was_written(tmp_path, mode):
    config = load_run_config("paper-reward")
    scenario = build_model(config.scenario)
    col = collect_demonstrator(config, scenario, source="tabular", episodes=40 if mode == "trajectories" else 10, episode_length=20, mode=mode, seed=3)
    write_collection(tmp_path / "ds", col, config, scenario, fmt="minari", dataset_id="test/paper-reward-v0")
    back = load_records(str(tmp_path / "ds"), config, scenario, with_context=True)
    assert back.source == "minari"
    # Minari stores episode after episode (an independent draw is an episode of its own).
    order_w = np.lexsort((np.arange(len(col.records)), col.records.episode))
    _same_records(back.records, type(col.records)(**{f: getattr(col.records, f)[order_w] for f in (*FIELDS, "episode")}))
    np.testing.assert_array_equal(back.contexts, col.contexts[order_w])
    # The loader ignores the context unless asked.
    assert load_records(str(tmp_path / "ds"), config, scenario).contexts is None


@pytest.fixture(scope="module")
def wind_config(tmp_path_factory):
    # A storm gust during a sideways move from a wind cell carries the robot diagonally (two
    # moves); the declared support must allow that there (mujoco-wind declares radius 2 there).
    path = tmp_path_factory.mktemp("cfg") / "wind2.toml"
    path.write_text('extends = "mujoco-wind"\n[bounds]\nsupport_radius = 2\n')
    return path


def test_minari_from_the_simulator_and_its_csv_give_the_same_bounds(tmp_path, wind_config, capsys):
    config = load_run_config(wind_config)
    scenario = build_model(config.scenario)
    col = collect_demonstrator(config, scenario, source="mujoco", episodes=60, episode_length=20, mode="trajectories", seed=1)
    assert col.start_obs.shape == (len(col.records), 4)  # the PointArena-v1 observation [x, y, vx, vy]
    write_collection(tmp_path / "demo.csv", col, config, scenario, fmt="csv", dataset_id="")
    write_collection(tmp_path / "demo-minari", col, config, scenario, fmt="minari", dataset_id="test/wind-v0")

    # The positions written lift back to the cells of the records.
    back = load_records(str(tmp_path / "demo-minari"), config, scenario, with_context=True)
    order = np.lexsort((np.arange(len(col.records)), col.records.episode))
    _same_records(back.records, type(col.records)(**{f: getattr(col.records, f)[order] for f in (*FIELDS, "episode")}))
    np.testing.assert_array_equal(back.contexts, col.contexts[order])

    reports = []
    for ds in ("demo.csv", "demo-minari"):
        assert main(["bounds", str(wind_config), "--dataset", str(tmp_path / ds), "--json"]) == 0
        r = json.loads(capsys.readouterr().out)
        assert r.pop("dataset")["records"] == len(col.records)
        reports.append(r)
    assert reports[0] == reports[1]
    lo, hi = reports[0]["value_bounds"]
    assert np.isfinite([lo, hi]).all() and lo <= hi


def test_the_declared_support_rejects_what_the_physics_does_beyond_it(tmp_path, wind_config):
    """A storm turns a sideways move from a wind cell into a diagonal one; a config declaring radius 1 there rejects it."""
    narrow_path = tmp_path / "wind1.toml"
    narrow_path.write_text('extends = "mujoco-wind"\n[bounds]\nsupport_radius = 1\n')
    narrow = load_run_config(narrow_path)
    wide = load_run_config(wind_config)
    scenario = build_model(wide.scenario)
    col = collect_demonstrator(wide, scenario, source="mujoco", episodes=200, episode_length=20, mode="trajectories", seed=1)
    write_collection(tmp_path / "d.csv", col, wide, scenario, fmt="csv", dataset_id="")
    d = np.abs(np.array(scenario.arena.cells)[col.records.state] - np.array(scenario.arena.cells)[col.records.next_state]).sum(1)
    assert (d > 1).any(), "no diagonal gust in 200 seeded episodes: the sample no longer shows the effect"
    with pytest.raises(DatasetError, match="leaves the declared support"):
        load_records(str(tmp_path / "d.csv"), narrow, scenario)


def test_context_only_in_infos_and_documented(tmp_path):
    config = load_run_config("paper-reward")
    scenario = build_model(config.scenario)
    col = collect_demonstrator(config, scenario, source="tabular", episodes=5, episode_length=10, mode="trajectories", seed=0)
    write_collection(tmp_path / "ds", col, config, scenario, fmt="minari", dataset_id="test/p-v0")
    write_collection(tmp_path / "d.csv", col, config, scenario, fmt="csv", dataset_id="")
    ds = minari.MinariDataset(tmp_path / "ds" / "data")
    ep = next(ds.iterate_episodes())
    assert set(ep.infos) == {"context"} and len(ep.infos["context"]) == len(ep.rewards) + 1
    assert "ground truth for evaluation" in json.loads((tmp_path / "ds" / "data" / "metadata.json").read_text())["description"]
    assert "context" not in (tmp_path / "d.csv").read_text().splitlines()[0]


def test_missing_minari_names_the_extra(tmp_path, monkeypatch):
    from causalnav.sim.minari_io import MinariNotInstalled, read_minari

    (tmp_path / "ds" / "data").mkdir(parents=True)
    (tmp_path / "ds" / "data" / "metadata.json").write_text("{}")
    monkeypatch.setitem(sys.modules, "minari", None)  # `import minari` now raises ImportError
    arena = build_model(load_run_config("paper-reward").scenario).arena
    with pytest.raises(MinariNotInstalled, match=r'pip install "causalnav\[minari\]"'):
        read_minari(tmp_path / "ds", arena)


def test_a_csv_file_given_as_a_minari_dataset_is_named_as_a_file(tmp_path):
    from causalnav.sim.minari_io import read_minari

    arena = build_model(load_run_config("paper-reward").scenario).arena
    csv_file = tmp_path / "demo.csv"
    csv_file.write_text("x,y,action,next_x,next_y,reward\n2,0,1,2,1,-1\n")
    with pytest.raises(DatasetError, match=r"demo.csv is a file, not a Minari dataset .*dataset.load_dataset$"):
        read_minari(csv_file, arena)
    with pytest.raises(DatasetError, match="no such dataset file, Minari dataset folder, or local Minari dataset id"):
        read_minari(tmp_path / "absent", arena)
