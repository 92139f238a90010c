"""The tabular contextual MDP as plain arrays, and exact planning on it.

The same :class:`ContextualMDP` object is sampled by the learner's environment,
read by the demonstrator, and used to compute every ground truth (interventional
quantities, ``V*``, policy values), so there is one source of truth for the dynamics.

Conventions: ``U`` contexts, ``S`` states, ``A`` actions, ``R`` reward values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

ContextTiming = Literal["per_episode", "per_step"]

_PROB_TOL = 1e-9


def check_model_fields(model, *, n_contexts: int, n_states: int) -> None:
    """The checks every contextual MDP shares, dense or on successor lists, once its shapes are checked: the kernel
    (``model._kernel``, (U, S, A, S) or (U, S, A, K)) is a distribution, the reward law (``reward_probs``, the
    kernel's shape plus (R,)) sums to one wherever the kernel is positive, then ``rho``, ``start``, ``gamma``,
    ``reward_values`` and ``timing``.

    Raises:
        ValueError: naming the field that is wrong.
    """
    U, S = n_contexts, n_states
    kernel = model._kernel
    sums = kernel.sum(-1)
    if not np.allclose(sums, 1.0, atol=1e-8) or (kernel < -_PROB_TOL).any():
        bad = np.argwhere(~np.isclose(sums, 1.0, atol=1e-8))
        raise ValueError(f"P(. | s, a, u) must be a distribution; first bad (u, s, a): {bad[0].tolist() if len(bad) else 'negative entry'}")
    if not np.allclose(model.reward_probs.sum(-1)[kernel > 0], 1.0, atol=1e-8):
        raise ValueError("reward_probs must sum to one over reward values wherever P > 0")
    if model.rho.shape != (U,) or not np.isclose(model.rho.sum(), 1.0) or (model.rho < 0).any():
        raise ValueError(f"rho must be a distribution over {U} contexts, got {model.rho}")
    if model.start.shape != (S,) or not np.isclose(model.start.sum(), 1.0):
        raise ValueError("start must be a distribution over states")
    if not 0.0 < model.gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {model.gamma}")
    if np.any(np.diff(model.reward_values) <= 0):
        raise ValueError("reward_values must be strictly increasing")
    if model.timing not in ("per_episode", "per_step"):
        raise ValueError(f"timing must be 'per_episode' or 'per_step', got {model.timing!r}")


class ModelShape:
    """What a contextual MDP reads off its kernel and reward law, dense or on successor lists.

    A subclass provides ``_kernel``, an array whose first three axes are (U, S, A) (the dense
    ``P`` or the successor-list ``probs``), ``reward_values`` (R,), ``rho`` (U,) and
    ``reward_distribution()`` (U, S, A, R).
    """

    @property
    def n_contexts(self) -> int:
        return self._kernel.shape[0]

    @property
    def n_states(self) -> int:
        return self._kernel.shape[1]

    @property
    def n_actions(self) -> int:
        return self._kernel.shape[2]

    @property
    def reward_range(self) -> tuple[float, float]:
        return float(self.reward_values[0]), float(self.reward_values[-1])

    def interventional_reward_distribution(self) -> np.ndarray:
        """``P(r | s, do(a))`` under the prior, shape (S, A, R)."""
        return np.einsum("u,usaj->saj", self.rho, self.reward_distribution())


@dataclass(frozen=True)
class ContextualMDP(ModelShape):
    """A finite contextual MDP with rewards on a finite set of values.

    Attributes:
        P: Transition kernel, shape (U, S, A, S); ``P[u, s, a, s2] = P(s2 | s, a, u)``.
        reward_values: The finite reward alphabet, shape (R,), sorted ascending.
        reward_probs: Reward distributions, shape (U, S, A, S, R);
            ``reward_probs[u, s, a, s2, j] = P(r = reward_values[j] | s, a, s2, u)``.
        rho: Context prior, shape (U,).
        start: Start-state distribution, shape (S,).
        gamma: Discount factor in (0, 1).
        absorbing: Shape (S,), true where every action stays put with reward 0 under
            every context (goals). Episodes may terminate there without changing any value.
        timing: When the context is drawn: once per episode (the paper's setting) or
            afresh at every step. See :func:`learner_target` for what each implies.
    """

    P: np.ndarray
    reward_values: np.ndarray
    reward_probs: np.ndarray
    rho: np.ndarray
    start: np.ndarray
    gamma: float
    absorbing: np.ndarray
    timing: ContextTiming = "per_episode"

    def __post_init__(self) -> None:
        U, S, A, S2 = self.P.shape
        if S != S2:
            raise ValueError(f"P must have shape (U, S, A, S), got {self.P.shape}")
        R = self.reward_values.shape[0]
        if self.reward_probs.shape != (U, S, A, S, R):
            raise ValueError(f"reward_probs must have shape {(U, S, A, S, R)}, got {self.reward_probs.shape}")
        check_model_fields(self, n_contexts=U, n_states=S)

    @property
    def _kernel(self) -> np.ndarray:
        return self.P

    def expected_reward(self) -> np.ndarray:
        """Per-context expected reward ``E[r | s, a, u]``, shape (U, S, A)."""
        mean_given_next = self.reward_probs @ self.reward_values  # (U, S, A, S)
        return np.einsum("usat,usat->usa", self.P, mean_given_next)

    def reward_distribution(self) -> np.ndarray:
        """Per-context reward law ``P(r | s, a, u)``, shape (U, S, A, R)."""
        return np.einsum("usat,usatj->usaj", self.P, self.reward_probs)

    def marginal(self) -> tuple[np.ndarray, np.ndarray]:
        """The context-marginal MDP under the prior: ``(P_bar (S, A, S), r_bar (S, A))``.

        ``P_bar[s, a] = P(. | s, do(a))`` and ``r_bar[s, a] = E[r | s, do(a)]``: the
        interventional quantities the causal bounds must contain.
        """
        P_bar = np.einsum("u,usat->sat", self.rho, self.P)
        r_bar = np.einsum("u,usa->sa", self.rho, self.expected_reward())
        return P_bar, r_bar

    def context_mdp(self, u: int) -> tuple[np.ndarray, np.ndarray]:
        """The MDP seen under a fixed context ``u``: ``(P_u (S, A, S), r_u (S, A))``."""
        return self.P[u], self.expected_reward()[u]


@dataclass(frozen=True)
class Solution:
    """Optimal values and a greedy policy of an MDP.

    Attributes:
        V: shape (S,). Q: shape (S, A). policy: shape (S,), greedy action indices (0-based).
    """

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray


def value_iteration(P: np.ndarray, r: np.ndarray, gamma: float, *, tol: float = 1e-12, max_iter: int = 100_000) -> Solution:
    """Optimal ``V``, ``Q`` of the MDP ``(P (S, A, S), r (S, A), gamma)`` to ``tol`` in sup norm.

    Ties in the greedy policy go to the lowest action index. A scipy.sparse ``P`` of shape
    (S * A, S) (row ``s * A + a``) is solved by sweeps and sparse policy iteration instead
    (:func:`causalnav.tabular.sparse.solve_mdp`, which meets the same stopping rule).
    """
    if not isinstance(P, np.ndarray):
        from causalnav.tabular.sparse import solve_mdp

        return solve_mdp(P, r, gamma, tol=tol, max_iter=max_iter)
    V = np.zeros(P.shape[0])
    for _ in range(max_iter):
        Q = r + gamma * P @ V
        V_new = Q.max(axis=1)
        if np.max(np.abs(V_new - V)) < tol * (1 - gamma):
            V = V_new
            break
        V = V_new
    Q = r + gamma * P @ V
    return Solution(V=Q.max(axis=1), Q=Q, policy=Q.argmax(axis=1))


def policy_evaluation(P: np.ndarray, r: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Exact value of a policy, shape (S,).

    Args:
        P: shape (S, A, S). r: shape (S, A).
        policy: shape (S,) of action indices, or (S, A) of action probabilities.
    """
    S, A = r.shape
    if not isinstance(P, np.ndarray) or S > _DENSE_SOLVE_MAX_STATES:
        # Sparse LU: a move reaches a few cells, and a dense solve of a few hundred states
        # costs far more (and with a threaded BLAS on a busy machine, 100x more).
        from causalnav.tabular.sparse import policy_evaluation_sparse

        return policy_evaluation_sparse(P, r, gamma, policy)
    pi = np.eye(A)[policy] if policy.ndim == 1 else policy
    P_pi = np.einsum("sa,sat->st", pi, P)
    r_pi = np.einsum("sa,sa->s", pi, r)
    return np.linalg.solve(np.eye(S) - gamma * P_pi, r_pi)


#: Policy evaluation uses a sparse LU above this many states.
_DENSE_SOLVE_MAX_STATES = 100


def learner_optimum(model: ContextualMDP) -> Solution:
    """``V*``, ``Q*`` of the context-marginal MDP, the learner's target.

    Under per-step contexts this is exactly the optimum over context-blind policies
    and the fixed point of Q-learning. Under per-episode contexts it is exact only when
    the learner's history carries no information about the context before the context
    matters (the paper's reward scenario); otherwise the learner faces a latent MDP and
    this is the value of the marginal model, not of any memoryless learner
    (see :func:`policy_value`).
    """
    P_bar, r_bar = model.marginal()  # sparse (S * A, S) for a SparseContextualMDP
    return value_iteration(P_bar, r_bar, model.gamma)


def policy_value(model: ContextualMDP, policy: np.ndarray) -> np.ndarray:
    """True expected return of a context-blind stationary policy, shape (S,).

    Per-step contexts: the value in the marginal MDP. Per-episode contexts:
    ``sum_u rho(u) V^pi_u``, the value when one context holds for the whole episode.
    """
    if model.timing == "per_step":
        P_bar, r_bar = model.marginal()
        return policy_evaluation(P_bar, r_bar, model.gamma, policy)
    r_u = model.expected_reward()
    kernels = [model.context_mdp(u)[0] for u in range(model.n_contexts)] if not isinstance(model, ContextualMDP) else model.P
    return sum(model.rho[u] * policy_evaluation(kernels[u], r_u[u], model.gamma, policy) for u in range(model.n_contexts))
