"""The ``[bounds]`` table of a run config: how the causal bounds are computed and what is assumed known."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from causalnav.tabular.arena import N_ACTIONS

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
    reward_concentration: Literal["chernoff", "hoeffding"] = "chernoff"
    """With bounds.delta and no floor: how each finite-sample reward endpoint is bounded. ``chernoff``:
    the exact Clopper-Pearson bound where a pair allows at most two rewards (a payout or not), Chernoff's
    bound for bounded variables (the KL inversion) otherwise; never looser than ``hoeffding``,
    Hoeffding's radius, which earlier versions used (kept so that their runs can be reproduced).
    Transitions always take the exact Clopper-Pearson interval, and a floor its confidence box."""
    theorem1_target_weight: float = 100.0
    """The paper's Theorem 1 weight c(s) on the bounded state (1 on every other state)."""
    behaviour_floor: float = 0.0
    """Known lower bound f on every pi(a | s, u) of the demonstrator, in [0, 1/A] (sharp tighter
    bounds, causalnav/bounds/floor.py); 0 assumes nothing. An epsilon-greedy demonstrator that splits
    epsilon over the other A - 1 actions has f = min(epsilon / (A - 1), 1 - epsilon)."""
    couple_outcomes: bool = False
    """Bound the next state and the reward as one outcome under do(a) (causalnav/bounds/coupled.py):
    value bounds never looser than the separate ones, tighter where a reward depends on the next state
    and both are uncertain at a pair. Dense or successor-list arenas; with bounds.delta the level is split three ways
    (rewards, transitions, their joint), so that everything still holds together with probability 1 - delta."""
    reward_by_entered_cell: bool = False
    """Prior knowledge of the task: a move that leaves its cell is paid according to the cell it enters
    and the hidden context only (a goal pays the same from whichever side the robot comes in). The
    pairs whose arrival the bounds make certain then share one reward interval per entered cell, the
    intersection of theirs (causalnav/bounds/pooling.py): valid whenever each pair's is, at no cost
    in delta. Data that contradict it (two such intervals that do not overlap) are an error naming both."""
    support_radius: int | None = None
    """Prior knowledge of the motion: a move from ``s`` ends in a free cell within this Manhattan
    distance of ``s`` (no macro-step of the simulator carries the robot further). Where it applies
    (``support_radius_at``) transitions are bounded over those cells; absent: ``support`` decides."""
    support_radius_at: Literal["all", "wind_cells"] = "all"
    """Where every cell within ``support_radius`` is allowed whatever the data showed: every cell, or
    only the cells known to be context-dependent (the simulator's wind cells, the tabular slips; the
    paper's 'expert knowledge'). Elsewhere the observed outcomes are kept, and a pair never seen gets
    every cell within the radius."""

    def __post_init__(self) -> None:
        if self.delta is not None and not (math.isfinite(self.delta) and 0 < self.delta < 1):
            raise ValueError(f"bounds.delta must lie in (0, 1), got {self.delta}")
        if self.method == "lp" and self.delta is not None:
            raise ValueError("bounds.method = 'lp' gives plug-in bounds; remove bounds.delta or use 'closed_form'")
        if self.method == "lp" and self.couple_outcomes:
            raise ValueError("bounds.couple_outcomes needs bounds.method = 'closed_form' (the paper's LP bounds rewards and transitions apart)")
        if self.method == "lp" and self.support_radius is not None:
            raise ValueError("bounds.support_radius needs bounds.method = 'closed_form'")
        if self.episodes < 1 or self.episode_length < 1:
            raise ValueError("bounds.episodes and bounds.episode_length must be positive")
        if self.episodes * self.episode_length > MAX_RECORDS:
            raise ValueError(f"bounds.episodes x bounds.episode_length = {self.episodes * self.episode_length:.3g} records, over the limit {MAX_RECORDS:.0e}")
        if not (math.isfinite(self.theorem1_target_weight) and self.theorem1_target_weight > 0):
            raise ValueError("bounds.theorem1_target_weight must be positive")
        if not (math.isfinite(self.behaviour_floor) and 0.0 <= self.behaviour_floor <= 1.0 / N_ACTIONS):
            raise ValueError(f"bounds.behaviour_floor must lie in [0, 1/{N_ACTIONS}] (every action at least f), got {self.behaviour_floor}")
        if self.support_radius is not None and self.support_radius < 1:
            raise ValueError(f"bounds.support_radius must be at least 1, got {self.support_radius}")
