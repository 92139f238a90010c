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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from causalnav.agents.hyper import QLearningHyper, UCBQHyper
from causalnav.agents.registry import learner
from causalnav.bounds.config import BoundsConfig
from causalnav.configio import ConfigError, from_dict, load_toml, load_toml_text
from causalnav.resources import shipped_config_names, shipped_configs
from causalnav.sim.config import MujocoConfig
from causalnav.tabular.demonstrator import DemonstratorConfig
from causalnav.tabular.scenario import ScenarioConfig

#: Caps on the learning budget: every trial keeps its curves of ``episodes`` floats in memory.
MAX_TRIALS = 10_000
MAX_EPISODE_CELLS = 10_000_000  # trials x episodes, per method

@dataclass(frozen=True)
class GridConfig:
    """The small grid on which each baseline's hyperparameters were chosen (``causalnav reproduce --tune``).

    Every combination is run for the baseline alone (Q-learning, UCB-Q); the combination with
    the smallest median episodes-to-band (ties: smaller final error) wins, and the causal
    variant is then given the same values.
    """

    q_epsilon: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    """Candidate ``q.epsilon`` values."""
    q_lr_exponent: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0)
    """Candidate ``q.lr_exponent`` values."""
    ucb_bonus_scale: tuple[float, ...] = (0.0003, 0.001, 0.003, 0.01)
    """Candidate ``ucb.bonus_scale`` values."""
    ucb_horizon: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0)
    """Candidate ``ucb.horizon`` values (H)."""
    trials: int = 12
    """Trials per grid point, on seeds the measurement does not use (episodes-to-band is noisy: 6 trials mis-ranked points)."""

    def __post_init__(self) -> None:
        for name in ("q_epsilon", "q_lr_exponent", "ucb_bonus_scale", "ucb_horizon"):
            if not getattr(self, name):
                raise ValueError(f"grid.{name} must list at least one value")
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ValueError(f"grid.trials must be a positive whole number up to {MAX_TRIALS}, got {self.trials}")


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
    """Q-learning / CBC-Q hyperparameters."""
    ucb: UCBQHyper = field(default_factory=UCBQHyper)
    """UCB-Q / CB-UCB-Q hyperparameters."""
    grid: GridConfig = field(default_factory=GridConfig)
    """Where ``q`` and ``ucb`` were chosen from (evidence, rerun with ``causalnav reproduce --tune``)."""
    tuning_note: str = ""
    """How the shipped ``q`` and ``ucb`` values were chosen, in words."""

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

    def hyper_for(self, method: str) -> QLearningHyper | UCBQHyper:
        """The hyperparameters of ``method``: the ``[learning]`` table its registry row names."""
        return getattr(self, learner(method).hyper_field)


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


def resolve_config_path(name_or_path: str | Path):
    """A file path as given, or a shipped config by name (``paper-reward`` -> the shipped ``paper-reward.toml``).

    Returns:
        a :class:`pathlib.Path` or, for a shipped config, an ``importlib.resources`` file.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    folder = shipped_configs()
    for cand in (p.name, f"{p.name}.toml"):
        f = folder / cand
        if f.is_file():
            return f
    raise ConfigError(f"no config file {name_or_path!s}; shipped configs: {shipped_config_names()}")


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
    data = load_toml(path) if isinstance(path, Path) else load_toml_text(path.read_text(encoding="utf-8"), path.name)
    parent = data.pop("extends", None)
    if parent is None:
        return path, data
    if not isinstance(parent, str):
        raise ConfigError(f"{path.name}.extends: expected the name or path of another config, got {parent!r}")
    try:
        sibling = Path(path).parent / parent if isinstance(path, Path) else None
        _, base = load_config_data(sibling if sibling is not None and sibling.is_file() else parent, (*_seen, path))
    except ConfigError as exc:
        raise ConfigError(f"{path.name}.extends: {exc}") from None
    return path, _merge(base, data)


def load_run_config(name_or_path: str | Path) -> RunConfig:
    """Load and validate a run config, naming the bad key on error.

    A config may start with ``extends = "paper-reward"`` and give only what differs.
    """
    path, data = load_config_data(name_or_path)
    return from_dict(RunConfig, data, where=path.name)
