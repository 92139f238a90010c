"""Random confounded problems with a goal, and their causal bounds, for the tests of the learners that use the bounds."""

from __future__ import annotations

import numpy as np
from conftest import random_confounding_policy

from causalnav.bounds import interval_value_iteration, model_intervals
from causalnav.tabular.model import ContextualMDP, learner_optimum

REWARDS = np.array([-1.0, 0.0, 2.0, 6.0])
"""Every step costs 1; entering the goal pays 0, 2 or 6, with context-dependent odds; the goal pays 0 after."""


def random_goal_mdp(rng: np.random.Generator, S: int = 5, A: int = 3, U: int = 2, *, deterministic: bool = False,
                    gamma: float = 0.9) -> ContextualMDP:
    """A random contextual MDP with an absorbing goal (the last state) and the start at state 0.

    Each (s, a) has up to 3 random successors (the goal among the candidates), each context
    its own distribution over them and its own odds of the goal's payouts, so the context
    confounds a demonstrator that sees it. ``deterministic``: one successor and one payout
    per (s, a), the same under every context (no noise for the learner).
    """
    goal = S - 1
    P = np.zeros((U, S, A, S))
    R = np.zeros((U, S, A, S, len(REWARDS)))
    for s in range(S):
        for a in range(A):
            if s == goal:
                P[:, s, a, s] = 1.0
                R[:, s, a, s, 1] = 1.0
                continue
            k = 1 if deterministic else int(rng.integers(1, 4))
            succ = rng.choice(S, size=k, replace=False)
            pay = rng.integers(1, len(REWARDS))
            for u in range(U):
                w = rng.dirichlet(np.ones(k)) * (rng.random(k) > 0.2)
                if w.sum() == 0:
                    w[rng.integers(k)] = 1.0
                P[u, s, a, succ] = w / w.sum()
                for s2 in succ:
                    if s2 != goal:
                        R[u, s, a, s2, 0] = 1.0
                    elif deterministic:
                        R[u, s, a, s2, pay] = 1.0
                    else:
                        odds = rng.dirichlet(np.ones(len(REWARDS))) * (rng.random(len(REWARDS)) > 0.4)
                        R[u, s, a, s2] = odds / odds.sum() if odds.sum() > 0 else np.eye(len(REWARDS))[-1]
    absorbing = np.zeros(S, dtype=bool)
    absorbing[goal] = True
    return ContextualMDP(P=P, reward_values=REWARDS, reward_probs=R, rho=rng.dirichlet(np.ones(U)), start=np.eye(S)[0],
                         gamma=gamma, absorbing=absorbing, timing="per_step")


def causal_bounds(model: ContextualMDP, rng: np.random.Generator, floor: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """The exact causal bounds ``(Q_lo, Q_hi)`` from a confounding demonstrator whose every action has probability >= ``floor``."""
    from causalnav.tabular.observational import exact_joints

    pi = random_confounding_policy(rng, model.n_contexts, model.n_states, model.n_actions, floor=floor)
    iv = model_intervals(exact_joints(model, pi), support="observed", terminal=model.absorbing, behaviour_floor=floor)
    vb = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, model.gamma)
    return vb.Q_lo, vb.Q_hi


def action_gap(Q: np.ndarray, absorbing: np.ndarray) -> float:
    """Smallest gap between the optimal value and the best strictly suboptimal action, over non-absorbing states."""
    gap = np.inf
    for row in Q[~absorbing]:
        worse = row[row < row.max() - 1e-9]
        if worse.size:
            gap = min(gap, float(row.max() - worse.max()))
    return gap


def problems(n: int, *, min_gap: float = 0.25, deterministic: bool = False, floor: float = 0.25, S: int = 5, A: int = 3):
    """The first ``n`` problems (by seed) whose action gap is at least ``min_gap``: ``(seed, model, Q_lo, Q_hi)``."""
    out = []
    seed = 0
    while len(out) < n:
        rng = np.random.default_rng(seed)
        model = random_goal_mdp(rng, S=S, A=A, deterministic=deterministic)
        if action_gap(learner_optimum(model).Q, model.absorbing) >= min_gap:
            out.append((seed, model, *causal_bounds(model, rng, floor)))
        seed += 1
    return out
