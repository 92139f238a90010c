"""The simulator run's stages 1-3 (Monte Carlo lifted model, demonstrator dataset, bounds), shared by ``run``, ``sweep`` and the floor study.

Each stage writes atomically into the folder it is given and is skipped there when its
inputs have not changed (a fingerprint) and its file is whole (the dataset: its record count
and hash in ``dataset.json``); :mod:`causalnav.experiments.simulate` is the
``causalnav run`` job that chains them with the learners.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_save_npz, atomic_write_json
from causalnav.configio import ConfigError, to_dict
from causalnav.experiments import seeds
from causalnav.experiments.arguments import progress_bar
from causalnav.experiments.bounds_stage import BoundsResult, bounds_from_data, records_data
from causalnav.experiments.config import RunConfig
from causalnav.experiments.trials import load_finished
from causalnav.tabular.dataset import load_dataset, write_dataset
from causalnav.tabular.demonstrator import demonstrator_policy


def recording_candidates(cfg: RunConfig) -> int:
    """Demonstrator episodes whose physics paths are kept: the recording shows ``simulate.rerun_episodes`` of them,
    chosen to include every context (keeping paths draws no random numbers)."""
    return 0 if cfg.simulate.rerun_episodes == 0 else max(cfg.simulate.rerun_episodes, 12)


def _fingerprint(obj: Any, *arrays: np.ndarray) -> str:
    h = hashlib.sha256(json.dumps(to_dict(obj), sort_keys=True, default=str).encode())
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:20]


def _mjcf_digest() -> str:
    """A hash of the robot's shipped MJCF (``assets/mjcf/point_robot.xml``), the physics the configs do not state."""
    from causalnav import resources
    from causalnav.sim.physics import ROBOT_MJCF

    return hashlib.sha256(resources.mjcf_asset(ROBOT_MJCF).read_bytes()).hexdigest()[:20]


def check_sim_config(cfg: RunConfig, name: str) -> None:
    """A config the simulator stages can run.

    Raises:
        ConfigError: no ``[mujoco]`` table, or bounds that are not from sampled data.
    """
    if cfg.mujoco is None:
        raise ConfigError(f"{name}: `causalnav run` needs a [mujoco] table (see runs/mujoco-wind.toml); for the tabular scenarios use `causalnav reproduce`")
    if cfg.bounds.data != "sampled":
        raise ConfigError(f"{name}: bounds.data must be 'sampled' for `causalnav run` (the demonstrator's data come from the simulator)")


@dataclass
class SimWorld:
    """The simulator of a run: the task rules, the physics and a batched stepper (built once per process)."""

    task: Any
    physics: Any
    stepper: Any

    @classmethod
    def build(cls, cfg: RunConfig, name: str) -> SimWorld:
        from causalnav.sim.macro import BatchStepper
        from causalnav.sim.physics import Physics
        from causalnav.sim.task import ArenaTask

        try:
            task = ArenaTask.build(cfg.scenario, cfg.mujoco)
        except ValueError as exc:
            raise ConfigError(f"{name}: {exc}") from None
        physics = Physics.build(task.arena, cfg.mujoco, goals=task.goals_by_name(), wind_cells=list(task.wind_of))
        return cls(task=task, physics=physics, stepper=BatchStepper(physics))


@dataclass(frozen=True)
class Lifted:
    """The Monte Carlo lifted model: the lifted scenario (ground truth) and its diagnostics."""

    scenario: Any
    counts: np.ndarray
    off_centre_rate: float
    calm_landing_rate: float
    fingerprint: str


def lift(cfg: RunConfig, world: SimWorld, out: Path, *, show_progress: bool, log: Callable[[str], None]) -> Lifted:
    """Stage 1: the Monte Carlo lifted model (ground truth for validation and the demonstrator's planning)."""
    from causalnav.sim.discretise import estimate_lifted_model, lifted_scenario

    rollouts = cfg.simulate.mc_rollouts
    # The robot's MJCF is an input too: a run folder made with another robot (its physics changed) must not resume on
    # its Monte Carlo model; the dataset, the bounds and the trials follow this fingerprint and the model.
    fp = _fingerprint({"scenario": cfg.scenario, "mujoco": cfg.mujoco, "rollouts": rollouts, "seed": cfg.seed, "v": 2,
                       "mjcf": _mjcf_digest()})
    path = out / "lifted_model.npz"
    # The trial runner's guarded reader: a truncated or stale file is recomputed, not fatal.
    z = load_finished(path, fp, keys=("counts", "off_centre_rate", "calm_landing_rate"))
    if z is not None:
        counts = z["counts"]
        _say_if_calm_moves_miss(float(z["calm_landing_rate"]), log)
        return Lifted(lifted_scenario(world.task, counts), counts, float(z["off_centre_rate"]), float(z["calm_landing_rate"]), fp)
    t = time.perf_counter()
    bar = progress_bar("Monte Carlo lifted model (contexts)", world.task.n_contexts, show=show_progress)
    lm = estimate_lifted_model(world.task, world.stepper, rollouts=rollouts, rng=np.random.default_rng([cfg.seed, seeds.MC_LIFT]),
                               progress=lambda d, n: bar.update())
    bar.close()
    atomic_save_npz(path, fingerprint=np.array(fp), counts=lm.counts, off_centre_rate=np.array(lm.off_centre_rate),
                    calm_landing_rate=np.array(lm.calm_landing_rate))
    log(f"lifted model: {rollouts} rollouts per (u, s, a) in {time.perf_counter() - t:.1f} s")
    _say_if_calm_moves_miss(lm.calm_landing_rate, log)
    return Lifted(lm.scenario, lm.counts, lm.off_centre_rate, lm.calm_landing_rate, fp)


#: Below this share of calm moves landing in their intended cell, the macro-actions are not the grid's moves.
CALM_LANDING_FLOOR = 0.99


def _say_if_calm_moves_miss(rate: float, log: Callable[[str], None]) -> None:
    """Warn when calm moves (from cells without wind) miss their intended cell: the lifted model is then not the arena's
    grid, and every number downstream (V*, the bounds, the learners) describes a robot that does not arrive."""
    if rate < CALM_LANDING_FLOOR:
        log(f"warning: only {100 * rate:.1f}% of calm moves (from cells without wind) land in the intended cell, so a "
            "macro-action does not reliably reach the next cell's centre: raise mujoco.move_time, mujoco.max_force or "
            "mujoco.servo_kp, or lower mujoco.damping or mujoco.breeze_std")


@dataclass(frozen=True)
class Demonstrations:
    """The demonstrator's dataset file and what was measured while collecting it."""

    path: Path
    policy: np.ndarray
    meta: dict[str, Any]
    collected: Any | None
    fingerprint: str


def collect(cfg: RunConfig, world: SimWorld, lifted: Lifted, out: Path, *, name: str, show_progress: bool,
            log: Callable[[str], None]) -> Demonstrations:
    """Stage 2: the context-aware demonstrator in the simulator, written as ``dataset.csv`` (and ``dataset.json``).

    Read back on a rerun when its fingerprint matches and the file is what ``dataset.json`` records; a file changed
    or damaged since is said in one line, kept in ``superseded/<UTC time>/`` and computed again.
    """
    try:
        policy = demonstrator_policy(lifted.scenario, cfg.demonstrator)
    except ValueError as exc:
        raise ConfigError(f"{name}: demonstrator: {exc}") from None
    b = cfg.bounds
    data_keys = {k: getattr(b, k) for k in ("collection", "episodes", "episode_length")}
    fp = _fingerprint({"fp": lifted.fingerprint, "demo": cfg.demonstrator, "data": data_keys,
                       "record_paths": recording_candidates(cfg)}, policy)
    ds_path, meta_path = out / "dataset.csv", out / "dataset.json"
    try:
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    except (OSError, ValueError):
        meta = {}
    if ds_path.is_file() and meta.get("fingerprint") == fp:
        problem = _changed_since_written(ds_path, meta)
        if problem is None:
            return Demonstrations(ds_path, policy, meta, None, fp)
        # The same inputs, so the run folder kept no copy: keep the file here before it is written again.
        from causalnav.experiments.runfolder import keep_copy

        kept = keep_copy(out, [Path(ds_path.name), Path(meta_path.name)])
        log(f"{ds_path} was changed or damaged since it was written ({problem}); it is kept in {kept} and the "
            "demonstrator's dataset is computed again")
    t = time.perf_counter()
    bar = progress_bar("demonstrator in the simulator (macro-step rounds)", b.episode_length if b.collection == "trajectories" else 1,
                       show=show_progress)
    collected = _run_demonstrator(cfg, world, policy, progress=lambda d, n: bar.update())
    bar.close()
    dt = time.perf_counter() - t
    write_dataset(ds_path, collected.records, world.task.arena)
    meta = {"fingerprint": fp, "records": len(collected.records), "sha256": _file_sha256(ds_path),
            "off_centre_rate": collected.off_centre_rate, "seconds": dt, "macro_steps_per_second": len(collected.records) / dt}
    atomic_write_json(meta_path, meta)
    log(f"demonstrator: {len(collected.records)} macro-steps in {dt:.1f} s ({meta['macro_steps_per_second']:.0f}/s through mujoco.rollout)")
    return Demonstrations(ds_path, policy, meta, collected, fp)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _changed_since_written(path: Path, meta: dict[str, Any]) -> str | None:
    """How the dataset file differs from what its metadata (``dataset.json``) recorded when it was written, or None.

    The stage's fingerprint says which inputs the file was made from, not that the file is still what was written:
    a file cut short or edited would otherwise be read back as the demonstrator's data (bounds from a part of them).
    Metadata from before the hash was recorded are checked by their record count alone.
    """
    data = path.read_bytes()
    records = max(0, sum(1 for ln in data.splitlines() if ln.strip() and not ln.lstrip().startswith(b"#")) - 1)  # less the header
    expected = meta.get("records")
    if isinstance(expected, int) and records != expected:
        return f"it holds {records} records, {path.with_suffix('.json').name} records {expected}"
    digest = meta.get("sha256")
    if isinstance(digest, str) and hashlib.sha256(data).hexdigest() != digest:
        return f"the same {records} records, but its sha256 is not the one {path.with_suffix('.json').name} records"
    return None


def _run_demonstrator(cfg: RunConfig, world: SimWorld, policy: np.ndarray, *, progress=None):
    """The demonstrator stage's episodes in the simulator, on its own seed stream (so a replay gives the same ones)."""
    from causalnav.sim.collect import collect_demonstrations

    b = cfg.bounds
    return collect_demonstrations(world.task, world.stepper, policy, episodes=b.episodes, episode_length=b.episode_length,
                                  mode=b.collection, rng=np.random.default_rng([cfg.seed, seeds.SIM_DEMO]),
                                  record_paths=recording_candidates(cfg), progress=progress)


def demonstrations_for_recording(cfg: RunConfig, world: SimWorld, demos: Demonstrations):
    """The demonstrator episodes a recording shows, with their physics paths: the dataset's own first episodes.

    A resumed run read the dataset back without its paths; it replays the demonstrator stage (the same seed stream,
    so the same episodes, a few seconds of simulation) rather than draw others, so the recording does not depend on
    whether the run was resumed. Independent draws have no episodes: a few are drawn on the recording's own stream.
    """
    from causalnav.sim.collect import collect_demonstrations

    if demos.collected is not None and demos.collected.paths:
        return demos.collected
    if cfg.bounds.collection == "trajectories" and recording_candidates(cfg) > 0:
        return _run_demonstrator(cfg, world, demos.policy)
    return collect_demonstrations(world.task, world.stepper, demos.policy, episodes=max(1, recording_candidates(cfg)),
                                  episode_length=cfg.bounds.episode_length, mode="trajectories",
                                  rng=np.random.default_rng([cfg.seed, seeds.SIM_RECORDING]), record_paths=recording_candidates(cfg))


def bound(cfg: RunConfig, world: SimWorld, lifted: Lifted, demos: Demonstrations, out: Path) -> tuple[BoundsResult, dict[str, Any], int]:
    """Stage 3: causal bounds from the dataset file, and their coverage of the MC interventional truth.

    Returns:
        the bounds, the coverage report, and the number of records.
    """
    from causalnav.experiments.dataset_io import declarations
    from causalnav.sim.discretise import bounds_coverage
    from causalnav.tabular.support import check_support

    model = lifted.scenario.model
    declared = declarations(cfg, lifted.scenario)
    # The Monte Carlo ground truth must respect the declared support too: a gust that carries the
    # robot further than the config assumes would make the bounds silently unsound.
    u, s, a, s2 = np.nonzero(lifted.counts)  # counts: (U, S, A, S)
    try:
        check_support(world.task.arena, s, a, s2, declared.support, radius=declared.support_radius,
                      where=lambda i: f"the Monte Carlo lifted model (context {int(u[i])})")
    except ValueError as exc:
        raise ConfigError(f"{cfg.scenario.name}: {exc}") from None
    recs = load_dataset(demos.path, world.task.arena, **declared.loader_kwargs())
    data = records_data(recs, model, outcomes=cfg.bounds.couple_outcomes)
    bres = bounds_from_data(cfg, lifted.scenario, demos.policy, data)
    coverage = bounds_coverage(model, bres.intervals, world.task.arena)
    iv, vb = bres.intervals, bres.values
    atomic_save_npz(out / "bounds.npz", r_lo=iv.r_lo, r_hi=iv.r_hi, p_lo=iv.p_lo, p_hi=iv.p_hi, V_lo=vb.V_lo, V_hi=vb.V_hi,
                    Q_lo=vb.Q_lo, Q_hi=vb.Q_hi, V_star=bres.optimum.V, Q_star=bres.optimum.Q)
    return bres, coverage, len(recs)


def stand_in_bounds(cfg: RunConfig, name: str, *, out: Path | None = None, show_progress: bool = False,
                    log: Callable[[str], None] = lambda msg: None) -> tuple[BoundsResult, int]:
    """Stages 1-3 (lifted model, demonstrator, bounds): the tabular stand-in for the simulator.

    The returned bounds' scenario is the Monte Carlo lifted model (the grid-level dynamics of
    the physics, which ``causalnav run --tune`` also learns in) and its bounds are the ones from
    the simulator's data, so a tabular study of a MuJoCo config studies its world, not the
    ``[scenario]`` slips that the config keeps only for comparison.

    Args:
        out: the folder the stages write into and resume from; None: a scratch folder, removed after.

    Returns:
        the bounds stage's result and the number of records its data hold.
    """
    import tempfile
    from contextlib import nullcontext

    check_sim_config(cfg, name)
    world = SimWorld.build(cfg, name)
    with (tempfile.TemporaryDirectory(prefix="causalnav-stand-in-") if out is None else nullcontext(out)) as folder:
        folder = Path(folder)
        lifted = lift(cfg, world, folder, show_progress=show_progress, log=log)
        demos = collect(cfg, world, lifted, folder, name=name, show_progress=show_progress, log=log)
        bres, _coverage, records = bound(cfg, world, lifted, demos, folder)
    return bres, records
