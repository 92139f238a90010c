"""From a run config to bounds: scenario, demonstrator, observational data, causal intervals and value bounds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.bounds import ModelIntervals, ValueBounds, interval_value_iteration, model_intervals, naive_model
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.bounds.paper import PaperValueBounds, paper_value_bounds
from causalnav.config import RunConfig
from causalnav.configio import ConfigError
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.model import Solution, learner_optimum, policy_value, value_iteration
from causalnav.tabular.observational import ObservationalData, empirical_joints, exact_joints
from causalnav.tabular.scenario import Scenario, build_model


@dataclass(frozen=True)
class BoundsResult:
    """Everything the bounds stage of a run produces.

    Attributes:
        scenario: the built scenario (arena + true model; ground truth only).
        policy: demonstrator ``pi(a | s, u)``, shape (U, S, A).
        data: the observational joints the learner may use.
        intervals: causal reward / transition intervals, all (s, a).
        values: exact value bounds (interval value iteration).
        paper_values: the paper's Theorem 1 + Appendix B bounds.
        optimum: ``V*``, ``Q*`` of the learner's problem (marginal MDP).
        naive: value iteration on the naive, confounded model.
        naive_policy_return: true value of the naive greedy policy, shape (S,).
    """

    scenario: Scenario
    policy: np.ndarray
    data: ObservationalData
    intervals: ModelIntervals
    values: ValueBounds
    paper_values: PaperValueBounds
    optimum: Solution
    naive: Solution
    naive_policy_return: np.ndarray


def observational_data(config: RunConfig, scenario: Scenario, policy: np.ndarray, rng: np.random.Generator) -> ObservationalData:
    """The exact joints, or a sampled demonstrator dataset's plug-in joints, per ``config.bounds.data``."""
    b = config.bounds
    if b.data == "exact":
        return exact_joints(scenario.model, policy)
    recs = collect(scenario, policy, episodes=b.episodes, episode_length=b.episode_length, rng=rng, mode=b.collection)
    m = scenario.model
    return empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions, reward_values=m.reward_values)


def bounds_from_data(config: RunConfig, scenario: Scenario, policy: np.ndarray, data: ObservationalData) -> BoundsResult:
    """Causal intervals, value bounds and the naive baseline from given observational data."""
    m = scenario.model
    b = config.bounds
    try:
        intervals = model_intervals(data, method=b.method, support=b.support, delta=b.delta, behaviour_floor=b.behaviour_floor)
    except InfeasibleFloorError as exc:
        where = f"cell {scenario.cell(exc.state)}, action {exc.action + 1}" if exc.state is not None and exc.action >= 0 else "some state"
        raise ConfigError(f"bounds.behaviour_floor = {b.behaviour_floor} contradicts the demonstrator's data at {where}: {exc}") from exc
    values = interval_value_iteration(intervals.r_lo, intervals.r_hi, intervals.p_lo, intervals.p_hi, m.gamma)
    r_min, r_max = float(data.reward_values.min()), float(data.reward_values.max())
    paper = paper_value_bounds(
        values, intervals.r_lo, intervals.r_hi, intervals.p_lo, intervals.p_hi,
        reward_min=r_min, reward_max=r_max, gamma=m.gamma, target_weight=b.theorem1_target_weight,
    )
    P_hat, r_hat = naive_model(data)
    naive = value_iteration(P_hat, r_hat, m.gamma)
    return BoundsResult(
        scenario=scenario,
        policy=policy,
        data=data,
        intervals=intervals,
        values=values,
        paper_values=paper,
        optimum=learner_optimum(m),
        naive=naive,
        naive_policy_return=policy_value(m, naive.policy),
    )


def compute_bounds(config: RunConfig, *, rng: np.random.Generator | None = None) -> BoundsResult:
    """The whole bounds stage of a tabular run.

    Args:
        rng: generator for sampled demonstrator data; defaults to one seeded from ``config.seed``.
    """
    scenario = build_model(config.scenario)
    policy = demonstrator_policy(scenario, config.demonstrator)
    rng = rng if rng is not None else np.random.default_rng([config.seed, 1])
    data = observational_data(config, scenario, policy, rng)
    return bounds_from_data(config, scenario, policy, data)
