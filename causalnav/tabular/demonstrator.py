"""The context-aware demonstrator: its policy and the data it records without the context."""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass(frozen=True)
class Transitions:
    """Context-free demonstrator records; every array has shape (N,).

    Attributes:
        state, action, next_state: 0-based indices. reward: the reward received.
        episode: the episode each record came from (-1 for independent samples).
    """

    state: np.ndarray
    action: np.ndarray
    next_state: np.ndarray
    reward: np.ndarray
    episode: np.ndarray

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

    Args:
        policy: ``pi(a | s, u)``, shape (U, S, A).
    """
    model = scenario.model
    if not hasattr(model, "P"):
        raise ValueError(f"sampled demonstrator data are not implemented for a successor-list (large) model of "
                         f"{model.n_states} states; use bounds.data = 'exact'")
    S, A = model.n_states, model.n_actions
    R_values = model.reward_values
    reward_law = model.reward_probs  # (U, S, A, S, R)
    recs: list[tuple[int, int, int, float, int]] = []
    if mode == "independent":
        free = np.flatnonzero(~model.absorbing)
        n = episodes * episode_length
        s_all = rng.choice(free, size=n)
        u_all = rng.choice(model.n_contexts, size=n, p=model.rho)
        for s, u in zip(s_all, u_all):
            a = rng.choice(A, p=policy[u, s])
            s2 = rng.choice(S, p=model.P[u, s, a])
            r = R_values[rng.choice(len(R_values), p=reward_law[u, s, a, s2])]
            recs.append((s, a, s2, r, -1))
    elif mode == "trajectories":
        for k in range(episodes):
            s = rng.choice(S, p=model.start)
            u = rng.choice(model.n_contexts, p=model.rho)
            for _ in range(episode_length):
                if model.timing == "per_step":
                    u = rng.choice(model.n_contexts, p=model.rho)
                a = rng.choice(A, p=policy[u, s])
                s2 = rng.choice(S, p=model.P[u, s, a])
                r = R_values[rng.choice(len(R_values), p=reward_law[u, s, a, s2])]
                recs.append((s, a, s2, r, k))
                s = s2
                if model.absorbing[s]:
                    break
    else:
        raise ValueError(f"collection mode must be 'trajectories' or 'independent', got {mode!r}")
    arr = np.array(recs, dtype=float).reshape(-1, 5)
    return Transitions(
        state=arr[:, 0].astype(int),
        action=arr[:, 1].astype(int),
        next_state=arr[:, 2].astype(int),
        reward=arr[:, 3],
        episode=arr[:, 4].astype(int),
    )
