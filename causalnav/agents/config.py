"""Learner configuration (the ``[learning]`` table of a run config).

Placeholder: the agents issue fills this in.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LearningConfig:
    trials: int = 10
    """Independent seeded trials per method."""
