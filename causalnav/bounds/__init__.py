"""Causal bounds on rewards, transitions and optimal values from context-free observational data.

Pure numpy / scipy; the LP (cvxpy + HiGHS) is imported only when used.
"""

from causalnav.bounds.causal import chernoff_lower, reward_bounds, transition_bounds
from causalnav.bounds.config import BoundsConfig
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.bounds.intervals import (
    ModelIntervals,
    ReachableSupport,
    model_intervals,
    per_state_level,
    transition_support_mask,
    unobserved_pairs,
)
from causalnav.bounds.naive import NaiveBaseline, naive_baseline, naive_model
from causalnav.bounds.paper import PaperValueBounds, appendix_b_q_bounds, paper_value_bounds, theorem1_bounds
from causalnav.bounds.pooling import ContradictedPoolingError, PooledRewards, certain_entries, pool_entry_rewards
from causalnav.bounds.value import SuccessorIntervals, ValueBounds, interval_value_iteration, max_min_policy


def __getattr__(name):
    # The LP pulls in cvxpy; load it on first use only.
    if name in ("lp_reward_bounds", "lp_transition_bounds", "InfeasiblePriorError"):
        from causalnav.bounds import lp

        return getattr(lp, name)
    raise AttributeError(name)


__all__ = [
    "reward_bounds",
    "transition_bounds",
    "chernoff_lower",
    "BoundsConfig",
    "interval_value_iteration",
    "max_min_policy",
    "ValueBounds",
    "SuccessorIntervals",
    "ModelIntervals",
    "model_intervals",
    "per_state_level",
    "transition_support_mask",
    "ReachableSupport",
    "unobserved_pairs",
    "naive_model",
    "naive_baseline",
    "NaiveBaseline",
    "theorem1_bounds",
    "appendix_b_q_bounds",
    "paper_value_bounds",
    "PaperValueBounds",
    "lp_reward_bounds",
    "lp_transition_bounds",
    "InfeasiblePriorError",
    "InfeasibleFloorError",
    "pool_entry_rewards",
    "certain_entries",
    "PooledRewards",
    "ContradictedPoolingError",
]
