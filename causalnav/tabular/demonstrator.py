"""The context-aware demonstrator: its policy and the data it records without the context."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from causalnav.tabular.arena import N_ACTIONS
from causalnav.tabular.model import value_iteration
from causalnav.tabular.scenario import Scenario, per_context_optimal_policies


@dataclass(frozen=True)
class DemonstratorRule:
    state: tuple[int, int]
    """The cell ``[x, y]`` this rule sets the demonstrator's action at."""
    actions: tuple[int, ...]
    """Paper action (1-4) chosen under each context ``u = 0, 1, ...``."""


@dataclass(frozen=True)
class DemonstratorConfig:
    epsilon: float = 0.3
    """Probability of not taking the chosen action; it is split evenly over the other
    actions (the paper: 0.7 on the chosen action, 0.1 on each of the other three)."""
    default: int | Literal["value_iteration"] = "value_iteration"
    """Action at states no rule covers: a paper action 1-4, or ``"value_iteration"`` for the
    per-context optimal action of the true model."""
    rules: tuple[DemonstratorRule, ...] = ()
    """Per-state, per-context actions, e.g. the policies printed in the paper."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"demonstrator.epsilon must lie in [0, 1], got {self.epsilon}")
        if isinstance(self.default, int) and not 1 <= self.default <= N_ACTIONS:
            raise ValueError(f"demonstrator.default must be an action 1-{N_ACTIONS} or 'value_iteration', got {self.default}")
        for rule in self.rules:
            if not all(1 <= a <= N_ACTIONS for a in rule.actions):
                raise ValueError(f"demonstrator rule at {list(rule.state)}: actions are numbered 1-{N_ACTIONS}")


def chosen_actions(scenario: Scenario, config: DemonstratorConfig) -> np.ndarray:
    """The demonstrator's chosen (pre-exploration) action per context and state, 0-based, shape (U, S)."""
    model = scenario.model
    U, S = model.n_contexts, model.n_states
    if config.default == "value_iteration":
        chosen = per_context_optimal_policies(model)
    else:
        chosen = np.full((U, S), config.default - 1, dtype=int)
    for rule in config.rules:
        if len(rule.actions) != U:
            raise ValueError(f"demonstrator rule at {list(rule.state)} gives {len(rule.actions)} actions but there are {U} contexts")
        try:
            s = scenario.state(rule.state)
        except KeyError as exc:
            raise ValueError(f"demonstrator rule: {exc.args[0]}") from None
        chosen[:, s] = np.asarray(rule.actions) - 1
    return chosen


def demonstrator_policy(scenario: Scenario, config: DemonstratorConfig) -> np.ndarray:
    """Epsilon-greedy context-aware policy ``pi(a | s, u)``, shape (U, S, A)."""
    chosen = chosen_actions(scenario, config)
    A = scenario.model.n_actions
    pi = np.full(chosen.shape + (A,), config.epsilon / (A - 1))
    np.put_along_axis(pi, chosen[..., None], 1.0 - config.epsilon, axis=-1)
    return pi


@dataclass(frozen=True)
class PolicyCheck:
    """Where the configured rules disagree with per-context value iteration."""

    state: list[int]
    context: int
    configured: int
    optimal: list[int]


def check_rules_against_value_iteration(scenario: Scenario, config: DemonstratorConfig, tol: float = 1e-9) -> list[PolicyCheck]:
    """Each rule's action against the set of per-context optimal actions (ties kept), paper numbering."""
    model = scenario.model
    r_u = model.expected_reward()
    out = []
    for u in range(model.n_contexts):
        Q = value_iteration(model.P[u], r_u[u], model.gamma).Q
        for rule in config.rules:
            s = scenario.state(rule.state)
            best = np.flatnonzero(Q[s] >= Q[s].max() - tol) + 1
            if rule.actions[u] not in best:
                out.append(PolicyCheck(state=list(rule.state), context=u, configured=rule.actions[u], optimal=best.tolist()))
    return out


def with_contexts_swapped(config: DemonstratorConfig, cell: tuple[int, int]) -> DemonstratorConfig | None:
    """The demonstrator with its per-context actions at ``cell`` in reverse order (two contexts: swapped).

    The paper's printed numbers at its second critical state follow from this demonstrator
    rather than from its printed policy; ``causalnav tables`` uses it to explain those rows
    and the ``*-as-published`` configs spell its rules out.

    Args:
        config: the demonstrator to change.
        cell: ``[x, y]`` of a state some rule of ``config`` sets.

    Returns:
        A copy of ``config`` with that rule's actions reversed, or None when no rule sets ``cell``.
    """
    if not any(tuple(rule.state) == tuple(cell) for rule in config.rules):
        return None
    rules = tuple(
        DemonstratorRule(state=rule.state, actions=tuple(reversed(rule.actions))) if tuple(rule.state) == tuple(cell) else rule
        for rule in config.rules
    )
    return replace(config, rules=rules)


@dataclass(frozen=True)
class Transitions:
    """Context-free demonstrator records; every array has shape (N,).

    Attributes:
        state, action, next_state: 0-based indices. reward: the reward received.
        episode: the episode each record came from (-1 for independent samples, each its own
            one-record episode).
        terminated: bool, optional: the record's ``s'`` is terminal (a goal or another absorbing
            state), as Gymnasium's ``terminated``; ``None`` when unknown.
        truncated: bool, optional: the episode was cut after this record (a time limit), as
            Gymnasium's ``truncated``; ``None`` when unknown.
    """

    state: np.ndarray
    action: np.ndarray
    next_state: np.ndarray
    reward: np.ndarray
    episode: np.ndarray
    terminated: np.ndarray | None = None
    truncated: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.state.shape[0])


def collect(
    scenario: Scenario,
    policy: np.ndarray,
    *,
    episodes: int,
    episode_length: int,
    rng: np.random.Generator,
    mode: Literal["trajectories", "independent"] = "trajectories",
) -> Transitions:
    """Run the demonstrator in the tabular model and record ``(s, a, s', r)`` without the context.

    ``trajectories``: episodes from the start distribution, the context drawn per the
    model's timing (per episode, or per step), stopping at an absorbing state.
    ``independent``: ``episodes * episode_length`` independent draws of a non-absorbing
    state (uniform) and a context (from the prior), one step each; the data's
    ``P(u | s)`` is then exactly the prior, which the formulas assume.

    ``terminated`` marks records entering an absorbing state; ``truncated`` the last record
    of an episode cut by ``episode_length`` (every independent draw not terminated).

    Args:
        policy: ``pi(a | s, u)``, shape (U, S, A).
    """
    return collect_with_contexts(scenario, policy, episodes=episodes, episode_length=episode_length, rng=rng, mode=mode)[0]


def _step_sampler(model) -> Callable[[int, int, int, np.random.Generator], tuple[int, float]]:
    """One environment step of the demonstrator: ``(u, s, a, rng) -> (s', r)``, for a dense or a successor-list model.

    The successor-list model draws from the same distributions with the same generator calls
    as the dense one: ``rng.choice`` over the successor slots in ascending state order is the
    choice over all states, whose zero entries leave the cumulative sums unchanged (a state
    listed twice with probability 0 in one slot is never drawn through that slot). So the two
    representations of one arena give the same records from one seed (tested on the shipped
    maps), and a large arena's dataset is what its dense model would give, without the
    (S, A, S) kernel.
    """
    R_values = model.reward_values
    n_rewards = len(R_values)
    if hasattr(model, "P"):
        P, reward_law = model.P, model.reward_probs  # (U, S, A, S), (U, S, A, S, R)

        def dense(u: int, s: int, a: int, rng: np.random.Generator) -> tuple[int, float]:
            s2 = rng.choice(model.n_states, p=P[u, s, a])
            return int(s2), float(R_values[rng.choice(n_rewards, p=reward_law[u, s, a, s2])])

        return dense
    succ, probs, slot_law = model.succ, model.probs, model.reward_probs  # (S, A, K), (U, S, A, K), (U, S, A, K, R)
    ascending = np.argsort(succ, axis=2, kind="stable")  # each (s, a)'s successor slots in ascending state order

    def listed(u: int, s: int, a: int, rng: np.random.Generator) -> tuple[int, float]:
        # A slot is drawn, then its payout: a state listed in two slots gets the sum of their
        # probabilities and the mix of their payout laws, as in the dense model.
        order = ascending[s, a]
        k = order[rng.choice(len(order), p=probs[u, s, a, order])]
        return int(succ[s, a, k]), float(R_values[rng.choice(n_rewards, p=slot_law[u, s, a, k])])

    return listed


def collect_with_contexts(
    scenario: Scenario,
    policy: np.ndarray,
    *,
    episodes: int,
    episode_length: int,
    rng: np.random.Generator,
    mode: Literal["trajectories", "independent"] = "trajectories",
) -> tuple[Transitions, np.ndarray]:
    """Run the demonstrator in the tabular model: context-free records, and apart from them the hidden contexts.

    The records are those of :func:`collect` (the same draws from ``rng``); the contexts,
    shape (N,), are the ground truth of each record, for evaluation only (they never enter
    a dataset's records; a Minari dataset keeps them in ``infos``). Modes and arguments as in :func:`collect`.
    """
    model = scenario.model
    S, A = model.n_states, model.n_actions
    step = _step_sampler(model)
    recs: list[tuple[int, int, int, float, int, int, int]] = []  # (s, a, s', r, episode, truncated, u)
    if mode == "independent":
        free = np.flatnonzero(~model.absorbing)
        n = episodes * episode_length
        s_all = rng.choice(free, size=n)
        u_all = rng.choice(model.n_contexts, size=n, p=model.rho)
        for s, u in zip(s_all, u_all):
            a = rng.choice(A, p=policy[u, s])
            s2, r = step(u, s, a, rng)
            recs.append((s, a, s2, r, -1, 1, u))
    elif mode == "trajectories":
        for k in range(episodes):
            s = rng.choice(S, p=model.start)
            u = rng.choice(model.n_contexts, p=model.rho)
            for t in range(episode_length):
                if model.timing == "per_step":
                    u = rng.choice(model.n_contexts, p=model.rho)
                a = rng.choice(A, p=policy[u, s])
                s2, r = step(u, s, a, rng)
                recs.append((s, a, s2, r, k, int(t == episode_length - 1), u))
                s = s2
                if model.absorbing[s]:
                    break
    else:
        raise ValueError(f"collection mode must be 'trajectories' or 'independent', got {mode!r}")
    arr = np.array(recs, dtype=float).reshape(-1, 7)
    next_state = arr[:, 2].astype(int)
    terminated = model.absorbing[next_state]
    records = Transitions(
        state=arr[:, 0].astype(int),
        action=arr[:, 1].astype(int),
        next_state=next_state,
        reward=arr[:, 3],
        episode=arr[:, 4].astype(int),
        terminated=terminated,
        truncated=(arr[:, 5] > 0) & ~terminated,
    )
    return records, arr[:, 6].astype(int)
