"""The contextual MDP on successor lists, for arenas too large for dense (S, A, S) kernels.

A 100x100 maze has about 5,000 cells: its dense kernel ``P (U, S, A, S)`` takes 0.8 GB and
the reward law ``(U, S, A, S, R)`` 2 to 3 GB, while every move reaches at most a couple of
cells. :class:`SparseContextualMDP` stores each ``(s, a)``'s few successors and is the same
model as :class:`~causalnav.tabular.model.ContextualMDP` (``dense()`` converts a small one;
the tests check that both give the same numbers). The functions below are the dense
module's planning and data functions for it; :func:`kernel` and :func:`solve_mdp` take
either representation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from causalnav.tabular.model import ContextTiming, ContextualMDP, ModelShape, Solution, check_model_fields


@dataclass(frozen=True)
class SparseContextualMDP(ModelShape):
    """A finite contextual MDP whose kernels live on padded successor lists.

    Attributes:
        succ: shape (S, A, K) int, the successor states of each ``(s, a)`` (the same list for
            every context; padding repeats a valid state and carries probability 0).
        probs: shape (U, S, A, K), ``probs[u, s, a, k] = P(succ[s, a, k] | s, a, u)``.
        reward_values: shape (R,), sorted ascending.
        reward_probs: shape (U, S, A, K, R), ``P(r = reward_values[j] | s, a, succ[s, a, k], u)``.
        rho, start, gamma, absorbing, timing: as in :class:`ContextualMDP`.
    """

    succ: np.ndarray
    probs: np.ndarray
    reward_values: np.ndarray
    reward_probs: np.ndarray
    rho: np.ndarray
    start: np.ndarray
    gamma: float
    absorbing: np.ndarray
    timing: ContextTiming = "per_episode"

    def __post_init__(self) -> None:
        U, S, A, K = self.probs.shape
        if self.succ.shape != (S, A, K):
            raise ValueError(f"succ must have shape {(S, A, K)}, got {self.succ.shape}")
        if S and (self.succ.min() < 0 or self.succ.max() >= S):
            raise ValueError(f"succ must hold state indices 0..{S - 1}")
        R = self.reward_values.shape[0]
        if self.reward_probs.shape != (U, S, A, K, R):
            raise ValueError(f"reward_probs must have shape {(U, S, A, K, R)}, got {self.reward_probs.shape}")
        check_model_fields(self, n_contexts=U, n_states=S)

    @property
    def _kernel(self) -> np.ndarray:
        return self.probs

    def expected_reward(self) -> np.ndarray:
        """``E[r | s, a, u]``, shape (U, S, A)."""
        return np.einsum("usak,usak->usa", self.probs, self.reward_probs @ self.reward_values)

    def reward_distribution(self) -> np.ndarray:
        """``P(r | s, a, u)``, shape (U, S, A, R)."""
        return np.einsum("usak,usakj->usaj", self.probs, self.reward_probs)

    def marginal(self) -> tuple[sp.csr_matrix, np.ndarray]:
        """The context-marginal MDP: ``(P_bar``, CSR (S * A, S) with row ``s * A + a``, ``r_bar (S, A))``."""
        P_bar = self.kernel_matrix(np.einsum("u,usak->sak", self.rho, self.probs))
        r_bar = np.einsum("u,usa->sa", self.rho, self.expected_reward())
        return P_bar, r_bar

    def context_mdp(self, u: int) -> tuple[sp.csr_matrix, np.ndarray]:
        """The MDP seen under a fixed context ``u``: ``(P_u`` CSR (S * A, S), ``r_u (S, A))``."""
        return self.kernel_matrix(self.probs[u]), self.expected_reward()[u]

    def kernel_matrix(self, probs: np.ndarray) -> sp.csr_matrix:
        """Successor-list probabilities (S, A, K) as a CSR matrix (S * A, S) (repeated successors add up)."""
        S, A, K = self.succ.shape
        m = sp.csr_matrix((np.asarray(probs, dtype=float).ravel(), self.succ.ravel(), np.arange(0, S * A * K + 1, K)),
                          shape=(S * A, S), copy=True)
        m.sum_duplicates()
        m.eliminate_zeros()
        return m

    def dense(self) -> ContextualMDP:
        """The same model with dense kernels (only for small ``S``)."""
        U, S, A, K = self.probs.shape
        R = self.reward_values.shape[0]
        P = np.zeros((U, S, A, S))
        reward = np.zeros((U, S, A, S, R))
        for k in range(K):
            s2 = self.succ[:, :, k]
            ss, aa = np.meshgrid(np.arange(S), np.arange(A), indexing="ij")
            for u in range(U):
                np.add.at(P[u], (ss, aa, s2), self.probs[u, :, :, k])
                on = self.probs[u, :, :, k] > 0
                reward[u, ss[on], aa[on], s2[on]] = self.reward_probs[u, :, :, k][on]
        return ContextualMDP(P=P, reward_values=self.reward_values, reward_probs=reward, rho=self.rho, start=self.start,
                             gamma=self.gamma, absorbing=self.absorbing, timing=self.timing)


AnyModel = ContextualMDP | SparseContextualMDP


def as_matrix(P, n_actions: int | None = None) -> sp.csr_matrix:
    """A kernel as CSR (S * A, S): dense (S, A, S) arrays are reshaped, sparse matrices passed through."""
    if sp.issparse(P):
        return sp.csr_matrix(P)
    P = np.asarray(P, dtype=float)
    S, A, _ = P.shape
    return sp.csr_matrix(P.reshape(S * A, S))


def _max_a(Q: np.ndarray) -> np.ndarray:
    # Column by column: numpy reduces a short inner axis slowly.
    m = Q[:, 0].copy()
    for j in range(1, Q.shape[1]):
        np.maximum(m, Q[:, j], out=m)
    return m


def solve_mdp(P, r: np.ndarray, gamma: float, *, tol: float = 1e-12, max_iter: int = 100_000, max_solves: int = 8) -> Solution:
    """Optimal ``V``, ``Q`` of ``(P, r, gamma)`` for kernels of any size: sweeps, then policy iteration with sparse solves.

    The sweeps (one sparse product each) carry the values across the arena until their change
    is below ``1e-6`` of the value scale; policy iteration then removes the geometric tail (at
    most ``max_solves`` sparse LU solves, after which the sweeps finish the job). The result
    satisfies :func:`causalnav.tabular.model.value_iteration`'s stopping rule.

    Args:
        P: dense (S, A, S) or sparse (S * A, S) (row ``s * A + a``).
        r: shape (S, A).

    Returns:
        The :class:`Solution` (ties in the greedy policy to the lowest action index).
    """
    S, A = r.shape
    M = as_matrix(P)
    states = np.arange(S)
    scale = max(1.0, float(np.abs(r).max())) / (1.0 - gamma)
    stop = tol * (1.0 - gamma)

    def q_of(V):
        return r + gamma * (M @ V).reshape(S, A)

    V = np.zeros(S)
    for _ in range(max_iter):
        new = _max_a(q_of(V))
        change = float(np.abs(new - V).max())
        V = new
        if change < max(1e-6 * scale, stop):
            break
    a = q_of(V).argmax(1)
    for _ in range(max_solves):
        V = policy_values_sparse(M[states * A + a], r[states, a], gamma)
        Q = q_of(V)
        best = Q.argmax(1)
        # Change an action only for a real gain: rounding must not make the loop cycle.
        better = Q[states, best] > Q[states, a] + stop / 2
        if not better.any():
            break
        a = np.where(better, best, a)
    for _ in range(max_iter):
        new = _max_a(q_of(V))
        done = float(np.abs(new - V).max()) < stop
        V = new
        if done:
            break
    Q = q_of(V)
    return Solution(V=Q.max(axis=1), Q=Q, policy=Q.argmax(axis=1))


def policy_values_sparse(P_pi: sp.csr_matrix, r_pi: np.ndarray, gamma: float) -> np.ndarray:
    """``(I - gamma P_pi)^{-1} r_pi`` by a sparse LU, shape (S,)."""
    S = P_pi.shape[0]
    return spla.spsolve((sp.identity(S, format="csc") - gamma * P_pi).tocsc(), r_pi)


def policy_evaluation_sparse(P, r: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Exact value of a deterministic policy (S,) or a stochastic one (S, A) on a kernel of any size, shape (S,)."""
    S, A = r.shape
    M = as_matrix(P)
    pi = np.eye(A)[policy] if policy.ndim == 1 else policy
    W = sp.csr_matrix((pi.ravel(), (np.repeat(np.arange(S), A), np.arange(S * A))), shape=(S, S * A))
    return policy_values_sparse((W @ M).tocsr(), (pi * r).sum(1), gamma)


def per_context_optimal_policies_sparse(model: SparseContextualMDP) -> np.ndarray:
    """Greedy optimal action per context, shape (U, S)."""
    r_u = model.expected_reward()
    return np.stack([solve_mdp(model.kernel_matrix(model.probs[u]), r_u[u], model.gamma).policy for u in range(model.n_contexts)])
