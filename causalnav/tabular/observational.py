"""Observational joints ``P(a, r | s)`` and ``P(a, s' | s)``: exact from the model, or estimated from records."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from causalnav.tabular.model import ContextualMDP


@dataclass(frozen=True)
class ObservationalData:
    """Per-state observational joints, what the learner may use.

    Attributes:
        reward_joint: shape (S, A, R), ``P(A=a, r=values[j] | s)``; rows of unseen states are 0.
        transition_joint: shape (S, A, S), ``P(A=a, S'=k | s)``; or, for large arenas, a
            scipy.sparse matrix of shape (S * A, S) with row ``s * A + a``.
        reward_values: shape (R,), the reward alphabet.
        counts: shape (S,), samples per state (``None`` for exact joints).
        outcome_joint: shape (S, A, S, R), ``P(A=a, S'=k, r=values[j] | s)``, the joint of the
            next state and the reward that :mod:`causalnav.bounds.coupled` bounds; for large
            arenas a scipy.sparse matrix of shape (S * A, S * R) with row ``s * A + a`` and
            column ``k * R + j``. Only when asked for (``outcomes=True``), else ``None``. Its
            margins are the two joints above.
    """

    reward_joint: np.ndarray
    transition_joint: np.ndarray
    reward_values: np.ndarray
    counts: np.ndarray | None = None
    outcome_joint: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        return self.reward_joint.shape[0]

    def action_probs(self) -> np.ndarray:
        """``P(A=a | s)``, shape (S, A)."""
        if not isinstance(self.transition_joint, np.ndarray):
            return np.asarray(self.transition_joint.sum(axis=1)).reshape(self.reward_joint.shape[:2])
        return self.transition_joint.sum(-1)


def exact_joints(model: ContextualMDP, policy: np.ndarray, *, outcomes: bool = False) -> ObservationalData:
    """The paper's observational distribution ``P(r, a | s) = sum_u P(r | s, a, u) pi(a | s, u) rho(u)``.

    Exact for data whose context at a sample is independent of the state it was drawn
    at (per-step contexts, or independent (state, context) samples). With one context
    per episode and trajectories, the data's ``P(u | s)`` replaces ``rho(u)``.

    Args:
        policy: demonstrator ``pi(a | s, u)``, shape (U, S, A).
        outcomes: also the joint of next state and reward (``outcome_joint``; sparse for a successor-list model).
    """
    w = model.rho[:, None, None] * policy  # (U, S, A) = P(u) pi(a|s,u)
    return _joints_under(model, w, outcomes)


def _joints_under(model: ContextualMDP, w: np.ndarray, outcomes: bool) -> ObservationalData:
    """The joints when ``P(u, a | s) = w[u, s, a]``, shape (U, S, A)."""
    reward_joint = np.einsum("usa,usaj->saj", w, model.reward_distribution())
    if not isinstance(model, ContextualMDP):  # successor lists: a sparse joint
        transition_joint = model.kernel_matrix(np.einsum("usa,usak->sak", w, model.probs))
        outcome_joint = None
        if outcomes:
            slots = np.einsum("usa,usak,usakj->sakj", w, model.probs, model.reward_probs)  # (S, A, K, R)
            outcome_joint = listed_outcome_matrix(model.succ, slots)
        return ObservationalData(reward_joint, transition_joint, model.reward_values.copy(), None, outcome_joint)
    transition_joint = np.einsum("usa,usat->sat", w, model.P)
    outcome_joint = np.einsum("usa,usat,usatj->satj", w, model.P, model.reward_probs) if outcomes else None
    return ObservationalData(reward_joint, transition_joint, model.reward_values.copy(), None, outcome_joint)


def listed_outcome_matrix(succ: np.ndarray, slots: np.ndarray):
    """A joint of next state and reward given on successor lists, as the sparse (S * A, S * R) matrix of ``outcome_joint``.

    Args:
        succ: shape (S, A, K), the successor of each slot (padding slots carry no mass).
        slots: shape (S, A, K, R), ``P(A = a, S' = succ[s, a, k], r = values[j] | s)``.
    """
    import scipy.sparse as sp

    S, A, K, R = slots.shape
    rows = np.broadcast_to(np.arange(S * A).reshape(S, A, 1, 1), slots.shape)
    cols = succ[..., None] * R + np.arange(R)
    keep = slots > 0
    return sp.csr_matrix((slots[keep], (rows[keep], cols[keep])), shape=(S * A, S * R))


def empirical_joints(
    state: np.ndarray,
    action: np.ndarray,
    next_state: np.ndarray,
    reward: np.ndarray,
    *,
    n_states: int,
    n_actions: int,
    reward_values: np.ndarray | None = None,
    sparse: bool | None = None,
    outcomes: bool = False,
) -> ObservationalData:
    """Plug-in joints from context-free records, with the sample count per state.

    Args:
        state, action, next_state: 0-based indices, shape (N,).
        reward: shape (N,).
        reward_values: the alphabet; defaults to the distinct rewards seen.
        sparse: return the transition joint as a sparse (S * A, S) matrix; ``None``: above
            2,000 states (a dense one would take gigabytes).
        outcomes: also the joint of next state and reward (``outcome_joint``; sparse when the transition joint is).

    Raises:
        ValueError: a reward not in ``reward_values``, or an index out of range.
    """
    values = np.unique(reward) if reward_values is None else np.asarray(reward_values, dtype=float)
    j = np.searchsorted(values, reward)
    j_clip = np.clip(j, 0, len(values) - 1)
    if len(reward) and not np.allclose(values[j_clip], reward):
        bad = int(np.flatnonzero(~np.isclose(values[j_clip], reward))[0])
        raise ValueError(f"record {bad}: reward {reward[bad]} is not in the reward alphabet {values.tolist()}")
    for name, arr, hi in (("state", state, n_states), ("action", action, n_actions), ("next_state", next_state, n_states)):
        if len(arr) and (arr.min() < 0 or arr.max() >= hi):
            bad = int(np.flatnonzero((arr < 0) | (arr >= hi))[0])
            raise ValueError(f"record {bad}: {name} {arr[bad]} is out of range 0..{hi - 1}")
    counts = np.bincount(state, minlength=n_states).astype(float)
    rj = np.zeros((n_states, n_actions, len(values)))
    np.add.at(rj, (state, action, j_clip), 1.0)
    denom = np.maximum(counts, 1.0)[:, None, None]
    if sparse or (sparse is None and n_states > 2000):
        import scipy.sparse as sp

        rows = np.asarray(state) * n_actions + np.asarray(action)
        weight = 1.0 / denom.ravel()[state]
        tj = sp.csr_matrix((weight, (rows, next_state)), shape=(n_states * n_actions, n_states))
        oj = None
        if outcomes:  # duplicates are summed: one column per (next state, reward value)
            oj = sp.csr_matrix((weight, (rows, np.asarray(next_state) * len(values) + j_clip)),
                               shape=(n_states * n_actions, n_states * len(values)))
        return ObservationalData(rj / denom, tj, values, counts.astype(int), oj)
    tj = np.zeros((n_states, n_actions, n_states))
    np.add.at(tj, (state, action, next_state), 1.0)
    oj = None
    if outcomes:
        oj = np.zeros((n_states, n_actions, n_states, len(values)))
        np.add.at(oj, (state, action, next_state, j_clip), 1.0)
        oj /= denom[..., None]
    return ObservationalData(rj / denom, tj / denom, values, counts.astype(int), oj)


def demonstrator_context_weights(model: ContextualMDP, policy: np.ndarray, episode_length: int) -> np.ndarray:
    """``P_demo(u | s)``: the context mix in the demonstrator's records at each state, shape (S, U).

    With one context per episode and trajectories of ``episode_length`` steps from the
    start distribution (stopping at absorbing states), a state's records come from the
    contexts in proportion to ``rho(u)`` times the expected visits under ``u``, not in
    proportion to ``rho(u)``. With per-step contexts, or independent (state, context)
    samples, it is ``rho`` at every state. Unvisited states get ``rho``.

    Args:
        policy: ``pi(a | s, u)``, shape (U, S, A).
    """
    U, S = model.n_contexts, model.n_states
    if model.timing == "per_step":
        return np.broadcast_to(model.rho, (S, U)).copy()
    live = ~model.absorbing
    visits = np.zeros((U, S))
    for u in range(U):
        P_pi = np.einsum("sa,sat->st", policy[u], model.P[u])
        mu = model.start * live
        for _ in range(episode_length):
            visits[u] += mu
            mu = (mu @ P_pi) * live
    w = model.rho[:, None] * visits  # (U, S)
    total = w.sum(0)
    out = np.where(total > 0, w / np.where(total > 0, total, 1.0), model.rho[:, None])
    return out.T


def trajectory_joints(model: ContextualMDP, policy: np.ndarray, episode_length: int, *, outcomes: bool = False) -> ObservationalData:
    """The joints that trajectory data converges to: the paper's formula with ``P_demo(u | s)`` for ``rho(u)``.

    Bounds computed from such data bound ``sum_u P(. | s, do(a), u) P_demo(u | s)``, which
    is the learner's target only when ``P_demo(u | s) = rho(u)`` (see
    :func:`demonstrator_context_weights`).
    """
    w_su = demonstrator_context_weights(model, policy, episode_length)  # (S, U)
    w = w_su.T[:, :, None] * policy  # (U, S, A)
    return _joints_under(model, w, outcomes)
