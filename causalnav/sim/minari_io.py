"""Minari datasets in and out: demonstrator episodes written with the hidden context only in ``infos``, and read back as cell records.

Layout written (Minari's own: per episode ``observations`` (T + 1), ``actions``,
``rewards``, ``terminations``, ``truncations`` (T each) and ``infos`` (T + 1, as Minari's
``DataCollector`` writes them: the reset's info, then one per step)):

- observations: the cell's state index (``Discrete(S)``, as ``causalnav/PointArenaGrid-v1``
  observes) for data from the tabular model; or, for data from the MuJoCo simulator, the
  ``causalnav/PointArena-v1`` observation ``[x, y, vx, vy]`` (metres, m/s; float64, so that
  lifting the positions reads back exactly the cells written);
- actions: the macro-action, ``Discrete(4)``, 0-based (paper action - 1: up, right, down, left);
- ``infos["context"]``: the hidden context ``u``; entry ``t + 1`` is the context of step
  ``t`` and entry 0 repeats entry 1. It is **ground truth for evaluation only**: the learner
  must not see it, and :func:`read_minari` ignores it unless asked (``with_context=True``,
  ``causalnav bounds --compare-context``).

Reading accepts either observation kind; continuous positions (the first two entries of a
``Box`` observation of shape (2,) or (4,)) are lifted to cells by the discretiser's rule
(:func:`causalnav.sim.discretise.states_of`, cell ``round(position / cell_size)``). The
records then go through the same checks as a CSV file
(:func:`causalnav.tabular.dataset.validate_records`), each error naming the episode and step.

``minari`` is an optional dependency (``pip install "causalnav[minari]"``), imported only here
and only when a Minari dataset is read or written.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from causalnav.sim.discretise import states_of
from causalnav.tabular.arena import Arena
from causalnav.tabular.dataset import DatasetError, validate_records
from causalnav.tabular.demonstrator import Transitions

INSTALL_HINT = 'pip install "causalnav[minari]"'
CONTEXT_NOTE = (
    "infos['context'] is the hidden context u (entry t + 1: the context of step t; entry 0 repeats entry 1). "
    "It is ground truth for evaluation only: a learner must not see it, and causalnav's loader ignores it "
    "unless asked to compare with it (causalnav bounds --compare-context)."
)


class MinariNotInstalled(DatasetError):
    """The optional ``minari`` package (with its ``hdf5`` extra) is missing."""


def _minari(for_what: str):
    try:
        import minari  # noqa: F401
        from minari.data_collector.episode_buffer import EpisodeBuffer
        from minari.dataset._storages import hdf5_storage  # noqa: F401  (h5py and pillow)
        from minari.dataset.minari_dataset import MinariDataset
        from minari.dataset.minari_storage import MinariStorage
    except ImportError as exc:
        raise MinariNotInstalled(f"{for_what} needs the minari package ({exc.name or exc} is missing): {INSTALL_HINT}") from None
    return minari, EpisodeBuffer, MinariDataset, MinariStorage


def check_dataset_id(dataset_id: str) -> None:
    """Minari's id syntax ``(namespace/)name-v(version)``, checked before any work; a :class:`DatasetError` otherwise."""
    _minari("writing a Minari dataset")
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise DatasetError(f"--dataset-id {dataset_id!r} is not a Minari dataset id: give (namespace/)name-v(version), such as causalnav/my-robot-v0") from None


def minari_root() -> Path:
    """Where Minari keeps local datasets: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets`` (Minari's own rule)."""
    env = os.environ.get("MINARI_DATASETS_PATH")
    return Path(env) if env else Path.home() / ".minari" / "datasets"


def minari_data_dir(spec: str | Path) -> Path | None:
    """The ``data`` folder of a Minari dataset given by path or by local dataset id, or ``None`` if ``spec`` names none.

    A path may be the dataset's folder (holding ``data/metadata.json``) or its ``data``
    folder; an id (``causalnav/paper-reward-v0``) is looked up under :func:`minari_root`.
    """
    p = Path(spec)
    for cand in (p / "data", p):
        if (cand / "metadata.json").is_file():
            return cand
    if p.exists() or p.is_absolute():
        return None
    cand = minari_root() / str(spec) / "data"
    return cand if (cand / "metadata.json").is_file() else None


# ----------------------------------------------------------------------------- writing


@dataclass(frozen=True)
class Episode:
    """One episode in Minari's layout: ``observations`` (T + 1, ...), ``actions``, ``rewards``,
    ``terminations``, ``truncations`` (T,) and the hidden ``contexts`` (T,)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    contexts: np.ndarray


def _episode_rows(records: Transitions) -> list[np.ndarray]:
    """Record indices per episode in time order; an independent record (episode -1) is an episode of its own."""
    ep = np.asarray(records.episode)
    order = np.argsort(ep, kind="stable")  # records of one episode are in time order already
    out: list[np.ndarray] = []
    e_sorted = ep[order]
    for e in np.unique(e_sorted):
        rows = order[e_sorted == e]
        out.extend([np.array([r]) for r in rows] if e < 0 else [rows])
    return out


def episodes_from_records(records: Transitions, contexts: np.ndarray, *, start_obs: np.ndarray | None = None, end_obs: np.ndarray | None = None) -> list[Episode]:
    """Split records into Minari episodes.

    Args:
        records: context-free records; ``terminated`` / ``truncated`` must be known.
        contexts: the hidden context of each record, shape (N,).
        start_obs, end_obs: the observation at the start and end of each record, shape (N, D);
            default: the state indices (``s`` and ``s'``).

    Raises:
        ValueError: an episode whose records do not chain (``end`` of one is not the ``start`` of the next).
    """
    if records.terminated is None or records.truncated is None:
        raise ValueError("records need terminated and truncated flags to be written as Minari episodes")
    start = records.state if start_obs is None else start_obs
    end = records.next_state if end_obs is None else end_obs
    out = []
    for rows in _episode_rows(records):
        if len(rows) > 1 and not np.array_equal(start[rows[1:]], end[rows[:-1]]):
            raise ValueError(f"episode {int(records.episode[rows[0]])}: its records do not chain (one step does not start where the last ended)")
        obs = np.concatenate([start[rows[:1]], end[rows]])
        out.append(Episode(observations=obs, actions=np.asarray(records.action[rows], dtype=np.int64), rewards=np.asarray(records.reward[rows], dtype=float),
                           terminations=np.asarray(records.terminated[rows], dtype=bool), truncations=np.asarray(records.truncated[rows], dtype=bool),
                           contexts=np.asarray(contexts[rows], dtype=np.int64)))
    return out


def cell_observation_space(arena: Arena):
    import gymnasium as gym

    return gym.spaces.Discrete(arena.n_states)


def position_observation_space(arena: Arena, cell_size: float, max_speed: float):
    """``causalnav/PointArena-v1``'s observation space ``[x, y, vx, vy]``, in float64."""
    import gymnasium as gym

    lo = np.array([-0.5 * cell_size, -0.5 * cell_size, -max_speed, -max_speed])
    hi = np.array([(arena.width - 0.5) * cell_size, (arena.height - 0.5) * cell_size, max_speed, max_speed])
    return gym.spaces.Box(lo, hi, dtype=np.float64)


def write_minari(
    out: str | Path,
    episodes: list[Episode],
    *,
    dataset_id: str,
    observation_space: Any,
    description: str,
    extra_metadata: dict[str, Any] | None = None,
) -> Path:
    """Write episodes as a Minari dataset folder ``out`` (``out/data/metadata.json`` and ``main_data.hdf5``).

    The folder appears whole or not at all (written beside it, then renamed), and an
    existing non-empty folder is never overwritten. Under :func:`minari_root`, at
    ``<root>/<dataset_id>``, ``minari.load_dataset(dataset_id)`` finds it.

    Raises:
        MinariNotInstalled: without the ``minari`` package.
        FileExistsError: ``out`` exists and is not an empty folder.
    """
    minari, EpisodeBuffer, _, MinariStorage = _minari("writing a Minari dataset")
    import gymnasium as gym
    from minari.dataset.minari_dataset import parse_dataset_id

    parse_dataset_id(dataset_id)  # ValueError on a malformed id, before any file is made
    out = Path(out).absolute()  # Minari's storage mis-joins relative paths
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} exists; a Minari dataset is never overwritten: remove it or choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    try:
        data = tmp / "data"
        storage = MinariStorage.new(data, observation_space=observation_space, action_space=gym.spaces.Discrete(4), data_format="hdf5")
        meta = {"dataset_id": dataset_id, "minari_version": minari.__version__, "description": description, "algorithm_name": "causalnav context-aware demonstrator"}
        meta.update(extra_metadata or {})
        storage.update_metadata(meta)
        buffers = []
        for k, ep in enumerate(episodes):
            ctx = np.concatenate([ep.contexts[:1], ep.contexts])
            buffers.append(EpisodeBuffer(id=k, observations=ep.observations, actions=ep.actions, rewards=ep.rewards.tolist(),
                                         terminations=ep.terminations.tolist(), truncations=ep.truncations.tolist(), infos={"context": ctx}))
        storage.update_episodes(buffers)
        os.chmod(tmp, 0o777 & ~_umask())
        if out.is_dir():
            out.rmdir()  # empty, checked above
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class MinariRecords:
    """A Minari dataset read as context-free records.

    Attributes:
        records: the lifted records (``terminated`` and ``truncated`` from the dataset).
        contexts: the hidden context of each record, shape (N,), only when asked for; else ``None``.
        dataset_id: the dataset's id. episodes: the number of episodes.
        observations: ``"cells"`` (state indices) or ``"positions"`` (lifted by the discretiser).
    """

    records: Transitions
    contexts: np.ndarray | None
    dataset_id: str
    episodes: int
    observations: Literal["cells", "positions"]


def read_minari(
    spec: str | Path,
    arena: Arena,
    *,
    cell_size: float = 1.0,
    reward_values: np.ndarray | None = None,
    terminal: np.ndarray | None = None,
    support: np.ndarray | None = None,
    support_radius: np.ndarray | int | None = None,
    with_context: bool = False,
    cell_size_given: bool = False,
) -> MinariRecords:
    """Read a Minari dataset (a folder or a local id) as records of ``arena``, validated like a CSV file.

    Args:
        cell_size: metres per cell, to lift continuous positions (the config's ``mujoco.cell_size``).
        reward_values, terminal, support, support_radius: as in :func:`causalnav.tabular.dataset.load_dataset`.
        with_context: also return ``infos["context"]`` per record (ground truth, for evaluation).
        cell_size_given: the user named the cell size (``--cell-size``): refused for a dataset of cell indices, where it
            would be silently unused.

    Raises:
        MinariNotInstalled: without the ``minari`` package.
        DatasetError: no such dataset, an unreadable one, a space that is not a cell or a
            position observation and ``Discrete(4)`` actions, a position outside the arena's
            free cells, or a record that fails the checks, naming the episode and step.
    """
    data = minari_data_dir(spec)
    if data is None and Path(spec).is_file():
        raise DatasetError(f"{spec} is a file, not a Minari dataset (a folder with data/metadata.json): read a CSV dataset "
                           "with causalnav.tabular.dataset.load_dataset")
    if data is None:
        raise DatasetError(f"{spec}: no such dataset file, Minari dataset folder, or local Minari dataset id (looked under {minari_root()})")
    name = str(spec)
    _, _, MinariDataset, _ = _minari(f"{name}: reading a Minari dataset")
    import gymnasium as gym

    try:
        ds = MinariDataset(data)
        episodes = list(ds.iterate_episodes())
        meta = json.loads((data / "metadata.json").read_text(encoding="utf-8"))
    except ImportError as exc:  # a storage format whose backend is missing (pyarrow for "arrow" datasets)
        raise MinariNotInstalled(f"{name}: reading this Minari dataset needs {exc.name or exc}: pip install \"minari[arrow]\" for arrow datasets") from None
    except (OSError, ValueError, KeyError, AssertionError, TypeError) as exc:
        raise DatasetError(f"{name}: cannot be read as a Minari dataset ({type(exc).__name__}: {exc})") from None
    obs_space, act_space = ds.observation_space, ds.action_space
    if not (isinstance(act_space, gym.spaces.Discrete) and act_space.n == 4 and int(act_space.start) == 0):
        raise DatasetError(f"{name}: actions are {act_space}; causalnav reads the four macro-actions, Discrete(4) (0 up, 1 right, 2 down, 3 left)")
    if isinstance(obs_space, gym.spaces.Discrete):
        kind = "cells"
        if cell_size_given:
            raise DatasetError(f"{name}: observations are cell indices ({obs_space}), not positions; --cell-size applies to "
                               "positions in metres: leave it out")
        if obs_space.n != arena.n_states or int(obs_space.start) != 0:
            raise DatasetError(f"{name}: observations are {obs_space} but the config's arena has {arena.n_states} free cells; "
                               "a Discrete observation must be the cell's state index (cells sorted by (y, x), bottom row first)")
    elif isinstance(obs_space, gym.spaces.Box) and obs_space.shape in ((2,), (4,)):
        kind = "positions"
        written = meta.get("causalnav_cell_size")
        if written is not None and not np.isclose(float(written), cell_size):
            raise DatasetError(f"{name}: the dataset was written with cell_size {written} m but it is read with cell_size {cell_size} m (the config's mujoco.cell_size, or --cell-size)")
    else:
        raise DatasetError(f"{name}: observations are {obs_space}; causalnav reads a cell index (Discrete(S)) or positions (Box of shape (2,) or (4,), [x, y, ...] in metres)")
    if not episodes:
        raise DatasetError(f"{name}: the dataset has no episodes")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("s", "a", "s2", "r", "e", "term", "trunc", "u", "step")}
    for ep in episodes:
        where = f"{name}: episode {ep.id}"
        obs = np.asarray(ep.observations)
        T = len(ep.rewards)
        if T == 0:
            continue
        if len(obs) != T + 1 or len(ep.actions) != T or len(ep.terminations) != T or len(ep.truncations) != T:
            raise DatasetError(f"{where}: {len(obs)} observations, {len(ep.actions)} actions and {T} rewards; Minari's layout has T + 1 observations and T of the rest")
        if kind == "cells":
            st = obs.astype(np.int64).reshape(-1)
            if (st < 0).any() or (st >= arena.n_states).any() or not np.array_equal(st, obs.reshape(-1)):
                t = int(np.flatnonzero((st < 0) | (st >= arena.n_states) | (st != obs.reshape(-1)))[0])
                raise DatasetError(f"{where}, observation {t}: {obs.reshape(-1)[t]!r} is not a state index 0..{arena.n_states - 1}")
        else:
            pos = obs.reshape(T + 1, -1)[:, :2].astype(float)
            if not np.isfinite(pos).all():
                raise DatasetError(f"{where}: an observation's position is not finite")
            try:
                st = states_of(arena, pos, cell_size)
            except ValueError as exc:
                t = int(np.flatnonzero(~_in_free_cells(arena, pos, cell_size))[0])
                raise DatasetError(f"{where}, observation {t}: {exc}") from None
        r = np.asarray(ep.rewards, dtype=float)
        if not np.isfinite(r).all():
            t = int(np.flatnonzero(~np.isfinite(r))[0])
            raise DatasetError(f"{where}, step {t}: reward {r[t]!r}; rewards must be finite")
        cols["s"].append(st[:-1]), cols["s2"].append(st[1:]), cols["a"].append(np.asarray(ep.actions, dtype=np.int64).reshape(-1))
        cols["r"].append(r), cols["e"].append(np.full(T, ep.id)), cols["step"].append(np.arange(T))
        cols["term"].append(np.asarray(ep.terminations, dtype=bool)), cols["trunc"].append(np.asarray(ep.truncations, dtype=bool))
        if with_context:
            infos = ep.infos or {}
            if "context" not in infos:
                raise DatasetError(f"{where}: infos has no 'context' entry to compare with; drop --compare-context")
            u = np.asarray(infos["context"]).reshape(-1)
            if len(u) != T + 1:
                raise DatasetError(f"{where}: infos['context'] has {len(u)} entries; expected T + 1 = {T + 1}")
            cols["u"].append(u[1:].astype(np.int64))
    if not cols["s"]:
        raise DatasetError(f"{name}: every episode is empty")
    cat = {k: np.concatenate(v) if v else None for k, v in cols.items()}
    if (cat["a"] < 0).any() or (cat["a"] > 3).any():
        i = int(np.flatnonzero((cat["a"] < 0) | (cat["a"] > 3))[0])
        raise DatasetError(f"{name}: episode {cat['e'][i]}, step {cat['step'][i]}: action {cat['a'][i]} is not 0-3")
    recs = Transitions(state=cat["s"], action=cat["a"], next_state=cat["s2"], reward=cat["r"], episode=cat["e"], terminated=cat["term"], truncated=cat["trunc"])
    validate_records(recs, arena, reward_values=reward_values, terminal=terminal, support=support, support_radius=support_radius,
                     where=lambda i: f"{name}: episode {cat['e'][i]}, step {cat['step'][i]}")
    return MinariRecords(records=recs, contexts=cat["u"] if with_context else None, dataset_id=str(meta.get("dataset_id", name)),
                         episodes=len(episodes), observations=kind)


def _in_free_cells(arena: Arena, pos: np.ndarray, cell_size: float) -> np.ndarray:
    cells = np.round(pos / cell_size).astype(int)
    return np.array([arena.is_free((int(x), int(y))) for x, y in cells])
