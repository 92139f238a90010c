"""The finite-sample levels of the public bounds pipeline, a coverage test sharp enough to miss a union bound,
Theorem 1 against a hand-derived value, and the naive model on pairs it has never seen."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from scipy import stats

from causalnav.bounds import (
    interval_value_iteration,
    model_intervals,
    naive_model,
    paper_value_bounds,
    reward_bounds,
    theorem1_bounds,
    transition_bounds,
)
from causalnav.tabular.model import ContextualMDP, value_iteration
from causalnav.tabular.observational import empirical_joints


def sample_records(model: ContextualMDP, pi: np.ndarray, n_per_state: np.ndarray, rng: np.random.Generator):
    """Independent (state, context) draws: ``n_per_state[s]`` records at state s, the context from the prior."""
    s = np.repeat(np.arange(model.n_states), n_per_state)
    u = rng.choice(model.n_contexts, size=s.size, p=model.rho)
    a = (rng.random((s.size, 1)) > pi[u, s].cumsum(-1)).sum(-1)
    s2 = (rng.random((s.size, 1)) > model.P[u, s, a].cumsum(-1)).sum(-1)
    r = model.reward_values[(rng.random((s.size, 1)) > model.reward_probs[u, s, a, s2].cumsum(-1)).sum(-1)]
    return s, a, s2, r


def _cp_lower(k: int, n: int, level: float) -> float:
    """One-sided Clopper-Pearson lower bound, by its definition: the p with P_p(Bin(n, p) >= k) = level."""
    if k == 0:
        return 0.0
    from scipy.optimize import brentq

    return brentq(lambda p: stats.binom.sf(k - 1, n, p) - level, 1e-15, 1 - 1e-15, xtol=1e-14)


def _kl_lower(mean: float, n: int, level: float) -> float:
    """Chernoff's lower confidence bound on a [0, 1] mean, by its definition: the q <= mean with n kl(mean || q) = log(1 / level)."""
    from scipy.optimize import brentq
    from scipy.special import rel_entr

    budget = np.log(1 / level) / n
    if mean <= 0.0:
        return 0.0

    def excess(q: float) -> float:
        return float(rel_entr(mean, q) + rel_entr(1 - mean, 1 - q)) - budget

    return 0.0 if excess(1e-300) <= 0 else brentq(excess, 1e-300, mean, xtol=1e-15)


def _reward_endpoint(mean_scaled: float, n: int, level: float, concentration: str, binary: bool) -> float:
    """The lower confidence bound of one reward endpoint's scaled mean, recomputed from its definition: Hoeffding's
    radius, or Clopper-Pearson where the endpoint's variable takes only the values 0 and 1 and Chernoff's KL bound otherwise."""
    if concentration == "hoeffding":
        return mean_scaled - np.sqrt(np.log(1 / level) / (2 * n))
    if binary:
        return _cp_lower(int(round(mean_scaled * n)), n, level)
    return _kl_lower(mean_scaled, n, level)


def _per_state_intervals(data, support: str, delta: float, concentration: str):
    """The public one-state functions at every state, each given its state's share ``delta / (2 S)``."""
    S = data.reward_joint.shape[0]
    sup = None if support == "global" else "observed"

    def joint(j: np.ndarray, n: int) -> np.ndarray:  # an unvisited state has no joint; with n = 0 any joint gives the vacuous box
        return j if n > 0 else np.full_like(j, 1.0 / j.size)

    n = [int(c) for c in data.counts]
    r = [reward_bounds(joint(data.reward_joint[s], n[s]), data.reward_values, support=sup, n=n[s], delta=delta / (2 * S),
                       concentration=concentration) for s in range(S)]
    p = [transition_bounds(joint(data.transition_joint[s], n[s]), support=sup, n=n[s], delta=delta / (2 * S)) for s in range(S)]
    return SimpleNamespace(r_lo=np.stack([x[0] for x in r]), r_hi=np.stack([x[1] for x in r]),
                           p_lo=np.stack([x[0] for x in p]), p_hi=np.stack([x[1] for x in p]))


@pytest.mark.parametrize("concentration", ["chernoff", "hoeffding"])
@pytest.mark.parametrize("path", ["pipeline", "per_state"])
@pytest.mark.parametrize("support", ["global", "observed"])
def test_each_endpoint_gets_delta_over_2S_split_over_its_state(support, path, concentration):
    """Every endpoint at every state holds at its own level: ``delta / (2 S)`` per state and bound kind, split
    over the state's endpoints (2 per action for rewards, 2 per allowed (a, s') for transitions); each endpoint
    recomputed here from the records alone (Chernoff's KL inversion by its definition or Hoeffding's radius,
    Clopper-Pearson by its defining tail identity).
    Both through the pipeline (``model_intervals``, batched over states) and through the public one-state
    functions (``reward_bounds``, ``transition_bounds``) given the state's share of ``delta``."""
    rng = np.random.default_rng(21)
    model = random_contextual_mdp(rng, S=4, A=3, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 4, 3)
    S, A = model.n_states, model.n_actions
    n_per_state = np.array([60, 90, 150, 0])  # unequal counts, and one unvisited state
    s, a, s2, r = sample_records(model, pi, n_per_state, rng)
    values = model.reward_values
    data = empirical_joints(s, a, s2, r, n_states=S, n_actions=A, reward_values=values)
    delta = 0.1
    iv = (model_intervals(data, support=support, delta=delta, concentration=concentration) if path == "pipeline"
          else _per_state_intervals(data, support, delta, concentration))
    checked_r = checked_p = 0
    kinds = set()
    for st in range(S):
        n = n_per_state[st]
        if n == 0:  # no data: vacuous
            np.testing.assert_allclose(iv.r_lo[st], values.min())
            np.testing.assert_allclose(iv.r_hi[st], values.max())
            assert (iv.p_lo[st] == 0).all() and (iv.p_hi[st] == 1).all()
            continue
        here = s == st
        rec_a, rec_s2, rec_r = a[here], s2[here], r[here]
        seen_r = np.array([[np.any((rec_a == b) & (rec_r == v)) for v in values] for b in range(A)])
        seen_p = np.array([[np.any((rec_a == b) & (rec_s2 == k)) for k in range(S)] for b in range(A)])
        r_mask = np.ones_like(seen_r) if support == "global" else seen_r
        p_mask = np.ones_like(seen_p) if support == "global" else seen_p
        r_mask[~r_mask.any(1)] = True
        p_mask[~p_mask.any(1)] = True
        r_level = delta / (2 * S) / (2 * A)
        p_level = delta / (2 * S) / (2 * p_mask.sum())
        for b in range(A):
            lo_v, hi_v = values[r_mask[b]].min(), values[r_mask[b]].max()
            taken = rec_a == b
            # Manski's endpoints are means over the n records of bounded variables of width w = hi_v - lo_v:
            # lo = lo_v + w E[(r - lo_v) / w 1{A = b}] and hi = hi_v - w E[(hi_v - r) / w 1{A = b}].
            w = hi_v - lo_v
            above = np.mean(np.where(taken, rec_r - lo_v, 0.0)) / w
            below = np.mean(np.where(taken, hi_v - rec_r, 0.0)) / w
            binary = r_mask[b].sum() <= 2
            lo = lo_v + w * _reward_endpoint(above, n, r_level, concentration, binary)
            hi = hi_v - w * _reward_endpoint(below, n, r_level, concentration, binary)
            kinds.add(bool(binary))
            assert iv.r_lo[st, b] == pytest.approx(np.clip(lo, lo_v, hi_v), abs=1e-9)
            assert iv.r_hi[st, b] == pytest.approx(np.clip(hi, lo_v, hi_v), abs=1e-9)
            checked_r += 1
            single = p_mask[b].sum() == 1
            for k in range(S):
                if not p_mask[b, k]:
                    assert iv.p_lo[st, b, k] == 0 and iv.p_hi[st, b, k] == 0
                    continue
                hit = int(np.sum(taken & (rec_s2 == k)))
                miss = int(np.sum(taken & (rec_s2 != k)))
                lo = 1.0 if single else _cp_lower(hit, n, p_level)
                hi = 1.0 - _cp_lower(miss, n, p_level)
                assert iv.p_lo[st, b, k] == pytest.approx(lo, abs=1e-9), (st, b, k)
                assert iv.p_hi[st, b, k] == pytest.approx(max(hi, lo), abs=1e-9), (st, b, k)
                checked_p += 1
    assert checked_r == 3 * A and checked_p >= 3 * A
    if support == "observed":
        assert kinds == {True, False}  # both the two-valued (Clopper-Pearson) and the three-valued (Chernoff) case ran


def _cycle_model(S: int, p: float) -> ContextualMDP:
    """One action; state s moves to s + 1 (mod S) with probability p, else stays; a fair coin pays 0 or 1."""
    P = np.zeros((1, S, 1, S))
    for s in range(S):
        P[0, s, 0, s] += 1 - p
        P[0, s, 0, (s + 1) % S] += p
    R = np.full((1, S, 1, S, 2), 0.5)
    return ContextualMDP(P=P, reward_values=np.array([0.0, 1.0]), reward_probs=R, rho=np.ones(1), start=np.eye(S)[0], gamma=0.9,
                         absorbing=np.zeros(S, dtype=bool), timing="per_step")


@pytest.mark.parametrize("floor", [0.0, 1.0])
def test_coverage_needs_the_union_bound_over_states(floor):
    """All bounds at all states hold together with probability >= 1 - delta, on a problem sharp enough that the
    union bound over states is needed: one action (the bounds are plain confidence intervals, with no confounding
    slack to hide in), two outcomes per state, and twelve states. Without a floor the two-valued rewards take the
    exact Clopper-Pearson bound on each endpoint (measured: 0.915 at delta, 0.505 without the split; Hoeffding's
    radius, ``concentration="hoeffding"``, 0.96 and 0.68). With the floor f = 1 (the one action's share) the bounds
    take the floor's path, whose rewards come from the Clopper-Pearson box of the cells (measured: 0.925 at delta,
    0.635 without the split)."""
    S, n, delta, trials = 12, 100, 0.1, 200
    model = _cycle_model(S, 0.4)
    P_bar, r_bar = model.marginal()

    def coverage(level: float) -> float:
        held = 0
        for t in range(trials):
            rng = np.random.default_rng([11, t])
            s = np.repeat(np.arange(S), n)
            s2 = np.where(rng.random(s.size) < 0.4, (s + 1) % S, s)
            r = (rng.random(s.size) < 0.5).astype(float)
            data = empirical_joints(s, np.zeros_like(s), s2, r, n_states=S, n_actions=1, reward_values=model.reward_values)
            # 'observed' is valid here: an outcome of probability >= 0.4 goes unseen in 100 draws with probability < 1e-22.
            iv = model_intervals(data, support="observed", delta=level, behaviour_floor=floor)
            held += bool(np.all(iv.r_lo <= r_bar + 1e-12) and np.all(r_bar <= iv.r_hi + 1e-12)
                         and np.all(iv.p_lo <= P_bar + 1e-12) and np.all(P_bar <= iv.p_hi + 1e-12))
        return held / trials

    assert coverage(delta) >= 1 - delta  # 0.915 when measured (f = 0)
    # The test has the power to see a missing union bound: each state at level delta (no split) covers
    # far less often (0.505 when measured, f = 0), so a pipeline that forgot the split would fail the line above.
    assert coverage(min(delta * 2 * S, 0.99)) < 1 - delta


def test_theorem1_against_a_hand_derived_value():
    """Two states with one self-looping action, rewards in [0, 1] at state 0 and [1, 2] at state 1, gamma = 1/2:
    V* lies in [0, 2] at state 0 and [2, 4] at state 1. With R_min = 0, R_max = 2 (V between 0 and 4), c = 10:

        V_up(0)  = 2 + (1/10) * (4 - 0)   = 2.4      V_up(1)  = 4 + (1/10) * (2 - 0)   = 4.2
        V_low(0) = 0 - (1/10) * (4 - 2)   = -0.2     V_low(1) = 2 - (1/10) * (4 - 0)   = 1.6

    and Appendix B on a self-loop: Q_up = r_hi + gamma * V_up, Q_low = r_lo + gamma * V_low.
    """
    r_lo, r_hi = np.array([[0.0], [1.0]]), np.array([[1.0], [2.0]])
    P = np.zeros((2, 1, 2))
    P[0, 0, 0] = P[1, 0, 1] = 1.0
    exact = interval_value_iteration(r_lo, r_hi, P, P, 0.5)
    np.testing.assert_allclose(exact.V_lo, [0.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(exact.V_hi, [2.0, 4.0], atol=1e-9)
    lo, hi = theorem1_bounds(exact, reward_min=0.0, reward_max=2.0, gamma=0.5, target_weight=10.0)
    np.testing.assert_allclose(hi, [2.4, 4.2], atol=1e-9)
    np.testing.assert_allclose(lo, [-0.2, 1.6], atol=1e-9)
    pb = paper_value_bounds(exact, r_lo, r_hi, P, P, reward_min=0.0, reward_max=2.0, gamma=0.5, target_weight=10.0)
    np.testing.assert_allclose(pb.V_hi, [2.4, 4.2], atol=1e-9)
    np.testing.assert_allclose(pb.Q_hi[:, 0], [1.0 + 0.5 * 2.4, 2.0 + 0.5 * 4.2], atol=1e-9)
    np.testing.assert_allclose(pb.Q_lo[:, 0], [0.0 + 0.5 * -0.2, 1.0 + 0.5 * 1.6], atol=1e-9)


def test_theorem1_contains_the_exact_bounds_when_an_absorbing_state_breaks_its_reward_range():
    """Rewards all positive (1 or 2) and a goal worth 0: the premise R_min / (1 - gamma) <= V fails at the goal.

    State 0 pays 1 or 2 and moves to the absorbing state 1. Exact: V in [1, 2] at 0, 0 at 1. The
    formula with R_min = 1 (value floor 2) would put V_up(0) = 2 + (0 - 2) / 10 = 1.8, below the exact
    2 and below V* wherever the payout is 2; with the floor at the exact bounds' least value (0) it is
    2 + (0 - 0) / 10 = 2. The lower end likewise: R_max / (1 - gamma) = 4 >= every value, unchanged,
    V_low(0) = 1 - (4 - 0) / 10 = 0.6.
    """
    r_lo, r_hi = np.array([[1.0], [0.0]]), np.array([[2.0], [0.0]])
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = P[1, 0, 1] = 1.0
    exact = interval_value_iteration(r_lo, r_hi, P, P, 0.5)  # state 1: a self-loop paying 0, as a goal is
    np.testing.assert_allclose([exact.V_lo, exact.V_hi], [[1.0, 0.0], [2.0, 0.0]], atol=1e-9)
    lo, hi = theorem1_bounds(exact, reward_min=1.0, reward_max=2.0, gamma=0.5, target_weight=10.0)
    np.testing.assert_allclose(hi, [2.0, 0.0 + (2.0 - 0.0) / 10], atol=1e-9)
    np.testing.assert_allclose(lo, [0.6, 0.0 - (4.0 - 1.0) / 10], atol=1e-9)
    assert np.all(lo <= exact.V_lo) and np.all(hi >= exact.V_hi)
    # All rewards negative: the mirror image, at the upper end of the premise.
    mirrored = dataclasses.replace(exact, V_lo=-exact.V_hi, V_hi=-exact.V_lo)
    lo, hi = theorem1_bounds(mirrored, reward_min=-2.0, reward_max=-1.0, gamma=0.5, target_weight=10.0)
    assert np.all(lo <= -exact.V_hi) and np.all(hi >= -exact.V_lo)


def test_theorem1_slack_shrinks_as_one_over_the_target_weight(rng):
    """Theorem 1's slack over the exact bound is (1 / c(s)) times a sum that does not depend on c."""
    model = random_contextual_mdp(rng, S=5, A=2, U=2, R=3)
    P_bar, r_bar = model.marginal()
    exact = interval_value_iteration(r_bar - 0.5, r_bar + 0.5, P_bar, P_bar, model.gamma)
    kw = dict(reward_min=-6.0, reward_max=11.0, gamma=model.gamma)
    lo10, hi10 = theorem1_bounds(exact, target_weight=10.0, **kw)
    lo40, hi40 = theorem1_bounds(exact, target_weight=40.0, **kw)
    np.testing.assert_allclose((hi10 - exact.V_hi) * 10, (hi40 - exact.V_hi) * 40, rtol=1e-9)
    np.testing.assert_allclose((exact.V_lo - lo10) * 10, (exact.V_lo - lo40) * 40, rtol=1e-9)
    assert np.all(hi10 > exact.V_hi) and np.all(lo10 < exact.V_lo)


def test_naive_model_reads_the_conditionals_and_avoids_unseen_pairs():
    """Seen pairs: the conditional frequencies and mean reward of their records. A pair never seen: a self-loop
    with the lowest reward of the alphabet, so the naive planner never prefers what it has not seen."""
    S, A = 3, 2
    values = np.array([-1.0, 0.0, 5.0])
    #          s  a  s2  r
    recs = [(0, 0, 1, -1.0), (0, 0, 2, 5.0), (0, 0, 1, 0.0), (0, 1, 0, 5.0), (1, 0, 2, -1.0), (1, 0, 2, 5.0)]
    s, a, s2, r = (np.array(c) for c in zip(*recs))
    data = empirical_joints(s.astype(int), a.astype(int), s2.astype(int), r.astype(float), n_states=S, n_actions=A, reward_values=values)
    P_hat, r_hat = naive_model(data)
    np.testing.assert_allclose(P_hat[0, 0], [0, 2 / 3, 1 / 3])
    assert r_hat[0, 0] == pytest.approx(4 / 3)
    np.testing.assert_allclose(P_hat[0, 1], [1, 0, 0])
    assert r_hat[0, 1] == pytest.approx(5.0)
    np.testing.assert_allclose(P_hat[1, 0], [0, 0, 1])
    assert r_hat[1, 0] == pytest.approx(2.0)
    for st, b in [(1, 1), (2, 0), (2, 1)]:  # never seen
        np.testing.assert_array_equal(P_hat[st, b], np.eye(S)[st])
        assert r_hat[st, b] == values.min()
    assert np.isfinite(P_hat).all() and np.isfinite(r_hat).all()
    # The planner takes the seen action at state 1 (reward 2) over the unseen one.
    assert value_iteration(P_hat, r_hat, 0.9).policy[1] == 0


def test_the_lp_is_reachable_from_the_package_on_first_use():
    import causalnav.bounds as B
    from causalnav.bounds import lp

    assert B.lp_reward_bounds is lp.lp_reward_bounds and B.lp_transition_bounds is lp.lp_transition_bounds
    assert B.InfeasiblePriorError is lp.InfeasiblePriorError
    with pytest.raises(AttributeError):
        B.no_such_bound  # noqa: B018


def test_an_outcome_seen_once_gets_its_clopper_pearson_lower_bound():
    """k = 1 is the smallest count with a positive lower bound: P_p(X >= 1) = 1 - (1 - p)^n = level."""
    n, delta = 40, 0.2
    joint = np.array([[1, 29, 0], [0, 0, 10]], dtype=float) / n
    lo, hi = transition_bounds(joint, support=np.ones((2, 3), dtype=bool), n=n, delta=delta)
    level = delta / 12
    assert lo[0, 0] == pytest.approx(1 - (1 - level) ** (1 / n), rel=1e-9)
    assert lo[0, 0] == pytest.approx(_cp_lower(1, n, level), abs=1e-12)
    assert lo[0, 2] == 0 and hi[0, 2] == pytest.approx(1 - _cp_lower(30, n, level), abs=1e-12)


def test_unobserved_pairs_of_exact_joints_are_the_pairs_never_played_off_the_terminals():
    from causalnav.bounds import unobserved_pairs
    from causalnav.tabular.observational import exact_joints

    rng = np.random.default_rng(6)
    model = random_contextual_mdp(rng, S=4, A=3, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 4, 3, floor=0.1)
    pi[:, 1, 2], pi[:, 2, 0] = 0.0, 0.0
    pi /= pi.sum(-1, keepdims=True)
    data = exact_joints(model, pi)
    want = np.zeros((4, 3), dtype=bool)
    want[1, 2] = want[2, 0] = True
    np.testing.assert_array_equal(unobserved_pairs(data), want)
    terminal = np.array([False, False, True, False])
    want[2, 0] = False
    np.testing.assert_array_equal(unobserved_pairs(data, terminal), want)
    np.testing.assert_array_equal(unobserved_pairs(data, terminal.astype(int)), want)  # 0/1 flags read as a mask


def test_global_transition_support_is_every_reachable_state_for_every_action():
    from causalnav.bounds import transition_support_mask
    from causalnav.tabular.observational import exact_joints

    rng = np.random.default_rng(7)
    model = random_contextual_mdp(rng, S=4, A=3, U=2, R=3)
    data = exact_joints(model, random_confounding_policy(rng, 2, 4, 3, floor=0.1))
    reachable = rng.random((4, 4)) > 0.5
    reachable |= data.transition_joint.sum(1) > 0
    mask = transition_support_mask(data, support="global", reachable=reachable)
    assert mask.shape == (4, 3, 4)
    for a in range(3):
        np.testing.assert_array_equal(mask[:, a, :], reachable)
