"""Sharp causal bounds at one state when the demonstrator is known to explore: every ``pi(a | s, u) >= f``.

Setting. At one state the graph is ``U -> A``, ``U -> Y``, ``A -> Y`` with ``U`` hidden,
``A`` the demonstrator's action (``A`` actions) and ``Y`` the outcome (a reward value or a
next state). Write ``P(a, y)`` for the observed joint, ``p_a = P(A = a)``,
``mu_a(y) = P(Y = y | do(a))`` for the interventional law, ``S_a`` for the outcomes
allowed under ``do(a)`` (the support, :mod:`causalnav.bounds.causal`), ``f`` for the
behaviour floor and ``c = 1 - (A - 1) f`` for the ceiling it implies: if every action has
probability at least ``f`` under every context, none has more than ``c``.

The sharp set. The response-type LP (latent types ``t = (y_1, ..., y_A)``,
variables ``q(a, t) >= 0``, marginals ``sum_{t: t_a = y} q(a, t) = P(a, y)``, floor
``q(a, t) >= f sum_b q(b, t)``) has an exact reduction: the set of interventional laws
``(mu_1, ..., mu_A)`` it allows is the product over actions of::

    M_a = { mu in Delta(S_a) :  P(a, .) / c  <=  mu  <=  P(a, .) / f }      (componentwise)

Valid: ``P(a, y) = sum_u P(u) pi(a | u) P(y | a, u)`` with ``f <= pi(a | u) <= c``, so
``f mu_a(y) <= P(a, y) <= c mu_a(y)``. Sharp: take any ``mu_a in M_a`` for every ``a`` (and
``A f < 1``; at ``A f = 1`` everything is point-identified). Put ``m_b = p_b - f >= 0``,
``nu_b = P(b, .) - f mu_b >= 0`` (mass ``m_b``) and ``Lambda_a = c mu_a - P(a, .) >= 0``
(mass ``c - p_a = sum_{b != a} m_b``). Let ``q'(b, .)`` be the product measure of mass
``m_b`` whose ``b``-th coordinate has law ``nu_b / m_b`` and whose ``a``-th coordinate
(``a != b``) has law ``Lambda_a / (c - p_a)``. Summed over ``b``, the ``a``-th marginal of
``q'`` is ``nu_a + Lambda_a = (1 - A f) mu_a``, so ``w = sum_b q'(b, .) / (1 - A f)`` is a
law of types with marginals ``mu_a``, and ``q(b, t) = f w(t) + q'(b, t)`` satisfies the
floor, reproduces ``P(a, y) = f mu_a(y) + nu_a(y)`` and has ``P(Y_a = y) = mu_a(y)``. With
the type as the context (``pi(a | t) = q(a, t) / w(t)``), this is a demonstrator model
obeying the floor. So the sharp bounds of every linear functional of one action's law
are extremes over the interval simplex ``M_a``: a fractional knapsack (start at the lower
end, give the rest of the unit mass to the best outcomes up to their upper ends).
``tests/test_bounds_floor.py`` checks this against the full type LP (:func:`type_lp_reward_bounds`,
:func:`type_lp_transition_bounds`), which grows as ``prod_a |S_a|`` and is only a reference
(it refuses more than ``MAX_TYPES`` types); the closed form never builds the types and costs
``O(A Y log Y)`` per state whatever the supports (the global next-state support included).

Consequences:

- ``f = 0``: ``M_a = {mu >= P(a, .)}``, Manski's natural bounds of ``causal.py``.
- ``p_a = f``: ``P(a, .) / f`` sums to one, so ``M_a`` is one point, ``mu_a = P(. | a)``
  (every context then plays ``a`` with probability exactly ``f``).
- ``f > 0`` with exact data: ``mu_a(y) = 0`` wherever ``P(a, y) = 0``, so the support
  assumption no longer matters.
- The floors of the other actions couple in through the ceiling ``c``. The per-action
  quantile formula (spend the unobserved mass ``1 - p_a`` on the top
  ``(1 - p) f / ((1 - f) p)`` share of the observed outcomes) is the same knapsack with
  ``c = 1``: valid, looser whenever the lower ends bind.

Finite samples (``n`` records at the state and ``delta``): every cell ``(a, y)`` of the
support gets one-sided Clopper-Pearson bounds ``L <= P(a, y) <= U``, each at level
``delta / (2 |support|)``, so the box holds with probability at least ``1 - delta`` (union
bound), for records independent given the state (per-step contexts or independent
(state, context) samples). On that event every true ``mu_a`` lies in
``{mu in Delta(S_a): L / c <= mu <= U / f}``, and the bounds over that set hold for all
actions and outcomes together. They are valid, not sharp for the data (the box forgets
that the joint sums to one), and tend to the sharp ones as ``n`` grows. The support is
part of the guarantee only when it is the global one or a correct user mask (as in
``causal.py``): with ``f > 0`` the global support costs little, since an outcome never
seen at ``(s, a)`` gets at most ``U / f``, about ``log(1 / level) / (n f)``.

A floor the data contradict raises :class:`InfeasibleFloorError`: exactly, some
``p_a < f``; from samples, the box admits no joint obeying the floor (some ``sum_y U < f``
or ``sum_y L > c``), which happens with probability at most ``delta`` when the floor holds.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from causalnav.bounds.causal import check_finite_sample, check_reward_values, clopper_pearson

#: Cap on the number of latent types of the reference LP (per state).
MAX_TYPES = 50_000

MASS_TOL = 1e-9


class InfeasibleFloorError(ValueError):
    """A behaviour floor that the observed action frequencies contradict.

    Attributes:
        action: 0-based index of the offending action.
        state: the label passed by the caller (``None`` if none).
        p_action: the observed ``P(a | s)`` (plug-in).
        floor: the floor ``f`` that was asked for.
        largest_floor: the largest floor the box that failed admits (this state's, one family's:
            rewards or next states); a caller with every state finds the data's own by lowering the
            floor to it until no state objects (:func:`causalnav.experiments.bounds_stage.compute_bounds`).
        reason: the message without its location (what the data say, and what to do).
    """

    def __init__(self, message: str, *, action: int, state=None, p_action: float = float("nan"), floor: float = float("nan"),
                 reason: str | None = None, largest_floor: float = float("nan")):
        super().__init__(message)
        self.action, self.state, self.p_action, self.floor = action, state, p_action, floor
        self.largest_floor = largest_floor
        self.reason = message if reason is None else reason

    def at_state(self, state) -> InfeasibleFloorError:
        """The same error, located at ``state`` (a caller that ran the per-state bounds for several states)."""
        return InfeasibleFloorError(f"{_where(state, self.action)}: {self.reason}", action=self.action, state=state,
                                    p_action=self.p_action, floor=self.floor, reason=self.reason, largest_floor=self.largest_floor)


def floor_text(f: float) -> str:
    """A largest admitted floor in a message: 4 significant digits, rounded down, so that the floor quoted is admitted too."""
    if f <= 0.0:
        return "0"
    scale = 10.0 ** (3 - math.floor(math.log10(f)))
    return f"{math.floor(f * scale * (1 + 1e-12)) / scale:.4g}"


def check_behaviour_floor(behaviour_floor: float, n_actions: int) -> float:
    """Validate ``f`` against the number of actions: ``0 <= f <= 1 / A``.

    Returns:
        ``f`` as a float.

    Raises:
        ValueError: ``f`` outside ``[0, 1 / A]`` or not finite.
    """
    f = float(behaviour_floor)
    if not np.isfinite(f) or f < 0.0 or f > 1.0 / n_actions + 1e-12:
        raise ValueError(
            f"behaviour_floor must lie in [0, 1/A] = [0, {1.0 / n_actions:.6g}] for {n_actions} actions "
            f"(no policy gives every action more than 1/A), got {behaviour_floor!r}"
        )
    return min(f, 1.0 / n_actions)


def _where(state, a: int) -> str:
    if a < 0:
        return f"state {state}" if state is not None else "this state"
    return f"state {state}, action index {a}" if state is not None else f"action index {a}"


def joint_box(
    joint: np.ndarray,
    mask: np.ndarray,
    *,
    n: int | np.ndarray | None = None,
    delta: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A box ``[L, U]`` that holds the true joint: the joint itself, or simultaneous Clopper-Pearson bounds.

    Args:
        joint: shape (..., A, Y), plug-in ``P(A = a, Y = y | s)``; any leading axes (states).
        mask: shape (..., A, Y) bool, the support; cells outside it get ``L = U = 0``.
        n: records at the state behind ``joint``, shape (...) (a scalar for one state); a
            state without records gets the vacuous box ``[0, 1]`` on its support.
        delta: with ``n``, each state's box holds with probability at least ``1 - delta``.

    Returns:
        ``(L, U)``, each shape (..., A, Y).
    """
    if delta is None:
        box = np.where(mask, joint, 0.0)
        return box, box.copy()
    check_finite_sample(n, delta, joint)
    counts = np.asarray(n, dtype=np.int64)[..., None, None]
    seen = counts > 0
    trials = np.maximum(counts, 1)
    level = delta / (2 * np.maximum(mask.sum(axis=(-2, -1), keepdims=True), 1))
    L, U = clopper_pearson(np.rint(joint * trials), trials, level)
    return np.where(mask & seen, L, 0.0), np.where(mask, np.where(seen, U, 1.0), 0.0)


def interventional_box(
    joint_lo: np.ndarray,
    joint_hi: np.ndarray,
    mask: np.ndarray,
    behaviour_floor: float,
    *,
    plug_in: np.ndarray | None = None,
    finite: bool = False,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Componentwise ends of ``M_a``: ``L / c <= P(Y = y | do(a)) <= U / f``, capped to [0, 1] and the support.

    Args:
        joint_lo, joint_hi: shape (A, Y), a box holding the observed joint.
        mask: shape (A, Y) bool, the support.
        behaviour_floor: ``f`` in ``[0, 1 / A]``.
        plug_in: shape (A, Y), the plug-in joint, only for error messages.
        finite: whether the box is a confidence box (for error messages).
        state: a label for error messages.

    Returns:
        ``(m_lo, m_hi)``, each shape (A, Y); ``P(. | do(a))`` ranges over
        ``{m_lo[a] <= mu <= m_hi[a], sum mu = 1}``.

    Raises:
        InfeasibleFloorError: for some action that set is empty (the data contradict the floor).
    """
    A = mask.shape[0]
    f = check_behaviour_floor(behaviour_floor, A)
    c = 1.0 - (A - 1) * f
    m_lo, m_hi = interventional_ends(joint_lo, joint_hi, mask, f)
    p_hat = (plug_in if plug_in is not None else 0.5 * (joint_lo + joint_hi)).sum(axis=1)
    p_hi, p_lo = joint_hi.sum(axis=1), joint_lo.sum(axis=1)
    # The largest floor this box admits: every action at least f, none above 1 - (A - 1) f.
    f_max = max(0.0, min(float(p_hi.min()), float((1.0 - p_lo.max()) / (A - 1)) if A > 1 else 1.0))
    slack = "beyond sampling error" if finite else "in the data"
    advice = f"the records at this state admit a floor of at most {floor_text(f_max)}; lower bounds.behaviour_floor (0 assumes nothing)"
    if not finite:  # plug-in frequencies from sampled records: a rare action may simply not have been seen yet
        advice += ", or, for records sampled from the demonstrator, ask for finite-sample bounds (bounds.delta)"
    # Of several actions that contradict the floor, the one furthest past it is named: it sets f_max.
    below = np.flatnonzero(p_hi < f - MASS_TOL)
    above = np.flatnonzero(p_lo > c + MASS_TOL)
    if below.size or above.size:
        if below.size:
            a = int(below[np.argmin(p_hi[below])])
            bound = f" (upper confidence bound {p_hi[a]:.4g})" if finite else ""
            where = f"below the behaviour floor {f:.4g}"
        else:
            a = int(above[np.argmax(p_lo[above])])
            bound = f" (lower confidence bound {p_lo[a]:.4g})" if finite else ""
            where = f"above 1 - (A - 1) f = {c:.4g}, so the other actions together fall below their floors"
        reason = f"the demonstrator took this action with frequency P(a | s) = {p_hat[a]:.4g}{bound}, {where} {slack}; {advice}"
        raise InfeasibleFloorError(f"{_where(state, a)}: {reason}", action=a, state=state, p_action=float(p_hat[a]),
                                   floor=f, reason=reason, largest_floor=f_max)
    return m_lo, m_hi


def interventional_ends(joint_lo: np.ndarray, joint_hi: np.ndarray, mask: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
    """The ends of ``M_a`` without the checks: ``m_lo = L / c`` and ``m_hi = min(U / f, 1)`` on the support.

    Args:
        joint_lo, joint_hi, mask: shape (..., A, Y), any leading axes (states).
        f: a checked floor (:func:`check_behaviour_floor`).

    Returns:
        ``(m_lo, m_hi)``, shape (..., A, Y).
    """
    c = 1.0 - (mask.shape[-2] - 1) * f
    m_lo = np.where(mask, joint_lo / c, 0.0)
    m_hi = np.where(mask, np.minimum(joint_hi, f) / f if f > 0 else 1.0, 0.0)  # min(U / f, 1) without overflow
    return m_lo, m_hi


def extreme_mean(values: np.ndarray, m_lo: np.ndarray, m_hi: np.ndarray, *, maximize: bool) -> np.ndarray:
    """``max`` (or ``min``) of ``sum_y values[y] mu(y)`` over ``{m_lo <= mu <= m_hi, sum mu = 1}`` per row.

    The fractional knapsack: start at ``m_lo`` and give the rest of the unit mass to the
    outcomes in order of decreasing (increasing) value, each up to ``m_hi``.

    Args:
        values: shape (Y,).
        m_lo, m_hi: shape (..., Y), with ``sum m_lo <= 1 <= sum m_hi`` per row (up to rounding).

    Returns:
        shape (...,).
    """
    order = np.argsort(-values if maximize else values, kind="stable")
    room = (m_hi - m_lo)[..., order]
    slack = 1.0 - m_lo.sum(axis=-1, keepdims=True)
    before = np.cumsum(room, axis=-1) - room
    extra = np.clip(slack - before, 0.0, room)
    return m_lo @ values + extra @ values[order]


def reward_ends(values: np.ndarray, m_lo: np.ndarray, m_hi: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sharp bounds on ``E[r | do(a)]`` over ``M_a``, within the support's range; shapes (..., A, R) to (..., A)."""
    v_min = np.where(mask, values, np.inf).min(axis=-1)
    v_max = np.where(mask, values, -np.inf).max(axis=-1)
    lo = np.clip(extreme_mean(values, m_lo, m_hi, maximize=False), v_min, v_max)
    hi = np.clip(extreme_mean(values, m_lo, m_hi, maximize=True), v_min, v_max)
    return lo, np.maximum(hi, lo)


def coordinate_extremes(m_lo: np.ndarray, m_hi: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each coordinate's extremes over ``M_a``: ``max(m_lo_k, 1 - sum_{j != k} m_hi_j)`` and
    ``min(m_hi_k, 1 - sum_{j != k} m_lo_j)``, 0 outside the support; shapes (..., A, K)."""
    lo = np.maximum(m_lo, 1.0 - (m_hi.sum(axis=-1, keepdims=True) - m_hi))
    hi = np.minimum(m_hi, 1.0 - (m_lo.sum(axis=-1, keepdims=True) - m_lo))
    lo = np.where(mask, np.clip(lo, 0.0, 1.0), 0.0)
    hi = np.where(mask, np.clip(hi, 0.0, 1.0), 0.0)
    return lo, np.maximum(hi, lo)


def floor_reward_bounds(
    joint: np.ndarray,
    values: np.ndarray,
    mask: np.ndarray,
    behaviour_floor: float,
    *,
    n: int | None = None,
    delta: float | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Sharp (exact joint) or valid (finite sample) bounds on ``E[r | s, do(a)]`` under the floor.

    Args:
        joint: shape (A, R), checked ``P(A = a, r = values[j] | s)``.
        values: shape (R,).
        mask: shape (A, R) bool, the resolved support.
        behaviour_floor: ``f`` in ``[0, 1 / A]``.
        n, delta: as in :func:`causalnav.bounds.causal.reward_bounds`.
        state: a label for error messages.

    Returns:
        ``(lo, hi)``, each shape (A,).

    Raises:
        InfeasibleFloorError: the data contradict the floor.
    """
    L, U = joint_box(joint, mask, n=n, delta=delta)
    m_lo, m_hi = interventional_box(L, U, mask, behaviour_floor, plug_in=joint, finite=delta is not None, state=state)
    return reward_ends(values, m_lo, m_hi, mask)


def floor_transition_bounds(
    joint: np.ndarray,
    mask: np.ndarray,
    behaviour_floor: float,
    *,
    n: int | None = None,
    delta: float | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Sharp (exact joint) or valid (finite sample) bounds on ``P(S' = k | s, do(a))`` under the floor.

    Each bound is the extreme of one coordinate over ``M_a``:
    ``lo_k = max(m_lo_k, 1 - sum_{j != k} m_hi_j)`` and ``hi_k = min(m_hi_k, 1 - sum_{j != k} m_lo_j)``.
    The box ``{lo <= p <= hi, sum p = 1}`` is then ``M_a`` itself, so interval value
    iteration on these bounds optimises over exactly the sharp set.

    Args:
        joint: shape (A, K), checked ``P(A = a, S' = k | s)``.
        mask: shape (A, K) bool, the resolved support.
        behaviour_floor, n, delta, state: as in :func:`floor_reward_bounds`.

    Returns:
        ``(lo, hi)``, each shape (A, K); 0 outside the support.
    """
    L, U = joint_box(joint, mask, n=n, delta=delta)
    m_lo, m_hi = interventional_box(L, U, mask, behaviour_floor, plug_in=joint, finite=delta is not None, state=state)
    return coordinate_extremes(m_lo, m_hi, mask)


# --- The reference: the full LP over response types (tests and ``bounds.method = "lp"``) ---


class _TypeLP:
    """The response-type LP at one state, built once and solved for several objectives with HiGHS.

    Types are whole vectors of potential outcomes ``t = (y_1, ..., y_A)``, ``y_a in S_a``;
    the variable is ``q(b, t) = P(A = b, T = t)``. Constraints: ``L <= sum_{t: t_a = y}
    q(a, t) <= U`` (equalities for an exact joint), ``sum q = 1`` and the floor
    ``f sum_b q(b, t) - q(a, t) <= 0``.
    """

    def __init__(self, joint_lo: np.ndarray, joint_hi: np.ndarray, mask: np.ndarray, f: float, state=None):
        import scipy.sparse as sp

        A, _ = mask.shape
        choices = [np.flatnonzero(row) for row in mask]
        count = int(np.prod([len(ch) for ch in choices], dtype=float))
        if count > MAX_TYPES:
            raise ValueError(
                f"the response-type LP would need {count} latent types (limit {MAX_TYPES}); use the closed form "
                "(bounds.method = 'closed_form'), which is its exact reduction"
            )
        self.types = np.array(list(itertools.product(*choices)), dtype=np.int64).reshape(-1, A)  # (T, A)
        T = self.types.shape[0]
        self.A, self.T, self.state = A, T, state
        nv = A * T
        col = lambda b: np.arange(b * T, (b + 1) * T)  # noqa: E731
        rows_eq, cols_eq, b_eq, rows_ub, cols_ub, data_ub, b_ub = [], [], [], [], [], [], []
        exact = np.array_equal(joint_lo, joint_hi)
        r_eq = r_ub = 0
        for a in range(A):
            for y in choices[a]:
                sel = col(a)[self.types[:, a] == y]
                if exact:
                    rows_eq += [r_eq] * sel.size
                    cols_eq += sel.tolist()
                    b_eq.append(joint_lo[a, y])
                    r_eq += 1
                else:
                    for sign, rhs in ((1.0, joint_hi[a, y]), (-1.0, -joint_lo[a, y])):
                        rows_ub += [r_ub] * sel.size
                        cols_ub += sel.tolist()
                        data_ub += [sign] * sel.size
                        b_ub.append(rhs)
                        r_ub += 1
        rows_eq += [r_eq] * nv
        cols_eq += list(range(nv))
        b_eq.append(1.0)
        r_eq += 1
        if f > 0:
            for a in range(A):
                for t in range(T):
                    for b in range(A):
                        rows_ub.append(r_ub)
                        cols_ub.append(b * T + t)
                        data_ub.append(f - (1.0 if b == a else 0.0))
                    b_ub.append(0.0)
                    r_ub += 1
        self.A_eq = sp.csr_matrix((np.ones(len(rows_eq)), (rows_eq, cols_eq)), shape=(r_eq, nv))
        self.b_eq = np.array(b_eq)
        self.A_ub = sp.csr_matrix((data_ub, (rows_ub, cols_ub)), shape=(r_ub, nv)) if r_ub else None
        self.b_ub = np.array(b_ub) if r_ub else None

    def solve(self, type_coeff: np.ndarray) -> tuple[float, float]:
        """``(min, max)`` of ``sum_t type_coeff[t] P(T = t)`` over the feasible set."""
        from scipy.optimize import linprog

        c = np.tile(type_coeff, self.A)
        out = []
        for sign in (1.0, -1.0):
            res = linprog(sign * c, A_ub=self.A_ub, b_ub=self.b_ub, A_eq=self.A_eq, b_eq=self.b_eq, bounds=(0, None), method="highs")
            if res.status == 2:
                where = f"state {self.state}" if self.state is not None else "this state"
                reason = "no demonstrator obeying the behaviour floor fits the data (type LP infeasible)"
                raise InfeasibleFloorError(f"{where}: {reason}", action=-1, state=self.state, reason=reason)
            if res.status != 0:
                raise RuntimeError(f"HiGHS returned status {res.status} ({res.message}) for the response-type LP")
            out.append(sign * float(res.fun))
        return out[0], out[1]


def type_lp_reward_bounds(
    joint: np.ndarray,
    values: np.ndarray,
    *,
    support=None,
    behaviour_floor: float = 0.0,
    box: tuple[np.ndarray, np.ndarray] | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The response-type LP for ``E[r | s, do(a)]`` under the floor (reference; see the module docstring).

    Args:
        joint: shape (A, R), plug-in ``P(A = a, r = values[j] | s)``.
        values: shape (R,).
        support: as in :func:`causalnav.bounds.causal.reward_bounds`.
        behaviour_floor: ``f`` in ``[0, 1 / A]``.
        box: ``(L, U)``, shape (A, R) each: constrain the joint to this box instead
            of pinning it (the finite-sample LP).
        state: a label for error messages.

    Returns:
        ``(lo, hi)``, each shape (A,).
    """
    from causalnav.bounds.causal import check_joint, check_outside_support, resolve_support

    joint = check_joint(joint, "reward joint")
    values = check_reward_values(values, joint.shape[1])
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "reward joint")
    f = check_behaviour_floor(behaviour_floor, joint.shape[0])
    L, U = box if box is not None else (np.where(mask, joint, 0.0),) * 2
    if f > 0:
        interventional_box(L, U, mask, f, plug_in=joint, finite=box is not None, state=state)  # the clear error, before the solver's
    lp = _TypeLP(L, U, mask, f, state)
    A = joint.shape[0]
    lo, hi = np.empty(A), np.empty(A)
    for a in range(A):
        lo[a], hi[a] = lp.solve(values[lp.types[:, a]])
    return lo, hi


def type_lp_transition_bounds(
    joint: np.ndarray,
    *,
    support=None,
    behaviour_floor: float = 0.0,
    box: tuple[np.ndarray, np.ndarray] | None = None,
    state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The response-type LP for ``P(S' = k | s, do(a))`` under the floor (reference).

    Args:
        joint: shape (A, K), plug-in ``P(A = a, S' = k | s)``.
        support, behaviour_floor, box, state: as in :func:`type_lp_reward_bounds`.

    Returns:
        ``(lo, hi)``, each shape (A, K); 0 outside the support.
    """
    from causalnav.bounds.causal import check_joint, check_outside_support, resolve_support

    joint = check_joint(joint, "transition joint")
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "transition joint")
    f = check_behaviour_floor(behaviour_floor, joint.shape[0])
    L, U = box if box is not None else (np.where(mask, joint, 0.0),) * 2
    if f > 0:
        interventional_box(L, U, mask, f, plug_in=joint, finite=box is not None, state=state)
    lp = _TypeLP(L, U, mask, f, state)
    A, K = joint.shape
    lo, hi = np.zeros((A, K)), np.zeros((A, K))
    for a in range(A):
        for k in np.flatnonzero(mask[a]):
            lo[a, k], hi[a, k] = lp.solve((lp.types[:, a] == k).astype(float))
    return lo, hi
