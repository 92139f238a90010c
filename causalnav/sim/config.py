"""MuJoCo testbed configuration (the ``[mujoco]`` table of a run config).

Placeholder: the MuJoCo issue fills this in. Must stay importable without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MujocoConfig:
    cell_size: float = 1.0
    """Edge of one arena cell, metres."""
