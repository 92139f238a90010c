"""The run configuration: one TOML file fills these dataclasses, each table beside what it configures.

Tables: ``[scenario]`` (the arena and its hidden context; :mod:`causalnav.tabular.scenario`),
``[demonstrator]`` (:mod:`causalnav.tabular.demonstrator`), ``[bounds]``
(:mod:`causalnav.bounds.config`), ``[mujoco]`` (physics, wind and lighting;
:mod:`causalnav.sim.config`), and the experiments' own: ``[learning]`` (trials, budgets,
learners and their hyperparameters), ``[simulate]`` (the simulator run's Monte Carlo and
recording budgets) and ``[paper]`` (the paper's printed numbers, for comparison only).
Shipped configs are read from the package (:mod:`causalnav.resources`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from causalnav.agents.hyper import QLearningHyper, UCBQHyper
from causalnav.agents.registry import learner
from causalnav.bounds.config import BoundsConfig
from causalnav.configio import ConfigError, from_dict, load_toml, load_toml_text
from causalnav.resources import resolve_shipped
from causalnav.sim.config import MujocoConfig
from causalnav.tabular.demonstrator import DemonstratorConfig
from causalnav.tabular.scenario import ScenarioConfig

#: Caps on the learning budget: every trial keeps its curves of ``episodes`` floats in memory.
MAX_TRIALS = 10_000
MAX_EPISODE_CELLS = 10_000_000  # trials x episodes, per method

@dataclass(frozen=True)
class GridConfig:
    """The grid on which every learner's hyperparameters are chosen (``causalnav reproduce --tune``, ``causalnav run --tune``).

    Each learner of ``learning.methods`` is screened on its family's grid (the ``q`` axes
    for Q-learning and its causal variants, the ``ucb`` axes for UCB-Q and its), the same
    grid and budget for a baseline and its causal variants, on tuning seeds disjoint from the
    measured ones. A point's score is the mean greedy-policy regret over ``trials`` tuning
    trials; the smallest wins. A winner on an edge of an axis extends that axis by one value
    (geometrically for log axes, by the last step for linear ones, never past the
    hyperparameter's admissible range), up to ``max_extensions`` times, until it is interior.
    """

    q_epsilon: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2)
    """Candidate ``epsilon`` values (log axis, admissible (0, 1])."""
    q_lr_exponent: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0)
    """Candidate ``lr_exponent`` values (linear axis, admissible (0.5, 1])."""
    q_q_init: tuple[float, ...] = ()
    """Candidate ``q_init`` values, the start of the Q-learning family's tables (linear axis, admissible
    ``[r_min, r_max] / (1 - gamma)``). CBC-Q and CBE-Q start at its projection onto their bounds, so a start
    at or below every ``Q_lo`` is ``Q_lo`` itself. Empty (the default): not tuned, each learner's own ``q_init``."""
    ucb_bonus_scale: tuple[float, ...] = (0.00003, 0.0001, 0.0003, 0.001, 0.003)
    """Candidate ``bonus_scale`` values (log axis, admissible [0, inf): 0 is plain optimism, no bonus)."""
    ucb_horizon: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0)
    """Candidate ``horizon`` values H (log axis, admissible [1, inf))."""
    trials: int = 10
    """Tuning trials per grid point (the regret of one trial varies by a factor of 2 or more between seeds)."""
    episodes: int | None = None
    """Episodes per tuning trial; absent: ``learning.episodes`` (the budget the reported regret is measured over)."""
    max_extensions: int = 3
    """How many times an axis may be extended past an edge winner."""
    confirm_trials: int = 0
    """Tuning trials per point in a confirmation stage after the screening (0, the default: none). The screening's
    winner is run on this many tuning trials (the screening's are its first ones, read back) and stands when its
    final greedy policy is optimal in at least ``confirm_min_final_optimal`` of them; otherwise the points within
    ``confirm_within_se`` standard errors of its score are run on them too, and the one of least mean
    greedy-policy regret among those that meet the share wins (:func:`causalnav.experiments.tuning.confirm`).
    It must exceed ``trials``."""
    confirm_min_final_optimal: float = 0.95
    """The share of a finalist's confirmation trials that must end with an optimal greedy policy (issue 9's 95 %)."""
    confirm_within_se: float = 2.0
    """How close to the screening's winner (in its standard errors) a point must score to be a finalist."""

    def __post_init__(self) -> None:
        for name in ("q_epsilon", "q_lr_exponent", "q_q_init", "ucb_bonus_scale", "ucb_horizon"):
            if not getattr(self, name) and name != "q_q_init":  # q_q_init may be empty: the start is then not tuned
                raise ValueError(f"grid.{name} must list at least one value")
            if len(set(getattr(self, name))) != len(getattr(self, name)):
                raise ValueError(f"grid.{name} lists a value twice")
        if not all(math.isfinite(x) for x in self.q_q_init):
            raise ValueError("grid.q_q_init must list finite values")
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ValueError(f"grid.trials must be a positive whole number up to {MAX_TRIALS}, got {self.trials}")
        if self.episodes is not None and self.episodes < 1:
            raise ValueError("grid.episodes must be positive (or absent: learning.episodes)")
        if self.max_extensions < 0:
            raise ValueError("grid.max_extensions must be >= 0")
        if self.confirm_trials and not self.trials < self.confirm_trials <= MAX_TRIALS:
            raise ValueError(f"grid.confirm_trials must be 0 (no confirmation) or more than grid.trials = {self.trials} and at most "
                             f"{MAX_TRIALS} (the screening's trials are its first ones), got {self.confirm_trials}")
        if not 0.0 <= self.confirm_min_final_optimal <= 1.0:
            raise ValueError(f"grid.confirm_min_final_optimal is a share of trials, in [0, 1]; got {self.confirm_min_final_optimal}")
        if not (math.isfinite(self.confirm_within_se) and self.confirm_within_se >= 0.0):
            raise ValueError(f"grid.confirm_within_se must be a finite number of standard errors >= 0, got {self.confirm_within_se}")


#: What a run gives the causal learners: each its own tuned values, its baseline's, or both (two summary blocks).
HyperSetting = Literal["each_tuned", "baseline", "both"]


@dataclass(frozen=True)
class LearningConfig:
    """How the learners are run and scored by ``causalnav reproduce``."""

    trials: int = 10
    """Independent seeded trials per method (the paper uses 10)."""
    episodes: int = 2000
    """Episodes per trial."""
    max_steps: int = 100
    """Episode length bound T: an episode is truncated after this many steps."""
    band: float = 0.1
    """Episodes-to-band: the first episode after which ``|V_hat(s0) - V*(s0)| <= band`` holds to the end."""
    methods: tuple[str, ...] = ("q", "cbc_q", "ucb_q", "cb_ucb_q")
    """Which learners to run: names of the registry (:data:`causalnav.agents.registry.LEARNERS`); the paper's four by default."""
    q: QLearningHyper = field(default_factory=QLearningHyper)
    """The Q-learning family's hyperparameters (Q-learning's own; its causal variants' unless ``tuned`` names them)."""
    ucb: UCBQHyper = field(default_factory=UCBQHyper)
    """The UCB-Q family's hyperparameters (UCB-Q's own; its causal variants' unless ``tuned`` names them)."""
    tuned: dict[str, dict[str, float | bool]] = field(default_factory=dict)
    """Per learner, its own tuned values (``[learning.tuned.cbc_q]``, ...); a key it leaves out
    is the family table's (``q`` or ``ucb``). A learner not named here uses the family table."""
    hyper: HyperSetting = "both"
    """``each_tuned``: every learner with its own values (``tuned``, else the family table);
    ``baseline``: every causal learner with its registry baseline's values; ``both``: each tuned,
    and a second summary block (``with_baseline_hyper``) for the causal learners whose values
    differ from their baseline's."""
    grid: GridConfig = field(default_factory=GridConfig)
    """Where the values were chosen from (evidence, rerun with ``causalnav reproduce --tune``)."""
    tuning_note: str = ""
    """How the shipped values were chosen, in words."""

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ValueError(f"trials must be positive, got {self.trials}")
        if self.trials > MAX_TRIALS:
            raise ValueError(f"trials = {self.trials} is over the cap {MAX_TRIALS} (every trial's curves are kept in memory); "
                             "run several smaller runs (each --seed gives independent trials) or a sweep")
        if self.episodes < 1:
            raise ValueError(f"episodes must be positive, got {self.episodes}")
        if self.trials * self.episodes > MAX_EPISODE_CELLS:
            raise ValueError(f"trials x episodes = {self.trials * self.episodes:.3g} is over the cap {MAX_EPISODE_CELLS:.0e} "
                             "(the curves are kept in memory); lower one of them")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be positive, got {self.max_steps}")
        if not (self.band > 0 and math.isfinite(self.band)):
            raise ValueError(f"band must be a finite positive number, got {self.band}")
        if not self.methods:
            raise ValueError("methods must name at least one learner")
        for m in self.methods:
            learner(m)  # an unknown name is an error naming the registered ones
        if len(set(self.methods)) != len(self.methods):
            raise ValueError("methods lists a learner twice")
        for m in self.tuned:
            try:
                learner(m)
            except ValueError as exc:
                raise ValueError(f"tuned.{m}: {exc}") from None
            try:
                self.hyper_for(m)
            except ConfigError as exc:  # re-raised as a plain error so that the loader prefixes the file and table
                raise ValueError(str(exc)) from None

    def hyper_for(self, method: str) -> QLearningHyper | UCBQHyper:
        """``method``'s own hyperparameters: the family table its registry row names, updated by ``tuned[method]``.

        Raises:
            ConfigError: a ``tuned`` table with a key its learner does not take, or a bad value.
        """
        spec = learner(method)
        family = getattr(self, spec.hyper_field)
        own = self.tuned.get(method)
        if not own:
            return family
        return from_dict(spec.hyper_type, {**asdict(family), **own}, where=f"tuned.{method}")

    def baseline_hyper_for(self, method: str) -> QLearningHyper | UCBQHyper:
        """The values ``method`` runs with under ``hyper = "baseline"``: its registry baseline's own (a baseline: its own)."""
        base = learner(method).baseline
        return self.hyper_for(method if base is None else base)

    @property
    def primary_setting(self) -> str:
        """The setting of the main summary block: ``baseline`` under ``hyper = "baseline"``, else ``each_tuned``."""
        return "baseline" if self.hyper == "baseline" else "each_tuned"

    def rerun_with_baseline_values(self) -> tuple[str, ...]:
        """Under ``hyper = "both"``: the causal learners of ``methods`` whose own values differ from their baseline's
        (run a second time, with the baseline's); otherwise none."""
        if self.hyper != "both":
            return ()
        return tuple(m for m in self.methods if learner(m).baseline is not None and self.hyper_for(m) != self.baseline_hyper_for(m))

    def hyper_in(self, method: str, setting: str) -> QLearningHyper | UCBQHyper:
        """``method``'s values under ``setting`` (``each_tuned`` or ``baseline``)."""
        if setting not in ("each_tuned", "baseline"):
            raise ValueError(f"setting must be 'each_tuned' or 'baseline', got {setting!r}")
        return self.hyper_for(method) if setting == "each_tuned" else self.baseline_hyper_for(method)


@dataclass(frozen=True)
class SimulateConfig:
    """Budgets of the simulator run (``causalnav run``): the Monte Carlo ground truth and the recording."""

    mc_rollouts: int = 200
    """Monte Carlo rollouts per (context, state, action) for the lifted model (ground truth only)."""
    rerun_episodes: int = 3
    """Demonstrator episodes recorded physics step by physics step into the ``.rrd``."""
    rerun_frame_every: int = 2
    """Record a rendered camera frame every this many macro-steps (0: no frames)."""

    def __post_init__(self) -> None:
        if self.mc_rollouts < 1:
            raise ValueError(f"simulate.mc_rollouts must be >= 1, got {self.mc_rollouts}")
        if self.rerun_episodes < 0 or self.rerun_frame_every < 0:
            raise ValueError("simulate.rerun_episodes and simulate.rerun_frame_every must be >= 0")



@dataclass(frozen=True)
class PaperRow:
    state: tuple[int, int]
    """``[x, y]``."""
    action: int
    """Paper action 1-4."""
    true: float
    naive: float
    lower: float
    upper: float
    next_state: tuple[int, int] | None = None
    """For transition rows, ``[x, y]`` of s'."""

    def __post_init__(self) -> None:
        if not 1 <= self.action <= 4:
            raise ValueError(f"paper row at {list(self.state)}: action must be 1-4, got {self.action}")
        for key in ("true", "naive", "lower", "upper"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"paper row at {list(self.state)}: {key} must be a finite number, got {getattr(self, key)}")


@dataclass(frozen=True)
class PaperTable:
    name: Literal["table1", "table2"]
    """Which of the paper's tables these rows are."""
    quantity: Literal["reward", "transition"]
    """Rows bound ``E[r | s, do(a)]`` or ``P(s' | s, do(a))``."""
    rows: tuple[PaperRow, ...]
    """The paper's printed numbers."""
    reading: str = ""
    """One line saying which reading of the paper the config is (e.g. the demonstrator
    policy as printed, or the one that reproduces the printed numbers); ``causalnav
    tables`` prints it above the config's rows."""


@dataclass(frozen=True)
class RunConfig:
    scenario: ScenarioConfig
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    bounds: BoundsConfig = field(default_factory=BoundsConfig)
    paper: PaperTable | None = None
    learning: LearningConfig = field(default_factory=LearningConfig)
    mujoco: MujocoConfig | None = None
    simulate: SimulateConfig = field(default_factory=SimulateConfig)
    seed: int = 0
    """Root seed; every generator in a run is derived from it (a whole number >= 0)."""

    def __post_init__(self) -> None:
        # Wind cells given by map label (a generated maze's context cells) become cells.
        if self.mujoco is not None and any(isinstance(w.cell, str) for w in self.mujoco.wind):
            from dataclasses import replace

            from causalnav.tabular.scenario import labelled_cell

            arena = self.scenario.arena()
            wind = tuple(replace(w, cell=labelled_cell(arena, w.cell, "mujoco.wind")) if isinstance(w.cell, str) else w
                         for w in self.mujoco.wind)
            object.__setattr__(self, "mujoco", replace(self.mujoco, wind=wind))
        if self.seed < 0:
            raise ValueError(f"seed must be a whole number >= 0 (numpy seeds are non-negative), got {self.seed}")
        arena = self.scenario.arena()  # the scenario validated its own map already
        U = self.scenario.n_contexts
        where = f"the {arena.width}x{arena.height} map of scenario {self.scenario.name!r}"
        seen = set()
        for rule in self.demonstrator.rules:
            if not arena.is_free(tuple(rule.state)):
                raise ValueError(f"demonstrator rule at {list(rule.state)}: not a free cell of {where} (a wall or outside)")
            if len(rule.actions) != U:
                raise ValueError(f"demonstrator rule at {list(rule.state)} gives {len(rule.actions)} actions but there are {U} contexts")
            if tuple(rule.state) in seen:
                raise ValueError(f"demonstrator: two rules are given for {list(rule.state)}")
            seen.add(tuple(rule.state))
        if self.paper is not None:
            for row in self.paper.rows:
                for name, cell in (("state", row.state), ("next_state", row.next_state)):
                    if cell is not None and not arena.is_free(tuple(cell)):
                        raise ValueError(f"paper row: {name} {list(cell)} is not a free cell of {where} (a wall or outside)")
                if self.paper.quantity == "transition" and row.next_state is None:
                    raise ValueError(f"paper row at {list(row.state)}: a transition table's rows need next_state")
        if self.mujoco is not None:
            from causalnav.sim.config import check_against_scenario

            check_against_scenario(self.mujoco, U, set(arena.cells))

    def context_cells(self) -> list[tuple[int, int]]:
        """The cells known to be context-dependent: the simulator's wind cells, else the scenario's slip cells."""
        if self.mujoco is not None and self.mujoco.wind:
            return [tuple(w.cell) for w in self.mujoco.wind]
        return [tuple(sl.state) for sl in self.scenario.slips]

    def support_radii(self, arena) -> np.ndarray:
        """The declared transition support: per state, how many arena moves one record may cover, shape (S,).

        1 everywhere (stay, or step to a free neighbour), unless ``bounds.support_radius`` is set:
        then that radius at every cell, or only at the context cells (``bounds.support_radius_at``).
        See :mod:`causalnav.tabular.support`.
        """
        r = np.ones(arena.n_states, dtype=int)
        b = self.bounds
        if b.support_radius is not None:
            if b.support_radius_at == "all":
                r[:] = b.support_radius
            else:
                for c in self.context_cells():
                    r[arena.state_index(c)] = b.support_radius
        return np.maximum(r, 1)


def config_name(name_or_path: str | Path) -> str:
    """The config's name: a shipped name as given, a path's file name without ``.toml``."""
    name = Path(name_or_path).name
    return name[: -len(".toml")] if name.endswith(".toml") else name


def scenario_key(config_name: str) -> str:
    """Output key of a scenario: the config name without its ``paper-`` prefix (``paper-reward`` -> ``reward``)."""
    stem = Path(config_name).stem
    return stem[len("paper-"):] if stem.startswith("paper-") else stem


def resolve_config_path(name_or_path: str | Path):
    """A file path as given, or a shipped config by name (``paper-reward`` -> the shipped ``paper-reward.toml``).

    Returns:
        a :class:`pathlib.Path` or, for a shipped config, an ``importlib.resources`` file
        (:func:`causalnav.resources.resolve_shipped`).
    """
    return resolve_shipped(name_or_path, kind="config")


def load_toml_file(path) -> dict:
    """The TOML data of a resolved file: a :class:`pathlib.Path` through :func:`causalnav.configio.load_toml`, a shipped
    ``importlib.resources`` file through its ``read_text``."""
    return load_toml(path) if isinstance(path, Path) else load_toml_text(path.read_text(encoding="utf-8"), path.name)


def config_beside(name: str, folder: Path | None) -> str | Path:
    """``name`` as a file in ``folder`` (with or without its ``.toml``) when there is one, else ``name`` itself, for
    :func:`resolve_config_path`: how ``extends`` and a sweep's ``configs`` find a config next to their own file."""
    if folder is not None:
        sibling = folder / name
        for cand in (sibling, sibling.with_name(sibling.name + ".toml")):
            if cand.is_file():
                return cand
    return name


def _merge(base: dict, override: dict) -> dict:
    """Tables merge key by key; any other value (arrays included) replaces the base's."""
    out = dict(base)
    for key, value in override.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config_data(name_or_path: str | Path, _seen: tuple = ()) -> tuple:
    """The config's plain data, with ``extends = "other-config"`` resolved (the file overrides what it extends)."""
    path = resolve_config_path(name_or_path)
    path = path.resolve() if isinstance(path, Path) else path
    if path in _seen:
        chain = " -> ".join(p.name for p in (*_seen, path))
        raise ConfigError(f"{path.name}: 'extends' forms a cycle ({chain})")
    data = load_toml_file(path)
    parent = data.pop("extends", None)
    if parent is None:
        return path, data
    if not isinstance(parent, str):
        raise ConfigError(f"{path.name}.extends: expected the name or path of another config, got {parent!r}")
    try:
        _, base = load_config_data(config_beside(parent, Path(path).parent if isinstance(path, Path) else None), (*_seen, path))
    except ConfigError as exc:
        raise ConfigError(f"{path.name}.extends: {exc}") from None
    return path, _merge(base, data)


def load_run_config(name_or_path: str | Path) -> RunConfig:
    """Load and validate a run config, naming the bad key on error.

    A config may start with ``extends = "paper-reward"`` and give only what differs.
    """
    path, data = load_config_data(name_or_path)
    return from_dict(RunConfig, data, where=path.name)
