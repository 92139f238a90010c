"""Closed-form causal bounds on ``E[r | s, do(a)]`` and ``P(s' | s, do(a))`` from one state's observational joint.

The causal graph at a state is ``U -> A``, ``U -> Y`` and ``A -> Y`` with ``U`` hidden
and nothing else known. The paper's response-function LP (:mod:`causalnav.bounds.lp`)
then has a closed-form optimum. Write ``p_a = P(A = a)``. Row ``U_a = a`` of the LP is
pinned to the observed ``P(A = a, Y = .)``; every other row ``i`` has its own action's
outcome pinned but the outcome it would give under ``do(a)`` is free, and those rows
carry mass ``1 - p_a``. So the optimum puts all of that mass on the best (worst)
outcome allowed under ``a``::

    E[r | do(a)]      in [ sum_j v_j P(a, v_j) + (1 - p_a) min S_a ,
                           sum_j v_j P(a, v_j) + (1 - p_a) max S_a ]
    P(Y = k | do(a))  in [ P(a, k) + (1 - p_a) [S_a == {k}] ,
                           P(a, k) + (1 - p_a) [k in S_a] ]

where ``S_a`` is the set of outcomes allowed under ``do(a)`` (the support). These are
Manski's natural bounds. Constraints pinning ``P(Y | do(m))`` for other actions
``m != a`` cannot tighten them: a row's outcome under ``m`` and under ``a`` may be
coupled arbitrarily, so any feasible prior leaves the optimum unchanged (tested
against the LP in ``tests/test_bounds_lp.py``).

Supports:

- ``None`` (global): every value of the alphabet (the global reward range; every next state);
- ``"observed"``: the outcomes seen at ``(s, a)``. Valid when the demonstrator gives every
  action positive probability under every context (an epsilon-greedy demonstrator does),
  since then every outcome possible under ``do(a)`` has positive observational mass.
  From finite data this is an assumption (an outcome may exist and not have been seen
  yet); the finite-sample guarantee below is unconditional only for the global or a
  correct user-given support;
- a boolean mask, shape (Y,) or (A, Y): a user-given support.

Finite-sample validity (``n`` and ``delta`` given): each endpoint is the mean of a
bounded variable over the ``n`` records at the state, e.g. the lower reward endpoint is
``E[(r - min S_a) 1{A = a}] + min S_a``. Rewards use the exact Clopper-Pearson bound where at
most two rewards are allowed under ``do(a)`` (the endpoint's variable is then 0 or 1) and
Chernoff's bound for bounded variables otherwise (the KL inversion of :func:`chernoff_lower`);
``concentration="hoeffding"`` gives Hoeffding's looser radius, what earlier versions used.
Transitions use the exact Clopper-Pearson interval of a Bernoulli mean. Each endpoint is at level
``delta / (number of endpoints)``, so all bounds at the state hold together with
probability at least ``1 - delta`` (union bound), for records that are independent given
the state (per-step contexts or independent (state, context) samples).

A known behaviour floor (``behaviour_floor = f > 0``: every ``pi(a | s, u) >= f``) gives
tighter sharp bounds; their derivation and finite-sample guarantee are in
:mod:`causalnav.bounds.floor`. ``f = 0`` is exactly the closed form above.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

Support = None | Literal["observed"] | np.ndarray
Concentration = Literal["chernoff", "hoeffding"]
CONCENTRATIONS = ("chernoff", "hoeffding")

MASS_TOL = 1e-12  # mass within this of zero is float noise: no observed outcome, and no negative entry


def resolve_support(joint: np.ndarray, support: Support) -> np.ndarray:
    """Boolean mask of allowed outcomes per action, shape (A, Y).

    Actions with no observed outcome under ``"observed"`` fall back to every outcome.
    """
    A, Y = joint.shape
    if support is None:
        return np.ones((A, Y), dtype=bool)
    if isinstance(support, str):
        if support != "observed":
            raise ValueError(f"support must be None, 'observed' or a boolean mask, got {support!r}")
        mask = joint > MASS_TOL
        mask[~mask.any(axis=1)] = True
        return mask
    mask = np.asarray(support, dtype=bool)
    if mask.shape == (Y,):
        mask = np.broadcast_to(mask, (A, Y)).copy()
    if mask.shape != (A, Y):
        raise ValueError(f"support mask must have shape ({Y},) or ({A}, {Y}), got {mask.shape}")
    if not mask.any(axis=1).all():
        raise ValueError(f"support mask allows no outcome for action(s) {np.flatnonzero(~mask.any(axis=1)).tolist()}: every action needs at least one allowed outcome")
    return mask


def check_joint(joint: np.ndarray, name: str) -> np.ndarray:
    """One state's observed joint, shape (A, Y), as floats clipped at 0.

    Raises:
        ValueError: naming ``name``, if it is not 2-D, not finite, negative, or does not sum to one.
    """
    joint = np.asarray(joint, dtype=float)
    if joint.ndim != 2:
        raise ValueError(f"{name} must have shape (A, Y), got {joint.shape}")
    if not np.isfinite(joint).all() or (joint < -MASS_TOL).any():
        raise ValueError(f"{name} must be finite and non-negative")
    total = joint.sum()
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"{name} must sum to one over actions and outcomes (it sums to {total:.6g})")
    return np.clip(joint, 0.0, None)


def check_outside_support(joint: np.ndarray, mask: np.ndarray, name: str) -> None:
    """Raise a ValueError naming ``name`` if the joint (A, Y) has observed mass where the support mask (A, Y) allows none."""
    outside = (joint > 1e-9) & ~mask
    if outside.any():
        a, y = np.argwhere(outside)[0]
        raise ValueError(f"{name}: outcome {y} has observed mass {joint[a, y]:.3g} under action index {a} but the support excludes it; "
                         "an outcome the data show is possible under do(a), so allow it in the mask (or use support='observed')")


#: How far ``joint * n`` may lie from whole numbers (per record of ``n``) and still be read as counts: float division
#: ``count / n`` leaves far less; the joint of another count leaves a fraction of a record almost everywhere.
COUNT_TOLERANCE = 1e-6


def check_finite_sample(n, delta: float, joint: np.ndarray | None = None) -> None:
    """The arguments of finite-sample bounds: a sample count must come with ``delta``, and ``delta`` lies in (0, 1).

    Args:
        n: records behind the joint, a number or shape (S,) (one per state): whole and non-negative.
        delta: the failure probability.
        joint: the plug-in joint the bounds read, shape (A, Y), or (S, A, Y) with one ``n`` per
            state: ``joint * n`` must be the records' counts.

    Raises:
        ValueError: ``n`` missing, negative or fractional (the bounds would silently be vacuous, or
            taken at a count no data have), ``joint * n`` not whole numbers (``n`` is not the
            records behind this joint: the whole dataset's size, say, claims a confidence the state's
            records do not give), or ``delta`` outside (0, 1).
    """
    if n is None:
        raise ValueError("finite-sample bounds need the sample count n together with delta")
    counts = np.asarray(n, dtype=float)
    bad = ~np.isfinite(counts) | (counts < 0) | (counts != np.round(counts))
    if bad.any():
        raise ValueError(f"the sample count n must be a whole number of records, at least 0, got {counts[bad].ravel()[0]:g}; "
                         "pass the number of records behind the joint (ObservationalData.counts)")
    if joint is not None:
        joint = np.asarray(joint, dtype=float)
        per_state = counts.reshape(counts.shape + (1,) * (joint.ndim - counts.ndim))
        scaled = joint * per_state
        off = np.abs(scaled - np.round(scaled)) > COUNT_TOLERANCE * np.maximum(per_state, 1.0)
        if off.any():
            where = tuple(int(i) for i in np.argwhere(off)[0])
            at = f" at state {where[0]}" if joint.ndim == 3 else ""
            n_here = counts.ravel()[where[0]] if counts.ndim else counts
            raise ValueError(f"n = {n_here:g} records cannot be behind this joint{at}: joint * n = {scaled[where]:.6g} at {where} is not a "
                             "whole count; n is the number of records at the state the joint is estimated from "
                             "(ObservationalData.counts[s]), not the whole dataset's size")
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta must lie in (0, 1), got {delta}")


def check_reward_values(values, n_values: int) -> np.ndarray:
    """The reward alphabet as floats, shape ``(n_values,)``, every value finite.

    Raises:
        ValueError: another shape, or a NaN or infinite value (every bound it enters would be NaN, silently).
    """
    values = np.asarray(values, dtype=float)
    if values.shape != (n_values,):
        raise ValueError(f"values must have shape ({n_values},), got {values.shape}")
    if not np.isfinite(values).all():
        j = int(np.flatnonzero(~np.isfinite(values))[0])
        raise ValueError(f"reward values must be finite numbers, got {values[j]} at index {j} of {values.tolist()}")
    return values


def check_concentration(concentration: str) -> None:
    """Refuse an unknown ``concentration``, naming the choices."""
    if concentration not in CONCENTRATIONS:
        raise ValueError(f"concentration must be one of {CONCENTRATIONS}, got {concentration!r}")


def lower_mean(mean: np.ndarray, n: np.ndarray | int, level: float, concentration: Concentration,
               binary: np.ndarray | bool = False) -> np.ndarray:
    """A one-sided lower confidence bound on a mean of ``n`` i.i.d. draws in ``[0, 1]``, at confidence ``1 - level``.

    ``"hoeffding"``: ``mean - sqrt(log(1 / level) / (2 n))``. ``"chernoff"``: the exact
    Clopper-Pearson bound of the count ``mean n`` where ``binary`` (the draws are 0 or 1),
    :func:`chernoff_lower` elsewhere; each computed only where it is used.

    Args:
        mean, n: the sample means and their draw counts, broadcastable to one shape.
        binary: broadcastable to that shape, where the draws take only the values 0 and 1.

    Returns:
        the bounds, the broadcast shape, not clipped.
    """
    check_concentration(concentration)
    mean, n = np.broadcast_arrays(np.asarray(mean, dtype=float), np.asarray(n, dtype=float))
    if concentration == "hoeffding":
        return mean - np.sqrt(np.log(1.0 / level) / (2.0 * n))
    binary = np.broadcast_to(binary, mean.shape)
    out = np.empty(mean.shape)
    out[binary], _ = clopper_pearson(np.rint(mean[binary] * n[binary]), n[binary], level)
    out[~binary] = chernoff_lower(mean[~binary], n[~binary], level)
    return out


def bernoulli_kl(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``kl(p || q)`` between Bernoulli means, elementwise; ``q`` is kept inside (0, 1) so the result is finite."""
    from scipy.special import rel_entr  # x log(x / y), 0 at x = 0

    p = np.clip(p, 0.0, 1.0)
    q = np.clip(q, 1e-300, 1.0 - 1e-16)
    return rel_entr(p, q) + rel_entr(1.0 - p, 1.0 - q)


def chernoff_lower(mean: np.ndarray, n: np.ndarray | int, level: float) -> np.ndarray:
    """One-sided lower confidence bound on the mean of ``n`` i.i.d. draws in ``[0, 1]``, at confidence ``1 - level``.

    The smallest ``q <= mean`` with ``n kl(mean || q) <= log(1 / level)``: Chernoff's bound
    for bounded variables (Hoeffding 1963, Theorem 1; a Bernoulli variable is the worst case for
    a given mean), the inversion KL-UCB uses. By Pinsker's inequality it is never below
    Hoeffding's ``mean - sqrt(log(1 / level) / (2 n))``, and it is much tighter for means near
    0 or 1: the mass a rarely taken action puts on an endpoint.

    Args:
        mean: the sample means, any shape, in ``[0, 1]``.
        n: the number of draws, broadcastable to ``mean``, positive.
        level: the failure probability of each bound.

    Returns:
        the lower bounds, the shape of ``mean``, in ``[0, mean]``.
    """
    mean = np.clip(np.asarray(mean, dtype=float), 0.0, 1.0)
    budget = np.log(1.0 / level) / np.asarray(n, dtype=float)
    lo = np.zeros_like(mean)
    hi = mean.copy()
    # kl(mean || q) falls as q rises to mean: bisect for the crossing (60 halvings reach float precision).
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = bernoulli_kl(mean, mid) <= budget
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, mid)
    return np.where(bernoulli_kl(mean, np.zeros_like(mean)) <= budget, 0.0, hi)


def per_state_level(delta: float, n_states: int) -> float:
    """The finite-sample level of one state's reward (or transition) bounds: ``delta / (2 S)``.

    All reward and transition bounds at all ``S`` states then hold together with
    probability at least ``1 - delta`` (a union bound over ``2 S`` families).
    """
    return delta / (2 * n_states)


def reward_bounds(
    joint: np.ndarray,
    values: np.ndarray,
    *,
    support: Support = None,
    n: int | None = None,
    delta: float | None = None,
    behaviour_floor: float = 0.0,
    concentration: Concentration = "chernoff",
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``E[r | s, do(a)]`` for every action at one state.

    Args:
        joint: shape (A, R), ``joint[a, j] = P(A = a, r = values[j] | s)``.
        values: shape (R,), the reward alphabet.
        support: allowed rewards (see the module docstring).
        n: number of records at the state behind ``joint`` (plug-in estimate).
        delta: with ``n``, the bounds hold together with probability at least ``1 - delta``.
            ``None`` gives the plug-in (exact when ``joint`` is exact) bounds.
        behaviour_floor: ``f`` in ``[0, 1 / A]``, known ``pi(a | s, u) >= f`` for every action
            and context; ``f > 0`` gives the sharp bounds of :mod:`causalnav.bounds.floor`.
        concentration: with ``delta`` and ``f = 0``, how each endpoint's mean is bounded:
            ``"chernoff"`` (Clopper-Pearson for a two-valued support, :func:`chernoff_lower`
            otherwise; never looser) or ``"hoeffding"`` (Hoeffding's radius, what earlier versions
            used; kept so that their runs can be reproduced).

    Returns:
        ``(lo, hi)``, each shape (A,), with ``lo <= hi``.

    Raises:
        causalnav.bounds.floor.InfeasibleFloorError: the data contradict the floor.
    """
    joint = check_joint(joint, "reward joint")
    check_concentration(concentration)
    values = check_reward_values(values, joint.shape[1])
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "reward joint")
    if behaviour_floor != 0.0:
        from causalnav.bounds.floor import floor_reward_bounds

        return floor_reward_bounds(joint, values, mask, behaviour_floor, n=n, delta=delta)
    v_min = np.where(mask, values, np.inf).min(axis=1)
    v_max = np.where(mask, values, -np.inf).max(axis=1)
    p_a = joint.sum(axis=1)
    lo = joint @ values + (1.0 - p_a) * v_min
    hi = joint @ values + (1.0 - p_a) * v_max
    if delta is not None:
        check_finite_sample(n, delta, joint)
        if n <= 0:
            lo, hi = v_min.copy(), v_max.copy()
        else:
            lo, hi = finite_sample_endpoints(joint, values, mask, v_min, v_max, n, delta / (2 * joint.shape[0]), concentration)
    lo = np.clip(lo, v_min, v_max)
    hi = np.clip(hi, v_min, v_max)
    return lo, np.maximum(hi, lo)


def finite_sample_endpoints(joint: np.ndarray, values: np.ndarray, mask: np.ndarray, v_min: np.ndarray, v_max: np.ndarray,
                            n: np.ndarray | int, level: float, concentration: Concentration) -> tuple[np.ndarray, np.ndarray]:
    """Finite-sample reward endpoints from the plug-in joint, each endpoint's mean bounded at ``level``.

    The lower endpoint is ``v_min + w E[Z]`` with ``Z = (r - v_min) / w 1{A = a}`` and the upper one
    ``v_max - w E[Z']`` with ``Z' = (v_max - r) / w 1{A = a}``, ``w = v_max - v_min``; both ``Z``
    and ``Z'`` lie in ``[0, 1]``, so a lower confidence bound on each mean bounds its endpoint.
    ``"chernoff"``: where at most two rewards are allowed under ``do(a)`` (a payout or not), ``Z``
    and ``Z'`` take only the values 0 and 1 and their counts are binomial, so the exact
    Clopper-Pearson bound; otherwise :func:`chernoff_lower`. Both are never below Hoeffding's
    ``mean - sqrt(log(1 / level) / (2 n))``, the ``"hoeffding"`` choice.

    Args:
        joint: shape (..., A, R), the plug-in ``P(A = a, r = values[j])``.
        values: shape (R,).
        mask: the support, broadcastable to ``joint``.
        v_min, v_max: shape (..., A), the least and greatest reward allowed under ``do(a)``.
        n: the records behind each joint, broadcastable to ``v_min``.
        level: the failure probability of each endpoint.
        concentration: ``"chernoff"`` or ``"hoeffding"``.

    Returns:
        ``(lo, hi)``, each shape (..., A), not yet clipped to ``[v_min, v_max]``.
    """
    width = v_max - v_min
    safe = np.where(width > 0.0, width, 1.0)
    above = np.where(mask, (values - v_min[..., None]) / safe[..., None], 0.0)
    below = np.where(mask, (v_max[..., None] - values) / safe[..., None], 0.0)
    # At most two allowed rewards: Z and Z' are 0 or 1, their counts among the n records binomial.
    binary = np.broadcast_to(mask, joint.shape).sum(axis=-1) <= 2
    low_above = lower_mean((joint * above).sum(axis=-1), n, level, concentration, binary)
    low_below = lower_mean((joint * below).sum(axis=-1), n, level, concentration, binary)
    return v_min + width * low_above, v_max - width * low_below


def clopper_pearson(k: np.ndarray, n: np.ndarray | int, level: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Clopper-Pearson bounds of a Bernoulli mean, each at confidence ``1 - level``."""
    from scipy import stats  # scipy.stats costs a third of a second at import; only finite-sample bounds need it

    k = np.asarray(k, dtype=float)
    lower = np.where(k > 0, stats.beta.ppf(level, k, n - k + 1), 0.0)
    upper = np.where(k < n, stats.beta.ppf(1.0 - level, k + 1, n - k), 1.0)
    return np.nan_to_num(lower, nan=0.0), np.nan_to_num(upper, nan=1.0)


def transition_bounds(
    joint: np.ndarray,
    *,
    support: Support = None,
    n: int | None = None,
    delta: float | None = None,
    behaviour_floor: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on ``P(S' = k | s, do(a))`` for every action and next state at one state.

    Args:
        joint: shape (A, K), ``joint[a, k] = P(A = a, S' = k | s)``.
        support: allowed next states (see the module docstring).
        n, delta, behaviour_floor: as in :func:`reward_bounds`.

    Returns:
        ``(lo, hi)``, each shape (A, K); outside the support both are 0.
    """
    joint = check_joint(joint, "transition joint")
    A, K = joint.shape
    mask = resolve_support(joint, support)
    check_outside_support(joint, mask, "transition joint")
    if behaviour_floor != 0.0:
        from causalnav.bounds.floor import floor_transition_bounds

        return floor_transition_bounds(joint, mask, behaviour_floor, n=n, delta=delta)
    single = mask.sum(axis=1) == 1
    p_a = joint.sum(axis=1, keepdims=True)
    if delta is None:
        lo = joint + (1.0 - p_a) * (single[:, None] & mask)
        hi = joint + (1.0 - p_a) * mask
    else:
        check_finite_sample(n, delta, joint)
        if n <= 0:
            lo = (single[:, None] & mask).astype(float)
            hi = mask.astype(float)
        else:
            n_endpoints = 2 * int(mask.sum())
            level = delta / max(n_endpoints, 1)
            count_ak = np.rint(joint * n)
            count_other = np.rint((p_a - joint) * n)  # records with A = a and S' != k
            # lo endpoint is the mean of 1{A=a, S'=k}; hi endpoint is 1 - mean of 1{A=a, S'!=k}.
            lo_mass, _ = clopper_pearson(count_ak, n, level)
            other_lo, _ = clopper_pearson(count_other, n, level)
            # A single allowed outcome takes all of do(a)'s mass.
            lo = np.where(single[:, None] & mask, 1.0, lo_mass)
            hi = np.where(mask, 1.0 - other_lo, 0.0)
    lo = np.where(mask, np.clip(lo, 0.0, 1.0), 0.0)
    hi = np.where(mask, np.clip(hi, 0.0, 1.0), 0.0)
    return lo, np.maximum(hi, lo)
