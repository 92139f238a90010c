"""The bounds stage of every job: from observational data and what is known about the world to intervals, value bounds and the naive baseline.

Every path (exact joints, a sampled demonstrator, a user's dataset, the simulator) calls
:func:`bounds_from_data`, which hands the one bounds mechanism
(:func:`causalnav.bounds.model_intervals`) the config's prior knowledge: the supports,
the terminal states (the scenario's goals), the motion radius and the cells known to be
context-dependent, and the finite-sample level.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from causalnav.bounds import (
    ContradictedPoolingError,
    ModelIntervals,
    NaiveBaseline,
    ReachableSupport,
    ValueBounds,
    interval_value_iteration,
    max_min_policy,
    model_intervals,
    naive_baseline,
    pool_entry_rewards,
)
from causalnav.bounds.floor import InfeasibleFloorError, floor_text
from causalnav.bounds.paper import PaperValueBounds, paper_value_bounds
from causalnav.configio import ConfigError
from causalnav.experiments import seeds
from causalnav.experiments.config import RunConfig
from causalnav.tabular.arena import ACTION_NAMES
from causalnav.tabular.demonstrator import Transitions, collect, demonstrator_policy
from causalnav.tabular.model import Solution, learner_optimum, policy_value
from causalnav.tabular.observational import ObservationalData, empirical_joints, exact_joints
from causalnav.tabular.scenario import Scenario, build_model
from causalnav.tabular.support import support_mask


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
        naive: value iteration on the naive, confounded model, and its policy's true return.
    """

    scenario: Scenario
    policy: np.ndarray
    data: ObservationalData
    intervals: ModelIntervals
    values: ValueBounds
    paper_values: PaperValueBounds
    optimum: Solution
    naive: NaiveBaseline

    @property
    def naive_policy_return(self) -> np.ndarray:
        """True value of the naive greedy policy, shape (S,)."""
        return self.naive.true_return

    @property
    def max_min_policy_return(self) -> np.ndarray:
        """True value of the bounds' max-min policy ``argmax_a Q_lo`` (:func:`causalnav.bounds.max_min_policy`), shape (S,)."""
        return policy_value(self.scenario.model, max_min_policy(self.values.Q_lo))


def records_data(recs: Transitions, model, *, outcomes: bool, take: slice | np.ndarray = slice(None)) -> ObservationalData:
    """The plug-in joints of records (those of ``take``) over the model's reward alphabet, never grown by the data
    (the loaders refuse every other reward); with ``outcomes`` also the joint of next state and reward.

    Args:
        recs: the records, N of them.
        model: the config's model (dense or successor lists): its ``n_states``, ``n_actions`` and ``reward_values``.
        take: which records, a slice or an index array into the N.
    """
    return empirical_joints(recs.state[take], recs.action[take], recs.next_state[take], recs.reward[take], n_states=model.n_states,
                            n_actions=model.n_actions, reward_values=model.reward_values, outcomes=outcomes)


def observational_data(config: RunConfig, scenario: Scenario, policy: np.ndarray, rng: np.random.Generator) -> ObservationalData:
    """The exact joints, or a sampled demonstrator dataset's plug-in joints, per ``config.bounds.data``."""
    b = config.bounds
    if b.data == "exact":
        return exact_joints(scenario.model, policy, outcomes=b.couple_outcomes)
    recs = collect(scenario, policy, episodes=b.episodes, episode_length=b.episode_length, rng=rng, mode=b.collection)
    return records_data(recs, scenario.model, outcomes=b.couple_outcomes)


def prior_transition_support(config: RunConfig, scenario: Scenario, data: ObservationalData) -> ReachableSupport | None:
    """The transition support the config's ``bounds.support_radius`` implies, or None.

    A move from ``s`` may end within ``config.support_radii`` arena moves of ``s`` through free
    cells (:func:`causalnav.tabular.support.support_mask`: the same declaration the dataset
    loader checks the records against). At the context cells (``support_radius_at =
    "wind_cells"``: the simulator's wind cells, else the scenario's slips) or everywhere
    (``"all"``), every such cell is allowed whatever the data showed.

    A large arena's (successor-list) joint always gets the declared support, radius 1 unless
    ``bounds.support_radius`` says more: that is where its pairs without records may go.
    Bounds vacuous over every cell, which a small arena's pairs without records get when no
    radius is declared, cannot be held on successor lists (and would say nothing).
    """
    b = config.bounds
    listed = not isinstance(data.transition_joint, np.ndarray)
    if b.support_radius is None and not listed:
        return None
    arena = scenario.arena
    widen = None
    if b.support_radius is not None:
        if b.support_radius_at == "all":
            widen = np.ones(arena.n_states, dtype=bool)
        else:
            widen = np.zeros(arena.n_states, dtype=bool)
            widen[[arena.state_index(c) for c in config.context_cells()]] = True
    return ReachableSupport(support_mask(arena, config.support_radii(arena)), widen)


def bounds_from_data(config: RunConfig, scenario: Scenario, policy: np.ndarray, data: ObservationalData) -> BoundsResult:
    """Causal intervals, value bounds and the naive baseline from given observational data.

    Terminal states are the scenario's absorbing states (its goals): reward 0 and a
    self-loop in the intervals and in the naive model, whatever the data say.

    """
    m = scenario.model
    b = config.bounds
    terminal = m.absorbing
    if b.couple_outcomes and data.outcome_joint is None:
        raise ConfigError("bounds.couple_outcomes needs the joint of next state and reward, which these data were read without")
    # With the coupled bounds a third family (the joint) shares the finite-sample level: rewards and
    # transitions get 2/3 of delta (delta / (3 S) per state and family), the joint the rest.
    delta = b.delta * 2.0 / 3.0 if b.couple_outcomes and b.delta is not None else b.delta
    def intervals_at(floor: float) -> ModelIntervals:
        return model_intervals(data, method=b.method, support=b.support, delta=delta, terminal=terminal,
                               transition_support=prior_transition_support(config, scenario, data),
                               behaviour_floor=floor, concentration=b.reward_concentration)

    try:
        intervals = intervals_at(b.behaviour_floor)
    except InfeasibleFloorError as exc:
        raise _floor_contradicted(exc, scenario, b.behaviour_floor, largest=largest_admitted_floor(intervals_at, exc)) from exc
    except ValueError as exc:
        if isinstance(data.transition_joint, np.ndarray):
            raise
        # What a large arena's successor lists cannot take (the LP, global support): a setting to change.
        raise ConfigError(f"the arena has {m.n_states} free cells, so its bounds are computed on successor lists: {exc}") from None
    if b.reward_by_entered_cell:
        intervals = _pooled(intervals, scenario, terminal)
    if b.couple_outcomes:
        try:
            values = coupled_values(config, data, intervals, terminal, m.gamma)
        except InfeasibleFloorError as exc:  # the joint's confidence box, wider than the margins', can contradict the floor alone
            raise _floor_contradicted(exc, scenario, b.behaviour_floor) from exc
    else:
        values = interval_value_iteration(intervals.r_lo, intervals.r_hi, intervals.p_lo, intervals.p_hi, m.gamma)
    r_min, r_max = float(data.reward_values.min()), float(data.reward_values.max())
    paper = paper_value_bounds(
        values, intervals.r_lo, intervals.r_hi, intervals.p_lo, intervals.p_hi,
        reward_min=r_min, reward_max=r_max, gamma=m.gamma, target_weight=b.theorem1_target_weight,
    )
    return BoundsResult(
        scenario=scenario,
        policy=policy,
        data=data,
        intervals=intervals,
        values=values,
        paper_values=paper,
        optimum=learner_optimum(m),
        naive=naive_baseline(data, m, terminal=terminal),
    )


def _pooled(intervals: ModelIntervals, scenario: Scenario, terminal: np.ndarray) -> ModelIntervals:
    """``intervals`` with the rewards of certain entries into a cell pooled (``bounds.reward_by_entered_cell``)."""
    try:
        pooled = pool_entry_rewards(intervals.r_lo, intervals.r_hi, intervals.p_lo, terminal=terminal)
    except ContradictedPoolingError as exc:
        def pair(p, iv):
            s, a = p
            return f"{ACTION_NAMES[a + 1]} from {list(scenario.cell(s))} [{iv[0]:.4g}, {iv[1]:.4g}]"

        raise ConfigError(f"bounds.reward_by_entered_cell: the data contradict it at cell {list(scenario.cell(exc.cell))}: the moves "
                          f"into it cannot share one reward interval ({pair(exc.low_pair, exc.interval_low)} against "
                          f"{pair(exc.high_pair, exc.interval_high)}). Its payout depends on more than the cell entered; "
                          f"set bounds.reward_by_entered_cell = false (with bounds.delta, the bounds' 1 - delta event may also have failed)") from None
    return dataclasses.replace(intervals, r_lo=pooled.r_lo, r_hi=pooled.r_hi)


#: At most this many bound computations look for the data's largest floor after a refused one.
LARGEST_FLOOR_TRIES = 50


def largest_admitted_floor(intervals_at, exc: InfeasibleFloorError) -> float | None:
    """The largest behaviour floor every state's records admit, found from a refusal: ``None`` if not found.

    A state refuses a floor above the largest its box admits (``exc.largest_floor``) and admits
    every floor up to it, and the boxes do not depend on the floor. So lowering the floor to each
    refusal's largest, until no state refuses, ends at the smallest of the states' largest floors:
    the data's own. Each step lowers it, so it takes at most one step per state that refuses.

    Args:
        intervals_at: ``callable(floor)`` computing the bounds, raising :class:`InfeasibleFloorError`.
        exc: the refusal of the floor that was asked for.
    """
    f = exc.largest_floor
    for _ in range(LARGEST_FLOOR_TRIES):
        if not np.isfinite(f):
            return None  # a refusal that does not say (the response-type LP's)
        try:
            intervals_at(f)
            return f
        except InfeasibleFloorError as again:
            if not again.largest_floor < f:
                return None
            f = again.largest_floor
    return None


def _floor_contradicted(exc: InfeasibleFloorError, scenario: Scenario, floor: float, largest: float | None = None) -> ConfigError:
    """The user's error for a floor the data contradict, naming the cell and the paper's action, and (if known) the
    largest floor the data admit at every state together."""
    if exc.state is None:
        where = "some state"
    else:
        where = f"cell {scenario.cell(exc.state)}" + (f", action {exc.action + 1} ({ACTION_NAMES[exc.action + 1]})" if exc.action >= 0 else "")
    overall = "" if largest is None else f"; at every state together the data admit a floor of at most {floor_text(largest)}"
    return ConfigError(f"bounds.behaviour_floor = {floor} contradicts the demonstrator's data at {where}: {exc.reason}{overall}")


def coupled_values(config: RunConfig, data: ObservationalData, intervals: ModelIntervals, terminal: np.ndarray,
                   gamma: float) -> ValueBounds:
    """Value bounds from the joint law of next state and reward (:mod:`causalnav.bounds.coupled`), never looser
    than the separate ones: each backup also takes the separate intervals' (valid on the same event)."""
    from causalnav.bounds.coupled import MAX_OUTCOME_CELLS, coupled_value_iteration, listed_outcomes, outcome_box, outcome_support
    from causalnav.bounds.value import SuccessorIntervals, as_successor_intervals

    b = config.bounds
    S, A, R = data.reward_joint.shape
    listed = isinstance(intervals.p_hi, SuccessorIntervals)
    # Dense: every (s', r) of every pair; successor lists: K slots per pair, times R.
    cells = S * A * (intervals.p_hi.succ.shape[-1] if listed else S) * R
    if cells > MAX_OUTCOME_CELLS:
        raise ConfigError(f"bounds.couple_outcomes: the joint of next state and reward has {cells:,} cells, "
                          f"over the limit {MAX_OUTCOME_CELLS:,}; set it to false for an arena this large")
    finite = b.delta is not None and data.counts is not None
    if listed:
        kernel = intervals.p_hi
        allowed = kernel.hi > 0
        joint, index = listed_outcomes(data.outcome_joint, kernel.succ, R, allowed)
    else:
        kernel = as_successor_intervals(intervals.p_lo, intervals.p_hi)
        joint, index, allowed = data.outcome_joint, None, intervals.p_hi > 0
    mask = outcome_support(joint, allowed, support=b.support)
    m_lo, m_hi = outcome_box(joint, mask, behaviour_floor=b.behaviour_floor, counts=data.counts,
                             level=b.delta / (3 * S) if finite else None, terminal=terminal)
    # The separate bounds first: the fast interval value iteration, and the start that lets the coupled one stop
    # after a sweep or two where coupling changes little (see coupled_value_iteration's start).
    apart = interval_value_iteration(intervals.r_lo, intervals.r_hi, intervals.p_lo, intervals.p_hi, gamma)
    return coupled_value_iteration(m_lo, m_hi, data.reward_values, gamma, terminal=terminal,
                                   separate=(intervals.r_lo, intervals.r_hi, kernel), outcome_index=index,
                                   start=(apart.V_lo, apart.V_hi))


def compute_bounds(config: RunConfig, *, rng: np.random.Generator | None = None) -> BoundsResult:
    """The whole bounds stage of a tabular run.

    Args:
        rng: generator for sampled demonstrator data; defaults to one seeded from ``config.seed``.
    """
    scenario = build_model(config.scenario)
    policy = demonstrator_policy(scenario, config.demonstrator)
    rng = rng if rng is not None else np.random.default_rng([config.seed, seeds.TABULAR_DATA])
    data = observational_data(config, scenario, policy, rng)
    return bounds_from_data(config, scenario, policy, data)
