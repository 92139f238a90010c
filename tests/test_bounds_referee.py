"""A referee's checks of the bounds against code written here from first principles: value bounds valid however the
iteration stops, the naive model's goals on successor lists, an independent response-type LP (also over joint outcomes),
explicit confounded models that attain the bounds, finite-sample coverage and nesting in delta, and refused inputs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from scipy.optimize import linprog

from causalnav.bounds import interval_value_iteration, model_intervals, naive_model, reward_bounds, transition_bounds
from causalnav.bounds.causal import resolve_support
from causalnav.bounds.coupled import coupled_value_iteration, outcome_box, outcome_support
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.tabular.observational import empirical_joints, exact_joints

METHODS = ("value_iteration", "policy_iteration", "cached_vertex", "gauss_seidel")


# --- value bounds that are bounds however the iteration stops ----------------------------------


def _one_state_loop(gamma: float):
    """One state, one action, reward 1, a self-loop: every interval is a point and V* = 1 / (1 - gamma)."""
    r = np.ones((1, 1))
    p = np.ones((1, 1, 1))
    return r, p, 1.0 / (1.0 - gamma)


@pytest.mark.parametrize("method", METHODS)
def test_a_loose_tolerance_still_gives_bounds_on_v_star(method):
    """``tol`` may make the bounds wider, never wrong: from a start at 0 the sweeps approach V* = 100 from below,
    so a result that was merely within ``tol`` of the fixed point would put V_hi below V*."""
    gamma = 0.99
    r, p, v_star = _one_state_loop(gamma)
    vb = interval_value_iteration(r, r, p, p, gamma, tol=1e-2, method=method)
    assert vb.V_lo[0] <= v_star + 1e-9 <= vb.V_hi[0] + 2e-9
    assert vb.Q_lo[0, 0] <= v_star + 1e-9 <= vb.Q_hi[0, 0] + 2e-9
    assert vb.V_hi[0] - vb.V_lo[0] <= 2e-2 + 1e-9  # and no wider than twice the tolerance


def test_an_iteration_cap_gives_wide_but_valid_bounds():
    """Stopped after five sweeps, far from the fixed point, the plain iteration's bounds still contain V*."""
    gamma = 0.99
    r, p, v_star = _one_state_loop(gamma)
    vb = interval_value_iteration(r, r, p, p, gamma, method="value_iteration", max_iter=5)
    assert vb.V_lo[0] <= v_star + 1e-9 and v_star <= vb.V_hi[0] + 1e-9
    m = np.zeros((1, 1, 2))
    m[0, 0, 1] = 1.0  # the one outcome: back to state 0 with reward value 1
    for start in (None, (np.zeros(1), np.zeros(1))):
        cb = coupled_value_iteration(m, m, np.array([0.0, 1.0]), gamma, terminal=np.zeros(1, dtype=bool), max_iter=5, start=start)
        assert cb.V_lo[0] <= v_star + 1e-9 and v_star <= cb.V_hi[0] + 1e-9
        assert cb.iterations == 5


@pytest.mark.parametrize("seed", range(6))
def test_on_random_interval_mdps_every_method_brackets_the_fixed_point_at_any_tolerance(seed):
    """For tol in {1e-1, 1e-3}: V_hi(tol) >= V_hi >= V_hi(tol) - 2 tol (resp. V_lo), against the fixed point at 1e-13;
    Q likewise; terminal states of the coupled iteration stay at exactly 0."""
    rng = np.random.default_rng(seed)
    S, A = 6, 3
    model = random_contextual_mdp(rng, S=S, A=A, U=2, R=3)
    model.absorbing[S - 1] = True
    data = exact_joints(model, random_confounding_policy(rng, 2, S, A), outcomes=True)
    iv = model_intervals(data, terminal=model.absorbing)
    exact = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.95, tol=1e-13)
    for tol in (1e-1, 1e-3):
        for method in METHODS:
            vb = interval_value_iteration(iv.r_lo, iv.r_hi, iv.p_lo, iv.p_hi, 0.95, tol=tol, method=method)
            for got, want, side in ((vb.V_hi, exact.V_hi, 1), (vb.Q_hi, exact.Q_hi, 1), (vb.V_lo, exact.V_lo, -1), (vb.Q_lo, exact.Q_lo, -1)):
                assert np.all(side * (got - want) >= -1e-10), (method, tol)
                assert np.all(side * (got - want) <= 2 * tol + 1e-10), (method, tol)
    mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
    m_lo, m_hi = outcome_box(data.outcome_joint, mask, terminal=model.absorbing)
    sharp = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.95, terminal=model.absorbing, tol=1e-13)
    for tol in (1e-1, 1e-3):
        cb = coupled_value_iteration(m_lo, m_hi, data.reward_values, 0.95, terminal=model.absorbing, tol=tol)
        assert np.all(cb.Q_hi >= sharp.Q_hi - 1e-10) and np.all(cb.Q_lo <= sharp.Q_lo + 1e-10)
        assert np.all(cb.Q_hi <= sharp.Q_hi + 2 * tol + 1e-10) and np.all(cb.Q_lo >= sharp.Q_lo - 2 * tol - 1e-10)
        assert np.all(cb.Q_hi[model.absorbing] == 0.0) and np.all(cb.Q_lo[model.absorbing] == 0.0)


# --- the naive model on successor lists ---------------------------------------------------------


def test_the_naive_model_on_successor_lists_makes_the_goals_absorbing_as_the_dense_one_does():
    """Records never start at a goal (an episode ends there), so the goal's rows hold no data; ``terminal`` says that
    it pays 0 for ever. The sparse (large-arena) naive model must read it as the dense one does, not as an unseen
    pair (a self-loop at the lowest reward, worth r_min / (1 - gamma) instead of 0)."""
    S, A = 3, 2
    values = np.array([-1.0, 5.0])
    #          s  a  s2  r: state 2 is the goal, entered from state 1
    recs = [(0, 0, 1, -1.0), (0, 1, 0, -1.0), (1, 0, 2, 5.0), (1, 1, 0, -1.0), (1, 0, 2, 5.0)]
    s, a, s2, r = (np.array(c) for c in zip(*recs))
    terminal = np.array([False, False, True])
    kw = dict(n_states=S, n_actions=A, reward_values=values)
    dense = naive_model(empirical_joints(s, a, s2, r.astype(float), sparse=False, **kw), terminal)
    listed = naive_model(empirical_joints(s, a, s2, r.astype(float), sparse=True, **kw), terminal)
    np.testing.assert_allclose(listed[0].toarray().reshape(S, A, S), dense[0], atol=1e-12)
    np.testing.assert_allclose(listed[1], dense[1], atol=1e-12)
    np.testing.assert_array_equal(dense[1][2], [0.0, 0.0])
    np.testing.assert_array_equal(dense[0][2, :, 2], [1.0, 1.0])


# --- exactness: an LP over latent response types, written here from first principles -------------


def _type_lp(joint: np.ndarray, mask: np.ndarray, f: float, objective) -> tuple[float, float] | None:
    """``(min, max)`` of ``E[objective(T)]`` over every latent-type model that reproduces ``joint`` exactly.

    The context is WLOG the type ``t = (y_1, ..., y_A)``, ``y_b`` in the support of ``b`` (the outcome under
    ``do(b)``); the variables are ``q(b, t) = P(A = b, T = t)``, dense. Data: ``sum_{t: t_b = y} q(b, t) = P(b, y)``
    and ``sum q = 1``; floor: ``q(b, t) >= f sum_c q(c, t)``. None if no model fits (the floor is contradicted).
    """
    A = joint.shape[0]
    types = list(itertools.product(*[np.flatnonzero(mask[b]) for b in range(A)]))
    T = len(types)
    rows_eq, rhs_eq = [], []
    for b in range(A):
        for y in np.flatnonzero(mask[b]):
            row = np.zeros(A * T)
            row[b * T:(b + 1) * T] = [t[b] == y for t in types]
            rows_eq.append(row)
            rhs_eq.append(joint[b, y])
    rows_eq.append(np.ones(A * T))
    rhs_eq.append(1.0)
    rows_ub = []
    for b in range(A):
        for i in range(T):
            row = np.zeros(A * T)
            row[i::T] = f
            row[b * T + i] -= 1.0
            rows_ub.append(row)
    c = np.tile([objective(t) for t in types], A)  # E[g(T)] = sum_t g(t) sum_b q(b, t)
    out = []
    for sign in (1.0, -1.0):
        res = linprog(sign * c, A_ub=np.array(rows_ub), b_ub=np.zeros(len(rows_ub)), A_eq=np.array(rows_eq), b_eq=rhs_eq,
                      bounds=(0, None), method="highs")
        if res.status == 2:
            return None
        assert res.status == 0, res.message
        out.append(sign * res.fun)
    return out[0], out[1]


def _random_joint(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """An arbitrary joint (A, Y) with zero cells (some actions possibly never taken) and a reward alphabet (Y,)."""
    A, Y = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    while True:
        joint = rng.dirichlet(np.full(A * Y, 0.7)).reshape(A, Y) * (rng.random((A, Y)) > 0.3)
        if joint.sum() > 0:
            return joint / joint.sum(), np.sort(rng.choice(np.arange(-5, 6), Y, replace=False)).astype(float)


def _floors(joint: np.ndarray) -> list[float]:
    """0, a floor inside the data's, the data's largest (p_min), and one just past it."""
    p_min, A = float(joint.sum(1).min()), joint.shape[0]
    return [f for f in (0.0, 0.5 * p_min, p_min, p_min + 0.02) if f <= 1.0 / A]


@pytest.mark.parametrize("seed", range(4))
def test_the_bounds_are_the_type_lp_on_arbitrary_joints_and_refuse_exactly_the_floors_no_model_fits(seed):
    """reward_bounds and transition_bounds (f = 0, under a floor, global and observed supports) equal the LP here
    to 1e-7 on joints with empty cells and unplayed actions; an InfeasibleFloorError exactly when the LP is infeasible."""
    rng = np.random.default_rng([seed, 77])
    checked = refused = 0
    for _ in range(15):
        joint, values = _random_joint(rng)
        A, Y = joint.shape
        for f in _floors(joint):
            for support in (None, "observed"):
                mask = resolve_support(joint, support)
                try:
                    lo, hi = reward_bounds(joint, values, support=support, behaviour_floor=f)
                    plo, phi = transition_bounds(joint, support=support, behaviour_floor=f)
                except InfeasibleFloorError:
                    assert _type_lp(joint, mask, f, lambda t: 0.0) is None, (joint, f)
                    refused += 1
                    continue
                for a in range(A):
                    assert _type_lp(joint, mask, f, lambda t: values[t[a]]) == pytest.approx((lo[a], hi[a]), abs=1e-7)
                    for k in range(Y):
                        want = _type_lp(joint, mask, f, lambda t: float(t[a] == k))
                        assert want == pytest.approx((plo[a, k], phi[a, k]), abs=1e-7), (joint, f, support, a, k)
                checked += 1
    assert checked >= 60 and refused >= 5


# --- sharpness: an explicit confounded model attains each bound -----------------------------------


def _extreme_law(lo: np.ndarray, hi: np.ndarray, g: np.ndarray, *, maximize: bool) -> np.ndarray:
    """The law ``mu`` with ``lo <= mu <= hi``, ``sum mu = 1`` that maximises (minimises) ``mu . g``: fill from ``lo``."""
    mu, slack = lo.copy(), 1.0 - lo.sum()
    for y in np.argsort(-g if maximize else g, kind="stable"):
        add = min(hi[y] - lo[y], max(slack, 0.0))
        mu[y] += add
        slack -= add
    return mu


def _witness(joint: np.ndarray, mask: np.ndarray, f: float, laws: list[np.ndarray]):
    """A demonstrator model with context = type that obeys the floor, reproduces ``joint`` and has ``P(Y_b = .) = laws[b]``.

    The type ``t = (y_1, ..., y_A)`` has law ``w``; the demonstrator plays ``b`` with probability ``pi(b | t) >= f``.
    Built as a mixture: with weight ``f`` per action a type drawn from the laws' product, plus, for each ``b``, a
    product measure of mass ``p_b - f`` whose ``b``-th coordinate carries what ``b``'s records show beyond that
    (``P(b, .) - f mu_b``) and whose other coordinates ``c`` carry the rest of ``mu_c`` (``c mu_c - P(c, .)``, c the ceiling).

    Returns:
        ``(w, pi)``: shape (Y,) * A, and shape (A,) + (Y,) * A.
    """
    A, Y = joint.shape
    p = joint.sum(1)
    ceil = 1.0 - (A - 1) * f
    q = np.zeros((A,) + (Y,) * A)
    for b in range(A):
        if p[b] - f <= 1e-15:
            continue
        factors = []
        for c in range(A):
            part = joint[c] - f * laws[c] if c == b else ceil * laws[c] - joint[c]
            factors.append(np.clip(part, 0.0, None) / max(part.sum(), 1e-300))
        prod = factors[0]
        for fac in factors[1:]:
            prod = np.multiply.outer(prod, fac)
        q[b] = (p[b] - f) * prod
    w = q.sum(0) / (1.0 - A * f)
    q += f * w[None]
    pi = np.divide(q, w[None], out=np.full_like(q, 1.0 / A), where=w[None] > 0)
    return w, pi


def _coordinate(x: np.ndarray, b: int) -> np.ndarray:
    """Sum of an array over the type (Y,) * A, by the b-th coordinate: shape (Y,)."""
    return x.sum(axis=tuple(i for i in range(x.ndim) if i != b))


@pytest.mark.parametrize("seed", range(4))
def test_every_reward_and_transition_bound_is_attained_by_a_confounded_model_that_fits_the_data(seed):
    """Sharpness by construction: for each bound, a model (context = type) that obeys the floor, reproduces the
    observed joint, keeps every outcome under do(b) in the support, and whose E[r | do(a)] (P(s' = k | do(a))) is the bound."""
    rng = np.random.default_rng([seed, 78])
    built = 0
    for _ in range(12):
        joint, values = _random_joint(rng)
        A, Y = joint.shape
        for f in _floors(joint)[:3]:
            if A * f >= 1.0 - 1e-12:
                continue  # f = 1 / A: the uniform demonstrator; everything is point-identified (tests/test_bounds_floor.py)
            for support in (None, "observed"):
                mask = resolve_support(joint, support)
                lo, hi = reward_bounds(joint, values, support=support, behaviour_floor=f)
                plo, phi = transition_bounds(joint, support=support, behaviour_floor=f)
                ceil = 1.0 - (A - 1) * f
                box_lo = np.where(mask, joint / ceil, 0.0)
                box_hi = np.where(mask, np.minimum(joint / f, 1.0) if f > 0 else 1.0, 0.0)
                # Any member law for the other actions: the conditional P(. | b) (or uniform on the support if b is unplayed).
                base = [joint[b] / joint[b].sum() if joint[b].sum() > 0 else mask[b] / mask[b].sum() for b in range(A)]
                targets = [(a, values, True, hi[a]) for a in range(A)] + [(a, values, False, lo[a]) for a in range(A)]
                targets += [(a, np.eye(Y)[k], m, (phi if m else plo)[a, k]) for a in range(A) for k in range(Y) for m in (True, False)
                            if mask[a, k]]
                for a, g, maximize, bound in targets:
                    laws = list(base)
                    laws[a] = _extreme_law(box_lo[a], box_hi[a], np.where(mask[a], g, 0.0), maximize=maximize)
                    w, pi = _witness(joint, mask, f, laws)
                    assert w.min() >= -1e-12 and w.sum() == pytest.approx(1.0, abs=1e-9)
                    assert pi[:, w > 1e-12].min() >= f - 1e-9  # the floor, under every context that occurs
                    for b in range(A):
                        np.testing.assert_allclose(_coordinate(w * pi[b], b), joint[b], atol=1e-9)  # the observed joint
                        assert _coordinate(w, b)[~mask[b]].sum() <= 1e-12  # do(b) stays in the support
                    do_a = _coordinate(w, a)
                    assert do_a @ g == pytest.approx(bound, abs=1e-9), (joint, f, support, a, g, maximize)
                    built += 1
    assert built >= 300


# --- edges ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [-1, 2.5, np.nan, np.array([10, -3])])
def test_a_record_count_that_is_not_a_count_is_refused_with_what_to_pass(n):
    """A negative count used to give the vacuous bounds silently (as if no record), a fractional one bounds at a
    count no data have; both are refused, by the one-state and the batched functions alike."""
    from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all

    joint = np.array([[0.5, 0.0], [0.25, 0.25]])
    values = np.array([0.0, 1.0])
    message = r"sample count n must be a whole number of records, at least 0, got .*pass the number of records behind the joint"
    if np.ndim(n) == 0:
        with pytest.raises(ValueError, match=message):
            reward_bounds(joint, values, n=n, delta=0.1)
        with pytest.raises(ValueError, match=message):
            transition_bounds(joint, n=n, delta=0.1, behaviour_floor=0.1)
    with pytest.raises(ValueError, match=message):
        reward_bounds_all(np.stack([joint, joint]), values, n=n, delta=0.1)
    with pytest.raises(ValueError, match=message):
        transition_bounds_all(np.stack([joint, joint]), n=n, delta=0.1)


def test_bounds_widen_as_delta_shrinks_down_to_the_supports_range_and_stay_valid_at_the_ends():
    """Nested in delta (a smaller delta never gives a narrower bound), with and without a floor, from delta = 1 - 1e-12
    down to 1e-40, where they nearly reach the support's range (rewards) and [0, 1] (transitions). Below about 1e-100
    scipy's beta quantile gives up on some counts (a warning; its answer is then off by ~1e-21), so the test stops here."""
    rng = np.random.default_rng(5)
    n = 40
    counts = rng.multinomial(n, np.full(6, 1 / 6)).reshape(3, 2)
    joint = counts / n
    values = np.array([-1.0, 4.0])
    f = min(0.1, float(joint.sum(1).min()))
    deltas = [1 - 1e-12, 0.5, 0.1, 1e-3, 1e-12, 1e-40]
    for floor in (0.0, f):
        prev = None
        for d in deltas:
            lo, hi = reward_bounds(joint, values, n=n, delta=d, behaviour_floor=floor)
            plo, phi = transition_bounds(joint, n=n, delta=d, behaviour_floor=floor)
            now = (lo, hi, plo, phi)
            assert all(np.isfinite(x).all() for x in now)
            assert np.all(-1.0 <= lo) and np.all(lo <= hi) and np.all(hi <= 4.0)
            assert np.all(0.0 <= plo) and np.all(plo <= phi) and np.all(phi <= 1.0)
            if prev is not None:
                assert np.all(lo <= prev[0] + 1e-12) and np.all(hi >= prev[1] - 1e-12), (floor, d)
                assert np.all(plo <= prev[2] + 1e-12) and np.all(phi >= prev[3] - 1e-12), (floor, d)
            prev = now
        if floor == 0.0:
            # Chernoff's bound comes within 1e-4 of the range (measured: 1.4e-5), not onto it: at a seen outcome the
            # KL budget is finite, whereas Hoeffding's radius passed the range and was clipped to it.
            np.testing.assert_allclose(prev[0], -1.0, atol=1e-4)
            np.testing.assert_allclose(prev[1], 4.0, atol=1e-4)
            assert np.all(prev[2] < 0.01) and np.all(prev[3] > 0.99)


def test_one_reward_value_one_action_and_one_record_are_point_or_vacuous_as_they_should_be():
    """One reward value: E[r | do(a)] is that value whatever the data, floor or delta. One action at f = 1: nothing
    is confounded, the bounds are the conditional. One record: finite-sample bounds near the support's range."""
    joint = np.array([[0.3], [0.7]])
    for kw in ({}, {"behaviour_floor": 0.3}, {"n": 10, "delta": 0.1}, {"n": 10, "delta": 0.1, "behaviour_floor": 0.3}):
        lo, hi = reward_bounds(joint, np.array([2.5]), **kw)
        np.testing.assert_array_equal(lo, [2.5, 2.5])
        np.testing.assert_array_equal(hi, [2.5, 2.5])
        plo, phi = transition_bounds(joint, **kw)
        np.testing.assert_array_equal(plo, np.ones((2, 1)))
        np.testing.assert_array_equal(phi, np.ones((2, 1)))
    one = np.array([[0.2, 0.8]])
    for f in (0.0, 1.0):
        lo, hi = reward_bounds(one, np.array([0.0, 1.0]), behaviour_floor=f)
        assert lo[0] == pytest.approx(0.8) and hi[0] == pytest.approx(0.8)
        plo, phi = transition_bounds(one, behaviour_floor=f)
        np.testing.assert_allclose(plo, one)
        np.testing.assert_allclose(phi, one)
    lo, hi = reward_bounds(np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([0.0, 1.0]), n=1, delta=0.05)
    np.testing.assert_allclose(lo, [0.0, 0.0])
    # Action 0 paid 0 once. Its upper endpoint's variable (1 - r) 1{A = 0} was 1 in the one draw, which a mean below
    # the level 0.05 / 4 makes less likely than that level: Chernoff's bound, kl(1 || q) = log(1 / q), gives exactly
    # 1 - 0.0125. Action 1, never seen, keeps the support's range.
    np.testing.assert_allclose(hi, [1.0 - 0.05 / 4, 1.0])
    _, hi_h = reward_bounds(np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([0.0, 1.0]), n=1, delta=0.05, concentration="hoeffding")
    np.testing.assert_allclose(hi_h, [1.0, 1.0])  # Hoeffding's radius passes the range: vacuous


# --- finite samples: the floor's confidence box is split over the states too -----------------------


@pytest.mark.parametrize("delta", [0.0, -0.1, 1.0, 2.4])
def test_model_intervals_refuses_a_delta_outside_zero_one_for_dense_and_listed_joints(delta):
    """A delta of 2.4 used to pass (each state's share, 2.4 / (2 S), is below 1) and gave bounds 'with probability
    at least -1.4'; a delta of 0 or less was refused with the per-state share in the message, not the user's delta."""
    rng = np.random.default_rng(3)
    s, a, s2 = rng.integers(0, 3, 60), rng.integers(0, 2, 60), rng.integers(0, 3, 60)
    r = rng.choice([0.0, 1.0], 60)
    for sparse in (False, True):
        data = empirical_joints(s, a, s2, r, n_states=3, n_actions=2, reward_values=np.array([0.0, 1.0]), sparse=sparse)
        with pytest.raises(ValueError, match=rf"^delta must lie in \(0, 1\) .*got {delta}$"):
            model_intervals(data, delta=delta)


def test_a_support_mask_the_data_contradict_or_that_allows_nothing_says_what_to_do():
    from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all

    joint = np.array([[0.5, 0.0], [0.0, 0.5]])
    excludes = r"outcome 1 has observed mass 0.5 under action index 1 but the support excludes it; .*allow it in the mask \(or use support='observed'\)"
    with pytest.raises(ValueError, match=excludes):
        transition_bounds(joint, support=np.array([True, False]))
    with pytest.raises(ValueError, match=excludes):
        reward_bounds_all(joint[None], np.array([0.0, 1.0]), support=np.array([True, False]))
    nothing = r"allows no outcome .*every action needs at least one allowed outcome"
    with pytest.raises(ValueError, match=nothing):
        reward_bounds(joint, np.array([0.0, 1.0]), support=np.array([[True, False], [False, False]]))
    with pytest.raises(ValueError, match=nothing):
        transition_bounds_all(joint[None], support=np.array([[True, False], [False, False]]))


@pytest.mark.parametrize("f", [0.0, 0.05])
def test_the_coupled_backup_is_the_type_lp_over_joint_outcomes(f):
    """couple_outcomes: at each state, the coupled backup ``max / min E[r + gamma V(s') | do(a)]`` over the box of
    :func:`outcome_box` equals the response-type LP here with the outcome Y = (s', r) over the pairs (s', r) seen
    together, for random V; and it is never looser than the separate bounds' backup."""
    from causalnav.bounds.value import as_successor_intervals, extreme_expectation

    rng = np.random.default_rng(31)
    checked = 0
    for _ in range(6):
        model = random_contextual_mdp(rng, S=3, A=2, U=2, R=2, max_succ=2)
        data = exact_joints(model, random_confounding_policy(rng, 2, 3, 2, floor=0.05), outcomes=True)
        S, A, R = data.reward_joint.shape
        terminal = np.zeros(S, dtype=bool)
        iv = model_intervals(data, behaviour_floor=f)
        mask = outcome_support(data.outcome_joint, iv.p_hi > 0, support="observed")
        m_lo, m_hi = outcome_box(data.outcome_joint, mask, behaviour_floor=f, terminal=terminal)
        outcomes = as_successor_intervals(m_lo, m_hi)
        kernel = as_successor_intervals(iv.p_lo, iv.p_hi)
        V = rng.normal(size=S) * 5
        value = (data.reward_values[None, :] + 0.9 * V[:, None]).ravel()  # y = s' * R + j
        hi = extreme_expectation(value, outcomes, maximize=True)
        lo = extreme_expectation(value, outcomes, maximize=False)
        apart_hi = iv.r_hi + 0.9 * extreme_expectation(V, kernel, maximize=True)
        apart_lo = iv.r_lo + 0.9 * extreme_expectation(V, kernel, maximize=False)
        for s in range(S):
            joint = data.outcome_joint[s].reshape(A, S * R)
            for a in range(A):
                # Exact data from a demonstrator that plays everything: the support under do(a) is what was seen at (s, a).
                want = _type_lp(joint, joint > 1e-12, f, lambda t: value[t[a]])
                assert want == pytest.approx((lo[s, a], hi[s, a]), abs=1e-7)
                checked += 1
        assert np.all(hi <= apart_hi + 1e-9) and np.all(lo >= apart_lo - 1e-9)
    assert checked == 36


def test_interval_value_iteration_refuses_intervals_that_are_not_rewards_or_probabilities():
    """A NaN or infinite reward end used to come out as NaN values, and transition ends outside [0, 1] were taken
    as they were; each is now named with its state and action."""
    r = np.zeros((2, 1))
    p = np.zeros((2, 1, 2))
    p[:, 0, 1] = 1.0
    for bad in (np.nan, np.inf):
        r_bad = r.copy()
        r_bad[1, 0] = bad
        with pytest.raises(ValueError, match=r"reward interval at state 1, action index 0 is not finite.*alphabet's range"):
            interval_value_iteration(r, r_bad, p, p, 0.9)
    lo = p.copy()
    lo[0, 0, 0], lo[0, 0, 1] = -0.5, 1.0
    hi = p.copy()
    hi[0, 0, 0] = 0.5
    with pytest.raises(ValueError, match=r"state 0, action index 0 must be probabilities, 0 <= lo <= hi <= 1; successor 0 has \[-0.5, 0.5\]"):
        interval_value_iteration(r, r, lo, hi, 0.9)
    with pytest.raises(ValueError, match=r"state 0, action index 0 must be probabilities.*successor 1 has \[1, 3\]"):
        interval_value_iteration(r, r, p, p * 3, 0.9)
