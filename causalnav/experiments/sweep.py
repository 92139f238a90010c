"""``causalnav sweep SWEEP.toml``: one study over a grid of config values, as one tidy table and its plots.

A sweep file names base configs, the grid (any config key by its dotted path, an array
of tables by index: ``scenario.gamma``, ``mujoco.wind[0].storm_force``,
``bounds.episodes``), keys set at every point, the learners and the trials::

    configs = ["paper-transition"]          # base configs: shipped names or paths (beside this file first)
    methods = ["q", "cbc_q"]                # default: each config's learning.methods
    trials = 10                             # per learner and grid point; default: learning.trials

    [set]                                   # the same at every point
    "bounds.data" = "sampled"

    [grid]                                  # one axis per key: every combination is a point
    "bounds.episodes" = [30, 100, 300]

    [[linked]]                              # an axis moving several keys together
    name = "wind"                           # its column in the table and its x axis
    values = [0.0, 1.0]
    keys = { "scenario.slips[0].success_probability" = [[1.0, 1.0], [0.7, 0.05]] }

Every point's config is validated like any config (errors name the key). Stages, each
resumable with the same ``--out``:

1. the points: each point's bounds stage (a tabular config: :func:`~causalnav.experiments.bounds_stage.compute_bounds`;
   a MuJoCo config: the simulator run's lifted model, demonstrator and bounds), cached in
   ``points/<id>/point.npz`` with a fingerprint of the point's resolved config;
2. the trials, through the shared trial runner (``trials/<id>/<method>/trial-NNN.npz``);
3. ``results.csv`` and ``results.parquet``: one row per trial with every swept parameter,
   the seed, the trial index and every per-trial metric of :data:`~causalnav.experiments.scoring.TRIAL_METRICS`,
   beside the point's ``V*(s0)`` and causal value bounds;
4. ``sweep-metrics.png`` (each metric against each swept parameter per learner, 95 %
   intervals) and, for each causal learner with its baseline, ``sweep-advantage-<base>-vs-<causal>.png``
   (the paired per-trial difference, 95 % intervals).

Seeds: a trial's seeds are the trial runner's (the scenario key, the point's ``seed``
and the trial index), so a point equal to a base config repeats that config's
``reproduce`` (or ``run``) trials exactly, and the table does not depend on the backend
or the number of workers. Points that differ only in a swept value share their seeds
(common random numbers); sweep ``seed`` to draw fresh datasets and trials.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import hashlib
import itertools
import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.atomicio import atomic_save_npz, atomic_write_json, atomic_write_text
from causalnav.configio import ConfigError, from_dict, to_dict
from causalnav.errors import UserError
from causalnav.experiments.backends import Backend, run_tasks, session
from causalnav.experiments.config import RunConfig, config_beside, config_name, load_config_data, load_toml_file, scenario_key
from causalnav.experiments.plots import POOLED
from causalnav.experiments.runfolder import claim_run_folder
from causalnav.experiments.scoring import HIGHER_IS_BETTER, TRIAL_METRICS, mean_band, trial_metrics
from causalnav.experiments.trials import FINGERPRINT_VERSION, MEASURE, SimEnvFactory, TabularEnvFactory, TrialSpec, run_trials
from causalnav.tabular.model import ContextualMDP

#: Bumped when a point's cached bounds could differ for the same config.
POINT_VERSION = 1
#: A sweep above this many trials is refused: every trial's curves are held in memory.
MAX_SWEEP_TRIALS = 1_000_000
#: Keys that only matter for sampled data: sweeping them with ``bounds.data = "exact"`` would change nothing.
SAMPLED_ONLY = ("bounds.episodes", "bounds.episode_length", "bounds.collection", "bounds.delta")


# ---------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class LinkedAxis:
    """An axis that moves several config keys together (one value of each per step)."""

    name: str
    """Its column in the table and its x axis in the plots."""
    values: tuple[Any, ...]
    """What the table and the plots show at each step (numbers or strings)."""
    keys: Any
    """Dotted config key -> its value at each step (a list as long as ``values``)."""


@dataclass(frozen=True)
class SweepConfig:
    """A sweep file (see the module docstring)."""

    configs: tuple[str, ...]
    """Base configs: shipped names or TOML paths (a path is looked up beside the sweep file first)."""
    methods: tuple[str, ...] | None = None
    """Learners to run (registry names); absent: each config's ``learning.methods``."""
    trials: int | None = None
    """Trials per learner and grid point; absent: each config's ``learning.trials``."""
    set: Any = field(default_factory=dict)
    """Dotted config key -> value, the same at every point."""
    grid: Any = field(default_factory=dict)
    """Dotted config key -> the list of its values (one axis each)."""
    linked: tuple[LinkedAxis, ...] = ()
    """Axes that move several keys together."""
    description: str = ""
    """What the sweep asks, in words."""

    def __post_init__(self) -> None:
        if not self.configs:
            raise ValueError("configs must name at least one base config")
        if self.trials is not None and self.trials < 1:
            raise ValueError(f"trials must be positive, got {self.trials}")
        for table in ("set", "grid"):
            if not isinstance(getattr(self, table), dict):
                raise ValueError(f"{table} must be a table of dotted config keys")
        for key, values in self.grid.items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"grid.{_quote(key)}: expected a non-empty list of values, got {values!r}")
        for j, ax in enumerate(self.linked):
            if not ax.values:
                raise ValueError(f"linked[{j}] ({ax.name}): values must not be empty")
            if not isinstance(ax.keys, dict) or not ax.keys:
                raise ValueError(f"linked[{j}] ({ax.name}): keys must be a table of dotted config keys")
            for key, vals in ax.keys.items():
                if not isinstance(vals, list) or len(vals) != len(ax.values):
                    raise ValueError(f"linked[{j}] ({ax.name}).keys.{_quote(key)}: expected a list of {len(ax.values)} values "
                                     f"(one per entry of values), got {vals!r}")


def _quote(key: str) -> str:
    return f'"{key}"' if "." in key or "[" in key else key


@dataclass(frozen=True)
class Axis:
    """One dimension of the grid: its name, what it shows, and the config keys it sets at each step."""

    name: str
    values: tuple[Any, ...]
    keys: dict[str, tuple[Any, ...]]


_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_path(path: str) -> list[str | int]:
    """``"mujoco.wind[0].storm_force"`` -> ``["mujoco", "wind", 0, "storm_force"]``.

    Raises:
        ValueError: not a dotted path of names with optional ``[index]`` parts.
    """
    tokens: list[str | int] = []
    for seg in path.split("."):
        m = _SEGMENT.match(seg)
        if not m:
            raise ValueError(f"{path!r} is not a dotted config key (names joined by '.', an array of tables by index: "
                             "mujoco.wind[0].storm_force)")
        tokens.append(m.group(1))
        tokens += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tokens


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the config key ``path`` in the plain config data ``data`` (in place); missing tables are created.

    Raises:
        ValueError: an index past the end of an array, or a step into something that is not a table or an array.
    """
    tokens = parse_path(path)
    node: Any = data
    walked = ""
    for tok, nxt in zip(tokens[:-1], tokens[1:]):
        if isinstance(tok, str):
            if not isinstance(node, dict):
                raise ValueError(f"{path}: {walked} is not a table")
            if tok not in node:
                if isinstance(nxt, int):
                    raise ValueError(f"{path}: {walked + '.' if walked else ''}{tok} is not in the config (no array to index)")
                node[tok] = {}
            node = node[tok]
            walked = f"{walked}.{tok}" if walked else tok
        else:
            if not isinstance(node, list):
                raise ValueError(f"{path}: {walked} is not an array")
            if tok >= len(node):
                raise ValueError(f"{path}: {walked} has {len(node)} entries (indices 0-{len(node) - 1})")
            node = node[tok]
            walked = f"{walked}[{tok}]"
    last = tokens[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{path}: {walked} has no entry {last}")
        node[last] = value
    else:
        if not isinstance(node, dict):
            raise ValueError(f"{path}: {walked} is not a table")
        node[last] = value


@dataclass(frozen=True)
class GridPoint:
    """One base config at one combination of the axes' values.

    Attributes:
        id: a stable folder name (a hash of the base config and its overrides, so that
            adding values to an axis keeps the finished points).
        base: the base config's name. params: axis name -> its value here.
        overrides: dotted key -> value (the grid's and ``[set]``'s). config: the validated config.
    """

    id: str
    base: str
    params: dict[str, Any]
    overrides: dict[str, Any]
    config: RunConfig

    def describe(self) -> str:
        """The base config and the axes' values here, as a message names the point."""
        return self.base + (f" at {_format_params(self.params)}" if self.params else "")

    @property
    def key(self) -> str:
        """The trial runner's seed key: ``reproduce``'s for a tabular config, ``run``'s for a MuJoCo one."""
        name = self.config.scenario.name
        return name if self.config.mujoco is not None else scenario_key(name)


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: its file, settings, axes and every grid point (validated)."""

    path: Any
    """The sweep file: a :class:`pathlib.Path`, or a shipped sweep's ``importlib.resources`` file."""
    config: SweepConfig
    axes: tuple[Axis, ...]
    points: tuple[GridPoint, ...]

    @property
    def name(self) -> str:
        return config_name(self.path.name)

    def n_trials(self) -> int:
        return sum(len(p.config.learning.methods) * p.config.learning.trials for p in self.points)


def _axes(sc: SweepConfig) -> list[Axis]:
    axes = [Axis(name=k, values=tuple(v), keys={k: tuple(v)}) for k, v in sc.grid.items()]
    axes += [Axis(name=ax.name, values=tuple(ax.values), keys={k: tuple(v) for k, v in ax.keys.items()}) for ax in sc.linked]
    names = [a.name for a in axes]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ConfigError(f"axis {sorted(dup)[0]!r} is given twice (grid and linked axes need distinct names)")
    seen: dict[str, str] = {k: "set" for k in sc.set}
    for a in axes:
        for k in a.keys:
            if k in seen:
                raise ConfigError(f"config key {k!r} is set by {seen[k]} and by axis {a.name!r}; give each key once")
            seen[k] = f"axis {a.name!r}"
    # The sweep's own `trials` and `methods` replace these keys at every point, so a grid over them would be ignored.
    for key, own in (("learning.trials", sc.trials), ("learning.methods", sc.methods)):
        if own is not None and key in seen:
            own_name = key.split(".")[1]
            flag = " (or --trials)" if own_name == "trials" else ""
            raise ConfigError(f"config key {key!r} is set by {seen[key]} and by the sweep's own {own_name!r}{flag}, "
                              "which wins at every point; give it once")
    for k in seen:
        try:
            parse_path(k)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return axes


def resolve_sweep_path(name_or_path: str | Path):
    """A sweep file's path as given, or a shipped sweep by name (``sweep-wind-data``).

    Returns:
        a :class:`pathlib.Path` or, for a shipped sweep, an ``importlib.resources`` file
        (:func:`causalnav.resources.resolve_shipped`).

    Raises:
        ConfigError: neither exists.
    """
    from causalnav.resources import resolve_shipped

    return resolve_shipped(name_or_path, kind="sweep")


def load_sweep(path: str | Path, *, trials: int | None = None) -> Sweep:
    """Read a sweep file and validate every grid point's config.

    Args:
        path: a sweep file, or a shipped sweep's name.
        trials: overrides the sweep's ``trials``.

    Raises:
        ConfigError: naming the sweep file, the point and the config key that is wrong.
    """
    path = resolve_sweep_path(path)
    where = path.name
    sc = from_dict(SweepConfig, load_toml_file(path), where=where)
    if trials is not None:
        sc = dataclasses.replace(sc, trials=trials)
    try:
        axes = _axes(sc)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    points: list[GridPoint] = []
    seen_ids: set[str] = set()
    for base in sc.configs:
        try:
            base_path, base_data = load_config_data(config_beside(base, path.parent if isinstance(path, Path) else None))
        except ConfigError as exc:
            raise ConfigError(f"{where}: configs: {exc}") from None
        for combo in itertools.product(*(range(len(a.values)) for a in axes)):
            params = {a.name: a.values[j] for a, j in zip(axes, combo)}
            overrides = dict(sc.set)
            for a, j in zip(axes, combo):
                overrides.update({k: v[j] for k, v in a.keys.items()})
            label = f"{where}: {config_name(base)}" + (f" at {_format_params(params)}" if params else "")
            cfg = _point_config(base_data, overrides, sc, label=label, base_name=config_name(base_path.name))
            pid = _point_id(config_name(base), overrides)
            if pid in seen_ids:
                raise ConfigError(f"{label}: the same point twice (a base config or an axis value is repeated)")
            seen_ids.add(pid)
            points.append(GridPoint(id=pid, base=config_name(base), params=params, overrides=overrides, config=cfg))
    sweep = Sweep(path=path, config=sc, axes=tuple(axes), points=tuple(points))
    if sweep.n_trials() > MAX_SWEEP_TRIALS:
        raise ConfigError(f"{where}: {sweep.n_trials()} trials is more than {MAX_SWEEP_TRIALS} (every trial's curves are kept in "
                          "memory); split the study into several sweeps")
    return sweep


def _point_config(base_data: dict[str, Any], overrides: dict[str, Any], sc: SweepConfig, *, label: str, base_name: str) -> RunConfig:
    data = copy.deepcopy(base_data)
    for k, v in overrides.items():
        try:
            set_path(data, k, copy.deepcopy(v))
        except ValueError as exc:
            raise ConfigError(f"{label}: {exc}") from None
    learning = data.setdefault("learning", {})
    if sc.methods is not None:
        learning["methods"] = list(sc.methods)
    if sc.trials is not None:
        learning["trials"] = sc.trials
    try:
        cfg = from_dict(RunConfig, data, where=base_name)
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from None
    if cfg.bounds.data == "exact":
        swept = [k for k in overrides if k in SAMPLED_ONLY]
        if swept:
            raise ConfigError(f"{label}: {swept[0]} is set but bounds.data = 'exact' ignores it; "
                              'add "bounds.data" = "sampled" to [set]')
    if cfg.mujoco is not None and cfg.bounds.data != "sampled":
        raise ConfigError(f"{label}: a MuJoCo config needs bounds.data = 'sampled' (its data come from the simulator)")
    _check_buildable(cfg, label)
    return cfg


def _check_buildable(cfg: RunConfig, label: str) -> None:
    """Errors a config only shows when its scenario is built (a slip on a wall, a goal label not on the map)."""
    from causalnav.tabular.scenario import build_model

    try:
        build_model(cfg.scenario)
    except (ValueError, KeyError) as exc:
        raise ConfigError(f"{label}: scenario: {exc}") from None


def _point_id(base: str, overrides: dict[str, Any]) -> str:
    blob = json.dumps({"base": base, "overrides": overrides}, sort_keys=True, default=str)
    return "p-" + hashlib.sha256(blob.encode()).hexdigest()[:10]


def _format_params(params: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {json.dumps(v)}" for k, v in params.items())


# ---------------------------------------------------------------------------- stage 1: the points


@dataclass(frozen=True)
class PointResult:
    """What a grid point's trials need from its bounds stage, and its summary numbers.

    Attributes:
        model: the contextual MDP the greedy policies are evaluated in (for a MuJoCo config, the lifted model).
        q_lo, q_hi: causal Q bounds, shape (S, A). start_state: s0.
        scalars: ``V_star``, ``value_lo``, ``value_hi``, ``naive_value``, ``naive_policy_return`` at s0, ``records``.
    """

    model: ContextualMDP
    q_lo: np.ndarray
    q_hi: np.ndarray
    start_state: int
    scalars: dict[str, float]


def point_fingerprint(cfg: RunConfig) -> str:
    blob = json.dumps({"config": to_dict(cfg), "version": POINT_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def prepare_point(cfg: RunConfig) -> PointResult:
    """The bounds stage of one point (runs in a worker: pure apart from the simulator's scratch files)."""
    if cfg.mujoco is None:
        from causalnav.experiments.bounds_stage import compute_bounds

        b = compute_bounds(cfg)
        records = 0 if b.data.counts is None else int(b.data.counts.sum())
    else:
        from causalnav.experiments.sim_stages import stand_in_bounds

        b, records = stand_in_bounds(cfg, cfg.scenario.name)
    s0 = b.scenario.start_state
    scalars = {"V_star": float(b.optimum.V[s0]), "value_lo": float(b.values.V_lo[s0]), "value_hi": float(b.values.V_hi[s0]),
               "naive_value": float(b.naive.V[s0]), "naive_policy_return": float(b.naive_policy_return[s0]), "records": records}
    return PointResult(model=b.scenario.model, q_lo=b.values.Q_lo, q_hi=b.values.Q_hi, start_state=s0, scalars=scalars)


def prepare_labelled_point(item: tuple[str, RunConfig]) -> PointResult:
    """:func:`prepare_point` of ``(label, config)``; an error the user can fix names the point (``label``) it stopped at."""
    label, cfg = item
    try:
        return prepare_point(cfg)
    except (ConfigError, UserError) as exc:
        # The same class, so the command line reports it as one line; the point first, so a user of a large grid knows which.
        raise type(exc)(f"point {label}: {exc}") from None


def save_point(path: Path, fingerprint: str, res: PointResult) -> None:
    m = res.model
    atomic_save_npz(path, fingerprint=np.array(fingerprint), P=m.P, reward_values=m.reward_values, reward_probs=m.reward_probs,
                    rho=m.rho, start=m.start, gamma=np.array(m.gamma), absorbing=m.absorbing, timing=np.array(m.timing),
                    q_lo=res.q_lo, q_hi=res.q_hi, start_state=np.array(res.start_state), scalars=np.array(json.dumps(res.scalars)))


def load_point(path: Path, fingerprint: str) -> PointResult | None:
    """A cached point, or None if missing, unreadable or computed from another config."""
    import zipfile

    try:
        with np.load(path) as z:
            if str(z["fingerprint"]) != fingerprint:
                return None
            model = ContextualMDP(P=z["P"], reward_values=z["reward_values"], reward_probs=z["reward_probs"], rho=z["rho"],
                                  start=z["start"], gamma=float(z["gamma"]), absorbing=z["absorbing"], timing=str(z["timing"]))
            return PointResult(model=model, q_lo=z["q_lo"], q_hi=z["q_hi"], start_state=int(z["start_state"]),
                               scalars=json.loads(str(z["scalars"])))
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None


def prepare_points(sweep: Sweep, out: Path, *, backend: Backend, show_progress: bool) -> list[PointResult]:
    """Stage 1 for every point, reusing the cached ones; each finished point is written at once."""
    from causalnav.experiments.arguments import progress_bar

    results: list[PointResult | None] = []
    todo: list[int] = []
    prints = [point_fingerprint(p.config) for p in sweep.points]
    for i, p in enumerate(sweep.points):
        folder = out / "points" / p.id
        atomic_write_json(folder / "config.json", {"base": p.base, "params": p.params, "overrides": p.overrides, **to_dict(p.config)})
        cached = load_point(folder / "point.npz", prints[i])
        results.append(cached)
        if cached is None:
            todo.append(i)

    def finished(j: int, res: PointResult) -> None:
        i = todo[j]
        results[i] = res
        save_point(out / "points" / sweep.points[i].id / "point.npz", prints[i], res)

    bar = progress_bar("sweep: bounds per point", len(sweep.points), show=show_progress, unit="point",
                       initial=len(sweep.points) - len(todo))
    try:
        items = [(sweep.points[i].describe(), sweep.points[i].config) for i in todo]
        run_tasks(prepare_labelled_point, items, backend=backend, on_result=finished, progress=bar.update)
    finally:
        bar.close()
    return results  # type: ignore[return-value]


# ---------------------------------------------------------------------------- stage 2: the trials


def trial_specs(sweep: Sweep, points: Sequence[PointResult], out: Path | None) -> list[TrialSpec]:
    """Every trial of the sweep, in table order: point, learner, trial index (``out`` None: nothing is written)."""
    specs = []
    for p, res in zip(sweep.points, points):
        cfg, L = p.config, p.config.learning
        if cfg.mujoco is None:
            max_steps, env = L.max_steps, TabularEnvFactory(res.model, L.max_steps)
        else:
            max_steps, env = min(L.max_steps, cfg.mujoco.max_steps), SimEnvFactory(cfg.scenario, cfg.mujoco)
        for method in L.methods:
            for k in range(L.trials):
                path = None if out is None else str(out / "trials" / p.id / method / f"trial-{k:03d}.npz")
                specs.append(TrialSpec(key=p.key, method=method, trial=k, seed=cfg.seed, purpose=MEASURE, episodes=L.episodes,
                                       max_steps=max_steps, hyper=L.hyper_for(method), model=res.model, env=env, q_lo=res.q_lo,
                                       q_hi=res.q_hi, start_state=res.start_state, path=path))
    return specs


# ---------------------------------------------------------------------------- stage 3: the table

#: Per-point columns of the table, from the bounds stage (at the start state).
POINT_COLUMNS = ("V_star", "value_lo", "value_hi", "naive_value", "naive_policy_return", "records")


def _cell(value: Any) -> Any:
    """A table cell: numbers, strings and booleans as they are; anything else (a list) as JSON text."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value)


def tidy_rows(sweep: Sweep, points: Sequence[PointResult], specs: Sequence[TrialSpec],
              results: Sequence[dict[str, np.ndarray]]) -> tuple[list[str], list[dict[str, Any]]]:
    """The sweep's table: its columns, and one row per trial.

    Columns: ``config``, ``point``, each axis, each linked key (what the axis set it to),
    ``seed``, ``method``, ``trial``, ``episodes``, every per-trial metric, then the
    point's bounds-stage numbers (:data:`POINT_COLUMNS`).
    """
    axis_cols = [a.name for a in sweep.axes]
    linked_cols = [k for a in sweep.axes for k in a.keys if k != a.name]
    metric_cols = list(TRIAL_METRICS)
    cols = ["config", "point", *axis_cols, *linked_cols, "seed", "method", "trial", "episodes", *metric_cols, *POINT_COLUMNS]
    by_point = {p.id: (p, r) for p, r in zip(sweep.points, points)}
    # trial_specs lists the specs point by point, learner by learner, trial by trial.
    order = [p.id for p in sweep.points for m in p.config.learning.methods for _ in range(p.config.learning.trials)]
    rows = []
    for pid, spec, res in zip(order, specs, results):
        p, pr = by_point[pid]
        row: dict[str, Any] = {"config": p.base, "point": p.id}
        row.update({a: _cell(p.params[a]) for a in axis_cols})
        row.update({k: _cell(p.overrides[k]) for k in linked_cols})
        row.update(seed=spec.seed, method=spec.method, trial=spec.trial, episodes=spec.episodes)
        row.update(trial_metrics(res, v_star=pr.scalars["V_star"], band=p.config.learning.band))
        row.update({c: pr.scalars[c] for c in POINT_COLUMNS})
        rows.append(row)
    return cols, rows


def write_table(out: Path, cols: list[str], rows: list[dict[str, Any]]) -> tuple[Path, Path]:
    """``results.csv`` (empty cell = never / none) and ``results.parquet``, atomically."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r[c] is None else repr(r[c]) if isinstance(r[c], float) else r[c]) for c in cols})
    csv_path = atomic_write_text(out / "results.csv", buf.getvalue())
    pq_path = out / "results.parquet"
    pa, pq = _pyarrow()
    table = pa.Table.from_pylist(rows, schema=_schema(pa, cols, rows))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    from causalnav.atomicio import atomic_write_bytes

    atomic_write_bytes(pq_path, sink.getvalue().to_pybytes())
    return csv_path, pq_path


def _schema(pa: Any, cols: list[str], rows: list[dict[str, Any]]):
    """Column types from the values (an integer column with a 'never' stays integer, nullable)."""
    fields = []
    for c in cols:
        vals = [r[c] for r in rows if r[c] is not None]
        if vals and all(isinstance(v, bool) for v in vals):
            t = pa.bool_()
        elif vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            t = pa.int64()
        elif vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            t = pa.float64()
        else:
            t = pa.string()
        fields.append(pa.field(c, t))
    return pa.schema(fields)


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise UserError("causalnav sweep writes Parquet through pyarrow: pip install 'causalnav[sweep]'") from None
    return pa, pq


# ---------------------------------------------------------------------------- stage 4: statistics and plots


@dataclass(frozen=True)
class Interval:
    """A mean over trials with its 95 % interval (Student t; zero width for one trial)."""

    x: Any
    mean: float
    lo: float
    hi: float
    n: int


def mean_interval(xs: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, lo, hi)`` of the mean of ``xs`` with a two-sided Student-t interval at ``level``: :func:`mean_band` of one column."""
    m, lo, hi = mean_band(np.asarray(xs, dtype=float)[:, None], level)
    return float(m[0]), float(lo[0]), float(hi[0])


def metric_values(rows: Sequence[dict[str, Any]], metric: str) -> list[float]:
    """One metric's values over rows; episodes-to-band's 'never' counts as the trial's budget (censored)."""
    out = []
    for r in rows:
        v = r[metric]
        out.append(float(r["episodes"]) if v is None else float(v))
    return out


def intervals_along(rows: Sequence[dict[str, Any]], axis: Axis, metric: str) -> list[Interval]:
    """The metric's mean and 95 % interval at each value of ``axis``, over the rows there (every other axis pooled).

    ``metric`` is a trial metric ("never" counts as the trial's budget, :func:`metric_values`) or
    the ``"advantage"`` column of :func:`paired_advantage`'s rows, which is never "never".
    """
    out = []
    for v in axis.values:
        sel = [r for r in rows if r[axis.name] == _cell(v)]
        if sel:
            m, lo, hi = mean_interval(metric_values(sel, metric))
            out.append(Interval(v, m, lo, hi, len(sel)))
    return out


def paired_advantage(rows: Sequence[dict[str, Any]], base: str, causal: str, metric: str) -> list[dict[str, Any]]:
    """Per point and trial index, ``metric(base) - metric(causal)`` (same seeds: the learners' paired trials).

    Returns:
        rows with the point's columns and ``advantage``, signed so that a positive value
        means the causal learner did better (:data:`~causalnav.experiments.scoring.HIGHER_IS_BETTER`).
    """
    index = {(r["point"], r["trial"]): r for r in rows if r["method"] == causal}
    out = []
    for r in rows:
        if r["method"] != base:
            continue
        c = index.get((r["point"], r["trial"]))
        if c is None:
            continue
        b_val, c_val = metric_values([r], metric)[0], metric_values([c], metric)[0]
        out.append({**r, "method": f"{base}-vs-{causal}", "advantage": c_val - b_val if metric in HIGHER_IS_BETTER else b_val - c_val})
    return out


def plot_axes(sweep: Sweep) -> list[Axis]:
    """The axes worth a plot's x axis (more than one value)."""
    return [a for a in sweep.axes if len(a.values) > 1]


# ---------------------------------------------------------------------------- the job


def sweep(path: str | Path, *, out: Path, backend: Backend, trials: int | None = None, show_progress: bool = True,
          log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the whole sweep into ``out``; returns ``{"columns", "rows", "seconds"}``."""
    from causalnav.agents import comparisons
    from causalnav.experiments.plots import plot_sweep_advantage, plot_sweep_metrics

    t0 = time.perf_counter()
    sw = load_sweep(path, trials=trials)
    _pyarrow()  # fail before any work if Parquet cannot be written
    claim_run_folder(out, command="sweep", studies=[sw.name], log=log,
                     inputs={"sweep": to_dict(sw.config), "points": [p.id for p in sw.points], "trial_format": FINGERPRINT_VERSION})
    atomic_write_json(out / "sweep.json", {
        "sweep": sw.name, "description": sw.config.description, "backend": backend.describe(),
        "axes": [{"name": a.name, "values": list(a.values), "keys": {k: list(v) for k, v in a.keys.items()}} for a in sw.axes],
        "set": sw.config.set, "points": [{"id": p.id, "config": p.base, "params": p.params} for p in sw.points]})
    log(f"{sw.name}: {len(sw.points)} points x learners x trials = {sw.n_trials()} trials on {backend.describe()}")
    with session(backend):  # start or join Ray once for both stages
        points = prepare_points(sw, out, backend=backend, show_progress=show_progress)
        t_points = time.perf_counter() - t0
        specs = trial_specs(sw, points, out)
        results = run_trials(specs, workers=backend.workers, desc="sweep: trials", show_progress=show_progress, backend=backend)
    cols, rows = tidy_rows(sw, points, specs, results)
    csv_path, pq_path = write_table(out, cols, rows)
    metrics = list(TRIAL_METRICS)
    axes = plot_axes(sw)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    figures = []
    if axes:
        figures.append(plot_sweep_metrics(out / "sweep-metrics.png", {m: {(a.name, k): intervals_along([r for r in rows if r["method"] == m], a, k)
                                                                         for a in axes for k in metrics} for m in methods},
                                          axes=[a.name for a in axes], metrics=metrics, title=_title(sw)))
        for base, causal in comparisons(methods):
            if base in methods and causal in methods:
                adv = {k: paired_advantage(rows, base, causal, k) for k in metrics}
                figures.append(plot_sweep_advantage(out / f"sweep-advantage-{base}-vs-{causal}.png", _advantage_panels(sw, axes, adv),
                                                    axes=[a.name for a in axes], metrics=metrics, base=base, causal=causal,
                                                    title=_title(sw)))
    seconds = time.perf_counter() - t0
    log(format_head(cols, rows))
    log(f"bounds stage {t_points:.1f} s; wrote {csv_path.name}, {pq_path.name}, {', '.join(f.name for f in figures)} into {out} "
        f"in {seconds:.1f} s")
    return {"columns": cols, "rows": rows, "seconds": seconds}


def _advantage_panels(sw: Sweep, axes: list[Axis], adv: dict[str, list[dict[str, Any]]]) -> dict[tuple[str, str], dict[str, list[Interval]]]:
    """Per (axis, metric): the pooled line, and one line per value of the other axis when there are two."""
    panels: dict[tuple[str, str], dict[str, list[Interval]]] = {}
    for a in axes:
        others = [b for b in axes if b is not a]
        for k, rows in adv.items():
            lines: dict[str, list[Interval]] = {POOLED: intervals_along(rows, a, "advantage")}
            if len(others) == 1:
                o = others[0]
                for v in o.values:
                    sel = [r for r in rows if r[o.name] == _cell(v)]
                    lines[f"{o.name} = {v}"] = intervals_along(sel, a, "advantage")
            panels[(a.name, k)] = lines
    return panels


def _title(sw: Sweep) -> str:
    trials = sorted({p.config.learning.trials for p in sw.points})
    episodes = sorted({p.config.learning.episodes for p in sw.points})
    return (f"{sw.name}: {', '.join(sorted({p.base for p in sw.points}))}; {len(sw.points)} points, {trials[0] if len(trials) == 1 else trials} "
            f"trials per learner and point, {episodes[0] if len(episodes) == 1 else episodes} episodes; means with 95 % intervals")


def format_head(cols: list[str], rows: list[dict[str, Any]], n: int = 6) -> str:
    """The first rows of the table, as aligned text."""
    show = [c for c in cols if c not in ("point",)]

    def fmt(v: Any) -> str:
        if v is None:
            return "never"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    table = [show] + [[fmt(r[c]) for c in show] for r in rows[:n]]
    widths = [max(len(row[j]) for row in table) for j in range(len(show))]
    lines = ["  ".join(s.rjust(w) for s, w in zip(row, widths)) for row in table]
    return "\n".join(lines + [f"({len(rows)} rows)"])


# ---------------------------------------------------------------------------- CLI


def register(subparsers: argparse._SubParsersAction) -> None:
    from causalnav.experiments.arguments import add_backend_arguments

    p = subparsers.add_parser(
        "sweep",
        help="a study over a grid of config values: one tidy table (CSV and Parquet) and plots with 95 %% intervals",
        description="Runs every point of a sweep file's grid (base configs x the grid's values): its bounds, then its "
                    "learners over seeded trials, on this machine or a Ray cluster. Writes results.csv, results.parquet "
                    "(one row per trial), sweep-*.png and each point's config; rerunning with the same --out resumes.",
    )
    p.add_argument("sweep_file", metavar="SWEEP", help="a sweep file (TOML) or a shipped sweep's name, e.g. sweep-wind-data")
    p.add_argument("--out", type=Path, help="run folder (default: runs/out/<sweep>-<timestamp>/); rerunning with the same folder resumes; with other inputs it "
                   "first keeps the folder's files in superseded/<time>/")
    p.add_argument("--trials", type=int, help="trials per learner and grid point (default: the sweep's trials)")
    add_backend_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from causalnav.experiments.arguments import backend_of, run_dir
    from causalnav.experiments.runlock import run_lock

    if args.trials is not None and args.trials < 1:
        raise UserError(f"--trials must be a positive whole number, got {args.trials}")
    backend = backend_of(args)
    from causalnav.experiments.backends import check_reachable

    check_reachable(args.address)  # before any run folder: Ray itself retries an unreachable cluster for minutes
    load_sweep(args.sweep_file, trials=args.trials)  # a bad sweep fails before any run folder is made
    _pyarrow()
    with session(backend):  # a Ray cluster that cannot be joined: likewise before any run folder
        out = run_dir(config_name(args.sweep_file), args.out)
        with run_lock(out):
            sweep(args.sweep_file, out=out, backend=backend, trials=args.trials, show_progress=not args.no_progress)
    return 0
