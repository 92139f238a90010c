"""The fast paths of the bounds equal the reference ones: batched closed forms, and every interval value iteration method."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import random_confounding_policy, random_contextual_mdp
from hypothesis import example, given, settings
from hypothesis import strategies as st

from causalnav.bounds import (
    interval_value_iteration,
    model_intervals,
    reward_bounds,
    transition_bounds,
)
from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all
from causalnav.bounds.solvers import (
    FlatKernel,
    VertexMatrix,
    colour_classes,
    vertex_rows,
)
from causalnav.bounds.value import (
    SuccessorIntervals,
    as_successor_intervals,
    extreme_expectation,
)
from causalnav.tabular.model import value_iteration
from causalnav.tabular.observational import empirical_joints, exact_joints

METHODS = ("policy_iteration", "cached_vertex", "gauss_seidel")


def random_interval_mdp(rng: np.random.Generator, S: int, A: int, K: int, *, ties: bool = False):
    """Random feasible successor intervals on padded lists (some rows pinned, some wide, some padding),
    with rewards that may tie (integer-valued) so that successor orders tie too."""
    succ = np.stack([np.stack([rng.choice(S, size=K, replace=False) for _ in range(A)]) for _ in range(S)])
    lo = np.zeros((S, A, K))
    hi = np.zeros((S, A, K))
    for s in range(S):
        for a in range(A):
            k = int(rng.integers(1, K + 1))
            kind = rng.integers(3)
            centre = rng.dirichlet(np.ones(k))
            if kind == 0:  # pinned: lo = hi
                lo[s, a, :k] = hi[s, a, :k] = centre
            elif kind == 1:  # a box around a distribution
                lo[s, a, :k] = np.clip(centre - rng.random(k) * 0.4, 0, 1)
                hi[s, a, :k] = np.clip(centre + rng.random(k) * 0.4, 0, 1)
            else:  # vacuous on the listed successors
                hi[s, a, :k] = 1.0
    if ties:
        r_lo = rng.integers(-2, 3, (S, A)).astype(float)
        r_hi = r_lo + rng.integers(0, 2, (S, A))
    else:
        r_lo = rng.uniform(-1, 1, (S, A))
        r_hi = r_lo + rng.uniform(0, 1, (S, A))
    return r_lo, r_hi, SuccessorIntervals(succ, lo, hi)


def _assert_same(a, b, tol=1e-8):
    for name in ("V_lo", "V_hi", "Q_lo", "Q_hi"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=tol, rtol=0, err_msg=name)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), S=st.integers(1, 30), A=st.integers(1, 4), K=st.integers(1, 5),
       gamma=st.sampled_from([0.5, 0.9, 0.95, 0.99]), ties=st.booleans())
def test_every_method_equals_plain_value_iteration(seed, S, A, K, gamma, ties):
    rng = np.random.default_rng(seed)
    K = min(K, S)
    r_lo, r_hi, kernel = random_interval_mdp(rng, S, A, K, ties=ties)
    ref = interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma, method="value_iteration")
    for method in METHODS:
        _assert_same(interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma, method=method), ref)
    _assert_same(interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma, solver="iterative"), ref)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("method", METHODS + ("value_iteration",))
def test_every_method_matches_brute_force_over_vertex_models(seed, method):
    """V_hi (V_lo) is the largest (smallest) V* over the finitely many vertex models of the interval set."""
    rng = np.random.default_rng(seed)
    S, A, K = 3, 2, 3
    r_lo, r_hi, kernel = random_interval_mdp(rng, S, A, K)
    vb = interval_value_iteration(r_lo, r_hi, kernel, kernel, 0.8, method=method)
    dense_lo = np.zeros((S, A, S))
    dense_hi = np.zeros((S, A, S))
    for s, a in itertools.product(range(S), range(A)):
        np.add.at(dense_lo[s, a], kernel.succ[s, a], kernel.lo[s, a])
        np.add.at(dense_hi[s, a], kernel.succ[s, a], kernel.hi[s, a])

    def vertices(lo, hi):
        idx = np.flatnonzero(hi > 0)
        out = []
        for perm in itertools.permutations(idx):
            p, slack = lo.copy(), 1 - lo.sum()
            for i in perm:
                add = min(hi[i] - lo[i], slack)
                p[i] += add
                slack -= add
            out.append(p)
        return out

    pairs = list(itertools.product(range(S), range(A)))
    best_hi, best_lo = np.full(S, -np.inf), np.full(S, np.inf)
    for choice in itertools.product(*[vertices(dense_lo[s, a], dense_hi[s, a]) for s, a in pairs]):
        P = np.zeros((S, A, S))
        for (s, a), p in zip(pairs, choice):
            P[s, a] = p
        best_hi = np.maximum(best_hi, value_iteration(P, r_hi, 0.8).V)
        best_lo = np.minimum(best_lo, value_iteration(P, r_lo, 0.8).V)
    np.testing.assert_allclose(vb.V_hi, best_hi, atol=1e-8)
    np.testing.assert_allclose(vb.V_lo, best_lo, atol=1e-8)


def test_dense_sparse_and_listed_kernels_give_one_answer(rng):
    S, A, K = 12, 3, 4
    r_lo, r_hi, kernel = random_interval_mdp(rng, S, A, K)
    dense_lo = np.zeros((S, A, S))
    dense_hi = np.zeros((S, A, S))
    for s, a in itertools.product(range(S), range(A)):
        dense_lo[s, a, kernel.succ[s, a]] = kernel.lo[s, a]
        dense_hi[s, a, kernel.succ[s, a]] = kernel.hi[s, a]
    ref = interval_value_iteration(r_lo, r_hi, kernel, kernel, 0.9, method="value_iteration")
    for method in METHODS:
        _assert_same(interval_value_iteration(r_lo, r_hi, dense_lo, dense_hi, 0.9, method=method), ref)
        _assert_same(interval_value_iteration(r_lo, r_hi, sp.csr_matrix(dense_lo.reshape(S * A, S)),
                                              sp.csr_matrix(dense_hi.reshape(S * A, S)), 0.9, method=method), ref)


def test_vertex_rows_and_the_vertex_matrix_equal_the_sorted_greedy_step(rng):
    """The pairwise vertex (no sort) and the cached sparse model give the sorted greedy step's expectation,
    also with ties and with a successor listed twice in a row."""
    S, A, K = 9, 3, 4
    _, _, kernel = random_interval_mdp(rng, S, A, K)
    succ = kernel.succ.copy()
    succ[0, 0, 1] = succ[0, 0, 0]  # listed twice: the two slots' masses add up
    kernel = SuccessorIntervals(succ, kernel.lo, kernel.hi)
    flat = FlatKernel.from_intervals(kernel)
    for V in (rng.normal(size=S), np.round(rng.normal(size=S))):  # the second has ties
        for maximize in (True, False):
            w = vertex_rows(V, flat, np.arange(S * A), maximize=maximize)
            np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-12)
            assert (w >= flat.lo - 1e-12).all() and (w <= flat.lo + flat.room + 1e-12).all()
            ref = extreme_expectation(V, kernel, maximize=maximize).ravel()
            np.testing.assert_allclose((w * V[flat.succ]).sum(1), ref, atol=1e-12)
            op = VertexMatrix(flat, maximize=maximize)
            op.refresh(V)
            np.testing.assert_allclose(op.P @ V, ref, atol=1e-12)


def test_colour_classes_partition_the_states_and_are_independent(rng):
    _, _, kernel = random_interval_mdp(rng, 40, 2, 3)
    flat = FlatKernel.from_intervals(kernel)
    classes = colour_classes(flat)
    assert sorted(np.concatenate(classes).tolist()) == list(range(40))
    colour = np.empty(40, dtype=int)
    for c, members in enumerate(classes):
        colour[members] = c
    for s in range(40):
        listed = set(kernel.succ[s][(kernel.hi[s] > 0)].tolist()) - {s}
        assert all(colour[t] != colour[s] for t in listed)


def _random_joints(rng, S, A, Y, *, zeros=True):
    joint = rng.dirichlet(np.ones(A * Y), size=S).reshape(S, A, Y)
    if zeros:
        joint *= rng.random((S, A, Y)) > 0.4
        joint[joint.sum((1, 2)) == 0, 0, 0] = 1.0
        joint /= joint.sum((1, 2), keepdims=True)
    return joint


def _counted(rng: np.random.Generator, joint: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The plug-in joints of ``n[s]`` records drawn from each ``joint[s]``: finite-sample bounds need ``joint * n`` to be
    counts (a state without records keeps its joint, which zero records cannot contradict)."""
    out = joint.copy()
    for s in np.flatnonzero(n):
        out[s] = rng.multinomial(int(n[s]), joint[s].ravel() / joint[s].sum()).reshape(joint.shape[1:]) / n[s]
    return out


def _masked_joints(rng: np.random.Generator, S: int, A: int, K: int, *, drop: float) -> tuple[np.ndarray, np.ndarray]:
    """Random joints (S, A, K) on a random outcome mask (S, K) that drops each slot but slot 0 with probability ``drop``."""
    mask = rng.random((S, K)) > drop
    mask[:, 0] = True
    joint = _random_joints(rng, S, A, K) * mask[:, None, :]
    # Masking can empty a state whose mass sat only on dropped slots; slot 0 is always kept.
    joint[joint.sum((1, 2)) == 0, 0, 0] = 1.0
    joint /= joint.sum((1, 2), keepdims=True)
    return joint, mask


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), S=st.integers(1, 8), A=st.integers(1, 4), Y=st.integers(1, 5),
       support=st.sampled_from([None, "observed", "mask"]), finite=st.booleans())
def test_batched_closed_forms_equal_the_per_state_ones(seed, S, A, Y, support, finite):
    rng = np.random.default_rng(seed)
    joint = _random_joints(rng, S, A, Y)
    values = np.sort(rng.choice(np.arange(-5, 11), size=Y, replace=False)).astype(float)
    if support == "mask":
        sup = (joint > 0) | (rng.random((A, Y)) > 0.5)[None]
        sup[~sup.any(2)] = True
        per_state = [sup[s] for s in range(S)]
    else:
        sup, per_state = support, [support] * S
    n = rng.integers(0, 50, S) if finite else None
    if finite:
        joint = _counted(rng, joint, n)
        if support == "mask":
            sup = sup | (joint > 0)
            per_state = [sup[s] for s in range(S)]
    delta = 0.1 if finite else None
    r_lo, r_hi = reward_bounds_all(joint, values, support=sup, n=n, delta=delta)
    p_lo, p_hi = transition_bounds_all(joint, support=sup, n=n, delta=delta)
    for s in range(S):
        ns = int(n[s]) if finite else None
        lo, hi = reward_bounds(joint[s], values, support=per_state[s], n=ns, delta=delta)
        np.testing.assert_allclose(r_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(r_hi[s], hi, atol=1e-12)
        lo, hi = transition_bounds(joint[s], support=per_state[s], n=ns, delta=delta)
        np.testing.assert_allclose(p_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(p_hi[s], hi, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from([None, "observed"]), finite=st.booleans())
@example(seed=604585, support=None, finite=False)  # a state emptied by the padding mask (found by hypothesis)
def test_padded_transition_bounds_equal_the_bounds_on_each_states_own_outcomes(seed, support, finite):
    """With ``valid`` masking padding slots, a state's bounds are those of its own outcome alphabet."""
    rng = np.random.default_rng(seed)
    S, A, K = 6, 3, 5
    joint, valid = _masked_joints(rng, S, A, K, drop=0.3)
    n = rng.integers(0, 40, S) if finite else None
    if finite:
        joint = _counted(rng, joint, n)
    delta = 0.05 if finite else None
    p_lo, p_hi = transition_bounds_all(joint, valid=valid, support=support, n=n, delta=delta)
    assert (p_lo[~np.broadcast_to(valid[:, None, :], p_lo.shape)] == 0).all()
    assert (p_hi[~np.broadcast_to(valid[:, None, :], p_hi.shape)] == 0).all()
    for s in range(S):
        own = valid[s]
        lo, hi = transition_bounds(joint[s][:, own], support=support, n=int(n[s]) if finite else None, delta=delta)
        np.testing.assert_allclose(p_lo[s][:, own], lo, atol=1e-12)
        np.testing.assert_allclose(p_hi[s][:, own], hi, atol=1e-12)


def test_batched_bounds_name_the_bad_state():
    joint = np.zeros((3, 2, 2))
    joint[:, 0, 0] = 1.0
    joint[1, 0, 0] = 0.5
    with pytest.raises(ValueError, match="at state 1 must sum to one"):
        transition_bounds_all(joint)
    with pytest.raises(ValueError, match="padding slot"):
        transition_bounds_all(np.eye(2)[None, :1, :].repeat(2, 0), valid=np.array([[True, True], [False, True]]))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from(["observed", "global"]), sampled=st.booleans())
def test_model_intervals_closed_form_equals_the_per_state_loop(seed, support, sampled):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=6, A=3, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 6, 3)
    if sampled:
        N = 80
        s = rng.integers(0, 5, N)  # state 5 stays unvisited
        a = rng.integers(0, 3, N)
        s2 = rng.integers(0, 6, N)
        r = rng.choice(model.reward_values, N)
        data = empirical_joints(s, a, s2, r, n_states=6, n_actions=3, reward_values=model.reward_values)
        delta = 0.1
    else:
        data, delta = exact_joints(model, pi), None
    iv = model_intervals(data, support=support, delta=delta)
    sup = None if support == "global" else "observed"
    per_state_delta = delta / (2 * 6) if delta is not None else None
    for st_ in range(6):
        if data.counts is not None and data.counts[st_] == 0:
            assert (iv.p_hi[st_] == 1).all() and (iv.p_lo[st_] == 0).all()
            continue
        n = int(data.counts[st_]) if data.counts is not None else None
        lo, hi = reward_bounds(data.reward_joint[st_], data.reward_values, support=sup, n=n, delta=per_state_delta)
        np.testing.assert_allclose(iv.r_lo[st_], lo, atol=1e-12)
        np.testing.assert_allclose(iv.r_hi[st_], hi, atol=1e-12)
        lo, hi = transition_bounds(data.transition_joint[st_], support=sup, n=n, delta=per_state_delta)
        np.testing.assert_allclose(iv.p_lo[st_], lo, atol=1e-12)
        np.testing.assert_allclose(iv.p_hi[st_], hi, atol=1e-12)


def test_unknown_method_is_named():
    kernel = as_successor_intervals(np.ones((1, 1, 1)), np.ones((1, 1, 1)))
    with pytest.raises(ValueError, match="method must be"):
        interval_value_iteration(np.zeros((1, 1)), np.zeros((1, 1)), kernel, kernel, 0.9, method="magic")


def test_batched_bounds_name_the_bad_state_and_the_offence():
    joint = np.zeros((3, 2, 2))
    joint[:, 0, 0] = 1.0
    bad = joint.copy()
    bad[1, 0, 0], bad[1, 1, 1] = 1.2, -0.2
    with pytest.raises(ValueError, match=r"^reward joint at state 1 must be finite and non-negative"):
        reward_bounds_all(bad, np.array([0.0, 1.0]))
    bad = joint.copy()
    bad[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match=r"^transition joint at state 2 must be finite and non-negative"):
        transition_bounds_all(bad)
    # State 0 also has a padding slot, but only state 1 puts mass on one.
    with pytest.raises(ValueError, match=r"^transition joint at state 1 puts mass on a padding slot"):
        transition_bounds_all(np.array([[[0.0, 1.0]], [[1.0, 0.0]]]), valid=np.array([[False, True], [False, True]]))
    with pytest.raises(ValueError, match=r"^reward joint at state 0: outcome 1 has observed mass 0.5 under action index 1 but the support excludes it"):
        reward_bounds_all(np.array([[[0.5, 0.0], [0.0, 0.5]]]), np.array([0.0, 1.0]), support=np.array([True, False]))
    with pytest.raises(ValueError, match=r"^transition joint at state 0: outcome 1 has observed mass 0.5"):
        transition_bounds_all(np.array([[[0.5, 0.0], [0.0, 0.5]]]), support=np.array([True, False]))
    with pytest.raises(ValueError, match=r"^support must be None, 'observed' or a boolean mask, got 'seen'"):
        transition_bounds_all(joint, support="seen")
    with pytest.raises(ValueError, match=r"^values must have shape \(2,\), got \(3,\)"):
        reward_bounds_all(joint, np.zeros(3))
    with pytest.raises(ValueError, match=r"^delta must lie in \(0, 1\), got 1.5"):
        transition_bounds_all(joint, n=10, delta=1.5)


def test_batched_bounds_take_a_per_state_support_mask():
    """A support of shape (S, K) (S different from A) is each state's own mask, for every action."""
    rng = np.random.default_rng(3)
    S, A, K = 4, 2, 4
    joint, sup = _masked_joints(rng, S, A, K, drop=0.4)
    p_lo, p_hi = transition_bounds_all(joint, support=sup)
    for s in range(S):
        lo, hi = transition_bounds(joint[s], support=sup[s])
        np.testing.assert_allclose(p_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(p_hi[s], hi, atol=1e-12)


def test_batched_transition_bounds_on_a_long_outcome_list_equal_the_per_state_ones():
    """257 allowed outcomes (more than a small integer type counts): no action has a single outcome."""
    rng = np.random.default_rng(2)
    S, A, K = 2, 2, 257
    joint = _random_joints(rng, S, A, K, zeros=False)
    p_lo, p_hi = transition_bounds_all(joint)
    for s in range(S):
        lo, hi = transition_bounds(joint[s])
        np.testing.assert_allclose(p_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(p_hi[s], hi, atol=1e-12)


def _floor_joints(rng: np.random.Generator, S: int, A: int, Y: int, f: float) -> np.ndarray:
    """Random joints (S, A, Y) whose action frequencies all obey the floor ``f``, with some outcomes never seen."""
    p_a = f + (1.0 - A * f) * rng.dirichlet(np.ones(A), size=S)
    cond = _random_joints(rng, S * A, 1, Y).reshape(S, A, Y)
    return p_a[:, :, None] * cond


def _counted_floor_joints(rng: np.random.Generator, n: np.ndarray, A: int, Y: int, f: float) -> np.ndarray:
    """Plug-in joints (S, A, Y) of ``n[s]`` records each (a multiple of ``A``), every action's count at least ``f n[s]``."""
    out = _floor_joints(rng, len(n), A, Y, f)  # what a state without records keeps
    for s in np.flatnonzero(n):
        base = int(np.ceil(f * n[s] - 1e-9))
        per_action = base + rng.multinomial(int(n[s]) - A * base, rng.dirichlet(np.ones(A)))
        cond = _random_joints(rng, A, 1, Y).reshape(A, Y)
        out[s] = np.stack([rng.multinomial(k, cond[a]) for a, k in enumerate(per_action)]) / n[s]
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), S=st.integers(1, 8), A=st.integers(2, 4), Y=st.integers(1, 5),
       share=st.sampled_from([0.2, 0.6, 1.0]), support=st.sampled_from(["observed", "mask"]), finite=st.booleans())
def test_the_batched_floor_bounds_equal_the_per_state_ones(seed, S, A, Y, share, support, finite):
    from causalnav.bounds.batched import _resolve_supports, floor_bounds_all

    rng = np.random.default_rng(seed)
    f = share / A
    n = A * rng.integers(0, 200 // A + 1, S) if finite else None
    if finite:
        rj, tj = _counted_floor_joints(rng, n, A, Y, f), _counted_floor_joints(rng, n, A, Y + 1, f)
    else:
        rj, tj = _floor_joints(rng, S, A, Y, f), _floor_joints(rng, S, A, Y + 1, f)
    values = np.sort(rng.choice(np.arange(-5, 11), size=Y, replace=False)).astype(float)
    if support == "mask":
        r_sup = (rj > 0) | (rng.random((S, A, Y)) > 0.5)
        t_sup = (tj > 0) | (rng.random((S, A, Y + 1)) > 0.5)
    else:
        r_sup, t_sup = _resolve_supports(rj, "observed", None), _resolve_supports(tj, "observed", None)
    delta = 0.1 if finite else None
    r_lo, r_hi, p_lo, p_hi = floor_bounds_all(rj, values, r_sup, tj, t_sup, f, n=n, delta=delta)
    for s in range(S):
        ns = int(n[s]) if finite else None
        lo, hi = reward_bounds(rj[s], values, support=r_sup[s], n=ns, delta=delta, behaviour_floor=f)
        np.testing.assert_allclose(r_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(r_hi[s], hi, atol=1e-12)
        lo, hi = transition_bounds(tj[s], support=t_sup[s], n=ns, delta=delta, behaviour_floor=f)
        np.testing.assert_allclose(p_lo[s], lo, atol=1e-12)
        np.testing.assert_allclose(p_hi[s], hi, atol=1e-12)


def test_the_batched_floor_names_the_first_contradicting_state_as_the_per_state_loop_does():
    from causalnav.bounds import InfeasibleFloorError
    from causalnav.bounds.batched import _resolve_supports, floor_bounds_all

    rng = np.random.default_rng(4)
    rj, tj = _floor_joints(rng, 5, 4, 3, 0.1), _floor_joints(rng, 5, 4, 4, 0.1)
    tj[3] = 0.0
    tj[3, 0, 0] = 1.0  # at the fourth state the demonstrator only ever took action 0
    values = np.array([-1.0, 0.0, 1.0])
    with pytest.raises(InfeasibleFloorError) as batched:
        floor_bounds_all(rj, values, _resolve_supports(rj, "observed", None), tj, _resolve_supports(tj, "observed", None), 0.1,
                         states=np.array([10, 11, 12, 13, 14]))
    with pytest.raises(InfeasibleFloorError) as single:
        transition_bounds(tj[3], support="observed", behaviour_floor=0.1)
    assert batched.value.state == 13 and batched.value.action == single.value.action == 1
    assert str(batched.value) == f"state 13, {single.value}"


@pytest.mark.parametrize("contradicted", ["reward", "transition"])
def test_a_floor_contradicted_only_by_a_too_frequent_action_is_named_by_both_paths(contradicted):
    """Finite-sample data whose every action's upper frequency clears the floor, but whose most
    frequent action's lower frequency exceeds ``1 - (A - 1) f``: the floor is contradicted from
    above only. Batched and per-state paths must both refuse, with the same words and numbers."""
    from causalnav.bounds import InfeasibleFloorError
    from causalnav.bounds.batched import floor_bounds_all
    from causalnav.bounds.floor import joint_box

    n, delta, f = 1000, 0.1, 0.08
    values = np.array([-1.0, 0.0, 1.0])
    # Action 0 always lands on one outcome; action 1 is spread thin, so its upper confidence bound
    # sums over many cells and stays above f while action 0's lower bound passes 1 - f.
    concentrated_t = np.array([[950, 0, 0, 0, 0], [0, 13, 13, 12, 12]]) / n
    spread_t = np.array([[475, 475, 0, 0, 0], [0, 13, 13, 12, 12]]) / n
    concentrated_r = np.array([[950, 0, 0], [17, 17, 16]]) / n
    spread_r = np.array([[475, 475, 0], [17, 17, 16]]) / n
    rj, tj = (concentrated_r, spread_t) if contradicted == "reward" else (spread_r, concentrated_t)
    # Declared supports wider than the data and narrower than everything, so that which one is
    # used shows in the confidence levels, and so in the message's numbers.
    r_mask, t_mask = rj > 0, tj > 0
    r_mask[0, 2] = t_mask[0, 1] = True
    bad_joint, bad_mask = (rj, r_mask) if contradicted == "reward" else (tj, t_mask)
    lo_box, hi_box = joint_box(bad_joint, bad_mask, n=n, delta=delta)
    assert (hi_box.sum(axis=1) >= f).all() and lo_box.sum(axis=1).max() > 1 - f  # only the upper side is violated

    if contradicted == "transition":
        reward_bounds(rj, values, support=r_mask, n=n, delta=delta, behaviour_floor=f)  # the reward side is fine
    with pytest.raises(InfeasibleFloorError) as single:
        if contradicted == "reward":
            reward_bounds(rj, values, support=r_mask, n=n, delta=delta, behaviour_floor=f)
        else:
            transition_bounds(tj, support=t_mask, n=n, delta=delta, behaviour_floor=f)
    assert single.value.action == 0
    assert "lower confidence bound" in str(single.value) and "above 1 - (A - 1) f = 0.92" in str(single.value)

    # A state that obeys the floor first, then this one, labelled 7 and 8.
    fine_r = np.array([[250, 250, 0], [167, 167, 166]]) / n
    fine_t = np.array([[500, 0, 0, 0, 0], [0, 125, 125, 125, 125]]) / n
    every_r, every_t = np.ones(rj.shape, bool), np.ones(tj.shape, bool)
    args = (np.stack([fine_r, rj]), values, np.stack([every_r, r_mask]), np.stack([fine_t, tj]), np.stack([every_t, t_mask]))
    with pytest.raises(InfeasibleFloorError) as batched:
        floor_bounds_all(*args, f, n=np.array([n, n]), delta=delta, states=np.array([7, 8]))
    assert batched.value.state == 8 and batched.value.action == 0
    assert str(batched.value) == f"state 8, {single.value}"

    # Just below the largest floor these data admit, both paths agree on the bounds instead.
    f_ok = (1.0 - lo_box.sum(axis=1).max()) - 1e-6
    r_lo, r_hi, p_lo, p_hi = floor_bounds_all(*args, f_ok, n=np.array([n, n]), delta=delta)
    lo, hi = reward_bounds(rj, values, support=r_mask, n=n, delta=delta, behaviour_floor=f_ok)
    np.testing.assert_allclose(r_lo[1], lo, atol=1e-12)
    np.testing.assert_allclose(r_hi[1], hi, atol=1e-12)
    lo, hi = transition_bounds(tj, support=t_mask, n=n, delta=delta, behaviour_floor=f_ok)
    np.testing.assert_allclose(p_lo[1], lo, atol=1e-12)
    np.testing.assert_allclose(p_hi[1], hi, atol=1e-12)


@pytest.mark.parametrize("n", [0, 1])
def test_a_state_with_no_or_one_record_gets_the_supports_range_under_the_floor(n):
    """With no record the floor's finite-sample bounds identify only the support: each action's reward spans its
    support's values and each successor probability is 0 to 1 (1 exactly where the support has one successor). One
    record (action index 0, first outcome) moves only its own action's bounds, by the least mass its cell can carry
    under do(a): the Clopper-Pearson lower end of 1 record in 1, which is the level delta / (2 cells), over the floor's
    ceiling 1 - (A - 1) f. The per-state and the batched paths agree."""
    from causalnav.bounds.batched import floor_bounds_all

    values = np.array([-1.0, 0.0, 2.0])
    r_mask = np.array([[1, 1, 0], [0, 1, 1], [1, 1, 1]], bool)
    t_mask = np.array([[1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 0, 1]], bool)
    rj, tj = r_mask / r_mask.sum(), t_mask / t_mask.sum()  # zero records: any joint
    if n == 1:  # one record: its cell holds the whole mass
        rj, tj = np.zeros(r_mask.shape), np.zeros(t_mask.shape)
        rj[0, 0] = tj[0, 0] = 1.0
    r_lo, r_hi = reward_bounds(rj, values, support=r_mask, n=n, delta=0.1, behaviour_floor=0.2)
    p_lo, p_hi = transition_bounds(tj, support=t_mask, n=n, delta=0.1, behaviour_floor=0.2)
    want_r_lo = np.array([values[row].min() for row in r_mask])
    want_r_hi = np.array([values[row].max() for row in r_mask])
    want_p_lo = np.where(t_mask.sum(axis=1, keepdims=True) == 1, t_mask, 0).astype(float)
    want_p_hi = t_mask.astype(float)
    if n == 1:
        ceiling = 1.0 - 2 * 0.2
        m_r, m_t = 0.1 / (2 * r_mask.sum()) / ceiling, 0.1 / (2 * t_mask.sum()) / ceiling
        want_r_hi[0] -= m_r * (values[1] - values[0])  # at least m_r of the mass pays -1, the rest at most 0
        want_p_lo[0, 0], want_p_hi[0, 1] = m_t, 1.0 - m_t
    np.testing.assert_allclose(r_lo, want_r_lo, atol=1e-12)
    np.testing.assert_allclose(r_hi, want_r_hi, atol=1e-12)
    np.testing.assert_allclose(p_lo, want_p_lo, atol=1e-12)
    np.testing.assert_allclose(p_hi, want_p_hi, atol=1e-12)
    batched = floor_bounds_all(rj[None], values, r_mask[None], tj[None], t_mask[None], 0.2, n=np.array([n]), delta=0.1)
    for got, want in zip(batched, (r_lo, r_hi, p_lo, p_hi)):
        np.testing.assert_array_equal(got[0], want)
