"""The paper's response-function LP (its problems for the reward and transition bounds), in cvxpy with HiGHS.

At one state, ``U_a`` is the action and ``U_f`` indexes a response function
``f: A -> Y`` (a mapping from actions to outcomes: rewards, or next states). The LP
variable is ``q[i, j] = P(U_a = i, U_f = j)``; the data pin
``sum_{j: f(a, j) = y} q[a, j] = P(a, y)`` and the target is
``P(y | do(a)) = sum_i sum_{j: f(a, j) = y} q[i, j]``. Prior knowledge of
``P(y | do(m))`` for other actions adds ``sum_i sum_{j: f(m, j) = y} q[i, j] = prior[y]``.

Response functions range over the product of the per-action supports (every outcome
of the alphabet, or those observed at ``(s, a)``), so the LP has
``A * prod_a |S_a|`` variables; it is the reference the closed form in
:mod:`causalnav.bounds.causal` is tested against, and a run can choose it with
``bounds.method = "lp"``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np

from causalnav.bounds.causal import Support, check_joint, check_outside_support, check_reward_values, resolve_support

MAX_MAPPINGS = 200_000


class InfeasiblePriorError(ValueError):
    """Prior knowledge on ``P(. | s, do(m))`` that no model consistent with the data satisfies."""


def _mappings(mask: np.ndarray) -> np.ndarray:
    """All response functions over the per-action supports, shape (M, A) of outcome indices."""
    choices = [np.flatnonzero(row) for row in mask]
    count = int(np.prod([len(c) for c in choices], dtype=float))
    if count > MAX_MAPPINGS:
        raise ValueError(
            f"the response-function LP would need {count} mappings per action (limit {MAX_MAPPINGS}); "
            "use support='observed' or the closed form (bounds.method = 'closed_form'), which gives the same optimum"
        )
    return np.array(list(itertools.product(*choices)), dtype=np.int64).reshape(-1, len(choices))


def _check_prior(joint: np.ndarray, mask: np.ndarray, priors: Mapping[int, np.ndarray], state, what: str) -> None:
    for m, prior in priors.items():
        prior = np.asarray(prior, dtype=float)
        # Priors are keyed by the 0-based action index; a user of the configs counts the paper's actions from 1.
        action = f"action index {m} (the paper's action {m + 1})"
        where = f"state {state}, {action}" if state is not None else action
        if prior.shape != (joint.shape[1],):
            raise InfeasiblePriorError(f"{where}: prior on P({what} | do(a)) must have shape ({joint.shape[1]},), got {prior.shape}")
        if abs(prior.sum() - 1.0) > 1e-6 or (prior < -1e-12).any():
            raise InfeasiblePriorError(f"{where}: prior on P({what} | do(a)) is not a probability distribution (sums to {prior.sum():.6g})")
        if (prior[~mask[m]] > 1e-9).any():
            raise InfeasiblePriorError(f"{where}: prior puts mass on an outcome outside the support of that action")
        short = prior < joint[m] - 1e-9
        if short.any():
            y = int(np.flatnonzero(short)[0])
            raise InfeasiblePriorError(
                f"{where}: the prior says P({what} = outcome index {y} | do(a)) = {prior[y]:.6g}, but the data already show "
                f"P(a, {what} = outcome index {y}) = {joint[m, y]:.6g}, and an interventional probability can never be "
                "smaller than the observational joint; the prior contradicts the data"
            )


class _ResponseLP:
    """One state's LP, built once; objectives are re-solved through a cvxpy parameter."""

    def __init__(self, joint: np.ndarray, mask: np.ndarray, priors: Mapping[int, np.ndarray], state, what: str):
        import cvxpy as cp

        self.cp = cp
        self.state, self.what = state, what
        A, Y = joint.shape
        self.maps = _mappings(mask)  # (M, A)
        M = self.maps.shape[0]
        self.q = cp.Variable((A, M), nonneg=True)
        cons = []
        for a in range(A):
            for y in np.flatnonzero(mask[a]):
                sel = self.maps[:, a] == y
                cons.append(cp.sum(self.q[a, sel]) == joint[a, y])
        for m, prior in priors.items():
            col = cp.sum(self.q, axis=0)
            for y in np.flatnonzero(mask[m]):
                cons.append(cp.sum(col[self.maps[:, m] == y]) == float(prior[y]))
        self.c = cp.Parameter(M)
        self.max_problem = cp.Problem(cp.Maximize(self.c @ cp.sum(self.q, axis=0)), cons)
        self.min_problem = cp.Problem(cp.Minimize(self.c @ cp.sum(self.q, axis=0)), cons)

    def solve(self, coeff: np.ndarray) -> tuple[float, float]:
        """``(min, max)`` of ``sum_j coeff[j] * P(U_f = j)`` over the feasible set."""
        cp = self.cp
        self.c.value = coeff
        out = []
        for prob in (self.min_problem, self.max_problem):
            # output_flag off keeps HiGHS silent (no banner on stdout, where --json writes: tested through the CLI).
            prob.solve(solver=cp.HIGHS, output_flag=False)
            if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                where = f"state {self.state}" if self.state is not None else "this state"
                raise InfeasiblePriorError(f"{where}: the prior knowledge and the data admit no joint model (LP infeasible)")
            if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                raise RuntimeError(f"HiGHS returned status {prob.status} for the response-function LP")
            out.append(float(prob.value))
        return out[0], out[1]


def lp_reward_bounds(
    joint: np.ndarray,
    values: np.ndarray,
    *,
    support: Support = None,
    priors: Mapping[int, np.ndarray] | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's reward-bound LP for every action at one state.

    Args:
        joint: shape (A, R), ``P(A = a, r = values[j] | s)``.
        values: shape (R,).
        priors: action index ``m`` -> known ``P(r = values[.] | s, do(m))``, shape (R,).
        state: a label for error messages (e.g. ``[1, 4]``).

    Returns:
        ``(lo, hi)``, shape (A,). For an action with a prior, its prior mean.

    Raises:
        InfeasiblePriorError: a prior that contradicts the data, naming state and action.
    """
    joint = check_joint(joint, "reward joint")
    values = check_reward_values(values, joint.shape[1])
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "reward joint")
    priors = dict(priors or {})
    _check_prior(joint, mask, priors, state, "r")
    lp = _ResponseLP(joint, mask, priors, state, "r")
    A = joint.shape[0]
    lo, hi = np.empty(A), np.empty(A)
    for a in range(A):
        lo[a], hi[a] = lp.solve(values[lp.maps[:, a]])
    return lo, hi


def lp_transition_bounds(
    joint: np.ndarray,
    *,
    support: Support = None,
    priors: Mapping[int, np.ndarray] | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's transition-bound LP for every action and next state at one state.

    Args:
        joint: shape (A, K), ``P(A = a, S' = k | s)``.
        priors: action index ``m`` -> known ``P(S' = . | s, do(m))``, shape (K,).

    Returns:
        ``(lo, hi)``, shape (A, K); 0 outside the support.
    """
    joint = check_joint(joint, "transition joint")
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "transition joint")
    priors = dict(priors or {})
    _check_prior(joint, mask, priors, state, "s'")
    lp = _ResponseLP(joint, mask, priors, state, "s'")
    A, K = joint.shape
    lo, hi = np.zeros((A, K)), np.zeros((A, K))
    for a in range(A):
        for k in np.flatnonzero(mask[a]):
            lo[a, k], hi[a, k] = lp.solve((lp.maps[:, a] == k).astype(float))
    return lo, hi
