"""The run configuration: one TOML file in ``runs/`` fills these dataclasses.

Sections: ``[scenario]`` (the arena and its hidden context), ``[demonstrator]``,
``[bounds]``, ``[paper]`` (the paper's printed numbers, for comparison only),
``[learning]`` and ``[mujoco]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from causalnav.agents.config import LearningConfig
from causalnav.configio import ConfigError, from_dict, load_toml
from causalnav.sim.config import MujocoConfig
from causalnav.tabular.demonstrator import DemonstratorConfig
from causalnav.tabular.scenario import ScenarioConfig

#: The shipped configs live in the repository's top-level ``runs/`` folder.
RUNS_DIR = Path(__file__).resolve().parent.parent / "runs"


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
        if self.theorem1_target_weight <= 0:
            raise ValueError("bounds.theorem1_target_weight must be positive")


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
    """Root seed; every generator in a run is derived from it."""

    def __post_init__(self) -> None:
        # Wind cells given by map label (a generated maze's context cells) become cells.
        if self.mujoco is not None and any(isinstance(w.cell, str) for w in self.mujoco.wind):
            from dataclasses import replace

            from causalnav.tabular.scenario import labelled_cell

            arena = self.scenario.arena()
            wind = tuple(replace(w, cell=labelled_cell(arena, w.cell, "mujoco.wind")) if isinstance(w.cell, str) else w
                         for w in self.mujoco.wind)
            object.__setattr__(self, "mujoco", replace(self.mujoco, wind=wind))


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
