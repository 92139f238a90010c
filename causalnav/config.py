"""The run configuration: one TOML file in ``runs/`` fills these dataclasses.

Sections: ``[scenario]`` (the arena and its hidden context), ``[demonstrator]``,
``[bounds]``, ``[paper]`` (the paper's printed numbers, for comparison only),
``[learning]`` and ``[mujoco]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from causalnav.agents.config import LearningConfig
from causalnav.configio import ConfigError, from_dict, load_toml
from causalnav.sim.config import MujocoConfig
from causalnav.tabular.demonstrator import DemonstratorConfig
from causalnav.tabular.scenario import ScenarioConfig

#: The shipped configs live in the repository's top-level ``runs/`` folder.
RUNS_DIR = Path(__file__).resolve().parent.parent / "runs"

#: The most demonstrator records a sampled-data config (or ``causalnav collect``) may ask for:
#: the tabular demonstrator records in a Python loop and keeps every record in memory.
MAX_RECORDS = 10_000_000


@dataclass(frozen=True)
class BoundsConfig:
    method: Literal["closed_form", "lp"] = "closed_form"
    """How every reward and transition bound is computed: the closed form, or the paper's response-function LP."""
    support: Literal["observed", "global"] = "observed"
    """Outcomes allowed under do(a): those the demonstrator was seen to produce at (s, a), or every value."""
    data: Literal["exact", "sampled"] = "exact"
    """``exact``: the paper's observational distribution from the model; ``sampled``: a demonstrator dataset."""
    collection: Literal["trajectories", "independent"] = "independent"
    """For sampled data: demonstrator episodes, or independent (state, context) draws."""
    episodes: int = 2000
    """For sampled data: demonstrator episodes K (or K * episode_length independent draws)."""
    episode_length: int = 50
    """For sampled data: steps per demonstrator episode T."""
    delta: float | None = None
    """For sampled data: all bounds hold together with probability >= 1 - delta; absent = plug-in."""
    theorem1_target_weight: float = 100.0
    """The paper's Theorem 1 weight c(s) on the bounded state (1 on every other state)."""

    def __post_init__(self) -> None:
        if self.delta is not None and not 0 < self.delta < 1:
            raise ValueError(f"bounds.delta must lie in (0, 1), got {self.delta}")
        if self.method == "lp" and self.delta is not None:
            raise ValueError("bounds.method = 'lp' gives plug-in bounds; remove bounds.delta or use 'closed_form'")
        if self.episodes < 1 or self.episode_length < 1:
            raise ValueError("bounds.episodes and bounds.episode_length must be positive")
        if self.episodes * self.episode_length > MAX_RECORDS:
            raise ValueError(f"bounds.episodes x bounds.episode_length = {self.episodes * self.episode_length:.3g} records, over the limit {MAX_RECORDS:.0e}")
        if not (math.isfinite(self.theorem1_target_weight) and self.theorem1_target_weight > 0):
            raise ValueError(f"bounds.theorem1_target_weight must be a finite positive number, got {self.theorem1_target_weight}")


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


@dataclass(frozen=True)
class RunConfig:
    scenario: ScenarioConfig
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    bounds: BoundsConfig = field(default_factory=BoundsConfig)
    paper: PaperTable | None = None
    learning: LearningConfig = field(default_factory=LearningConfig)
    mujoco: MujocoConfig | None = None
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

    def support_radii(self, arena) -> np.ndarray:
        """The declared transition support: per state, how many arena moves one record may cover, shape (S,).

        1 everywhere (stay, or step to a free neighbour), unless ``mujoco.support_radius`` is set:
        then that radius at every cell, or only at the wind cells (``mujoco.support_radius_at``).
        See :mod:`causalnav.tabular.support`.
        """
        r = np.ones(arena.n_states, dtype=int)
        M = self.mujoco
        if M is not None and M.support_radius is not None:
            if M.support_radius_at == "all":
                r[:] = M.support_radius
            else:
                for w in M.wind:
                    r[arena.state_index(w.cell)] = M.support_radius
        return np.maximum(r, 1)


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path as given, or a shipped config by name (``paper-reward`` -> ``runs/paper-reward.toml``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for cand in (RUNS_DIR / p.name, RUNS_DIR / f"{p.name}.toml"):
        if cand.is_file():
            return cand
    shipped = sorted(q.stem for q in RUNS_DIR.glob("*.toml")) if RUNS_DIR.is_dir() else []
    raise ConfigError(f"no config file {name_or_path!s}; shipped configs: {shipped}")


def _merge(base: dict, override: dict) -> dict:
    """Tables merge key by key; any other value (arrays included) replaces the base's."""
    out = dict(base)
    for key, value in override.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config_data(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> tuple[Path, dict]:
    """The config's plain data, with ``extends = "other-config"`` resolved (the file overrides what it extends)."""
    path = resolve_config_path(name_or_path).resolve()
    if path in _seen:
        chain = " -> ".join(p.name for p in (*_seen, path))
        raise ConfigError(f"{path.name}: 'extends' forms a cycle ({chain})")
    data = load_toml(path)
    parent = data.pop("extends", None)
    if parent is None:
        return path, data
    if not isinstance(parent, str):
        raise ConfigError(f"{path.name}.extends: expected the name or path of another config, got {parent!r}")
    try:
        _, base = load_config_data(parent if Path(parent).is_absolute() or not (path.parent / parent).is_file() else path.parent / parent, (*_seen, path))
    except ConfigError as exc:
        raise ConfigError(f"{path.name}.extends: {exc}") from None
    return path, _merge(base, data)


def load_run_config(name_or_path: str | Path) -> RunConfig:
    """Load and validate a run config, naming the bad key on error.

    A config may start with ``extends = "paper-reward"`` and give only what differs.
    """
    path, data = load_config_data(name_or_path)
    return from_dict(RunConfig, data, where=path.name)
