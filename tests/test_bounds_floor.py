"""Bounds under a behaviour floor (every pi(a | s, u) >= f): sharp against the response-type LP, valid on random
confounded problems and on sampled data, exact at f = 0, point-identified at P(a | s) = f."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from hypothesis import given, settings
from hypothesis import strategies as st
from tests_support import assert_readable_plot

from causalnav.bounds import model_intervals, reward_bounds, transition_bounds
from causalnav.bounds.causal import resolve_support
from causalnav.bounds.floor import (
    InfeasibleFloorError,
    _TypeLP,
    check_behaviour_floor,
    floor_reward_bounds,
    floor_transition_bounds,
    interventional_box,
    joint_box,
    type_lp_reward_bounds,
    type_lp_transition_bounds,
)
from causalnav.configio import ConfigError
from causalnav.experiments.config import load_run_config
from causalnav.tabular.observational import empirical_joints, exact_joints

TOL = 1e-9


def _instance(seed: int, A: int = 3, floor: float = 0.08, R: int = 3, max_succ: int = 3):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=3, A=A, U=3, R=R, max_succ=max_succ)
    pi = random_confounding_policy(rng, model.n_contexts, model.n_states, A, floor=floor)
    return model, pi, exact_joints(model, pi)


def _quantile_reward_bounds(joint: np.ndarray, values: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
    """The per-action quantile formula of shared/NOTES.md, written from its description.

    The unobserved mass ``1 - p`` is spent on the top (bottom) ``q = (1 - p) f / ((1 - f) p)``
    share of the observed outcomes at ``(s, a)``.
    """
    lo, hi = np.empty(joint.shape[0]), np.empty(joint.shape[0])
    for a, row in enumerate(joint):
        p = row.sum()
        cond = row / p
        q = (1 - p) * f / ((1 - f) * p)
        out = []
        for order in (np.argsort(values), np.argsort(-values)):
            before = np.cumsum(cond[order]) - cond[order]
            part = np.clip(q - before, 0.0, cond[order])
            tail_mean = part @ values[order] / q if q > 0 else 0.0
            out.append(row @ values + (1 - p) * tail_mean)
        lo[a], hi[a] = out
    return lo, hi


# --- f = 0 -----------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), support=st.sampled_from([None, "observed"]))
def test_zero_floor_is_exactly_the_natural_bounds(seed, support):
    """The API at f = 0 is today's closed form to the bit; the floor machinery at f = 0 agrees with it too."""
    model, _, data = _instance(seed % 10_000)
    for s in range(model.n_states):
        rj, tj = data.reward_joint[s], data.transition_joint[s]
        today_r = reward_bounds(rj, data.reward_values, support=support)
        today_p = transition_bounds(tj, support=support)
        for got, want in zip(reward_bounds(rj, data.reward_values, support=support, behaviour_floor=0.0), today_r):
            assert np.array_equal(got, want)
        for got, want in zip(transition_bounds(tj, support=support, behaviour_floor=0.0), today_p):
            assert np.array_equal(got, want)
        mask_r, mask_p = resolve_support(rj, support), resolve_support(tj, support)
        for got, want in zip(floor_reward_bounds(rj, data.reward_values, mask_r, 0.0), today_r):
            np.testing.assert_allclose(got, want, atol=1e-12)
        for got, want in zip(floor_transition_bounds(tj, mask_p, 0.0), today_p):
            np.testing.assert_allclose(got, want, atol=1e-12)


# --- sharpness: the closed form is the response-type LP ---------------------------------------


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("A", [2, 3, 4])
def test_closed_form_equals_the_response_type_lp(seed, A):
    floor = 0.08 if A < 4 else 0.06
    model, pi, data = _instance(100 * A + seed, A=A, floor=floor, max_succ=3)
    for s in range(model.n_states):
        rj, tj = data.reward_joint[s], data.transition_joint[s]
        for f in (0.0, floor / 3, floor):
            for support in (None, "observed"):
                cf = reward_bounds(rj, data.reward_values, support=support, behaviour_floor=f)
                lp = type_lp_reward_bounds(rj, data.reward_values, support=support, behaviour_floor=f)
                np.testing.assert_allclose(cf, lp, atol=1e-7)
            cf = transition_bounds(tj, support="observed", behaviour_floor=f)
            lp = type_lp_transition_bounds(tj, support="observed", behaviour_floor=f)
            np.testing.assert_allclose(cf, lp, atol=1e-7)


@pytest.mark.parametrize("seed", range(6))
def test_the_floor_couples_no_pair_of_actions(seed):
    """The LP's set of interventional laws is a product over actions: the joint extreme of
    ``sum_a E[g_a(Y_a)]`` is the sum of per-action closed-form extremes, for random ``g``."""
    model, pi, data = _instance(seed, A=3, floor=0.1)
    rng = np.random.default_rng(seed)
    f = 0.1
    for s in range(model.n_states):
        joint = data.reward_joint[s]
        mask = resolve_support(joint, "observed")
        lp = _TypeLP(joint, joint, mask, f)
        g = rng.normal(size=joint.shape)  # (A, R)
        type_coeff = sum(g[a][lp.types[:, a]] for a in range(joint.shape[0]))
        lo, hi = lp.solve(type_coeff)
        per_action = [floor_reward_bounds(joint, g[a], mask, f) for a in range(joint.shape[0])]
        assert lo == pytest.approx(sum(b[0][a] for a, b in enumerate(per_action)), abs=1e-7)
        assert hi == pytest.approx(sum(b[1][a] for a, b in enumerate(per_action)), abs=1e-7)


# --- validity on random confounded contextual MDPs ---------------------------------------------


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), A=st.sampled_from([2, 3, 4]), share=st.floats(0.0, 1.0), support=st.sampled_from([None, "observed"]))
def test_bounds_contain_the_truth_and_shrink_with_the_floor(seed, A, share, support):
    """A demonstrator with floor f0: bounds at every f <= f0 contain E[r | do(a)] and P(s' | do(a)),
    and a larger f gives nested bounds."""
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=4, A=A, U=3, R=3)
    f0 = share / A
    pi = random_confounding_policy(rng, model.n_contexts, model.n_states, A, floor=f0)
    data = exact_joints(model, pi)
    P_bar, r_bar = model.marginal()
    for s in range(model.n_states):
        prev = None
        for f in (0.0, 0.5 * f0, f0):
            lo, hi = reward_bounds(data.reward_joint[s], data.reward_values, support=support, behaviour_floor=f)
            plo, phi = transition_bounds(data.transition_joint[s], support=support, behaviour_floor=f)
            assert np.all(lo <= r_bar[s] + TOL) and np.all(r_bar[s] <= hi + TOL)
            assert np.all(plo <= P_bar[s] + TOL) and np.all(P_bar[s] <= phi + TOL)
            assert np.all(plo.sum(-1) <= 1 + TOL) and np.all(phi.sum(-1) >= 1 - TOL)
            if prev is not None:
                assert np.all(lo >= prev[0] - TOL) and np.all(hi <= prev[1] + TOL)
                assert np.all(plo >= prev[2] - TOL) and np.all(phi <= prev[3] + TOL)
            prev = (lo, hi, plo, phi)


def test_an_action_played_at_the_floor_is_point_identified():
    """Every context plays action 0 with probability exactly f: its interventional law is the conditional."""
    rng = np.random.default_rng(5)
    A, f = 4, 0.1
    model = random_contextual_mdp(rng, S=3, A=A, U=3, R=3)
    pi = np.empty((3, 3, A))
    pi[..., 0] = f
    pi[..., 1:] = f + (1 - A * f) * rng.dirichlet(np.ones(A - 1), size=(3, 3))
    data = exact_joints(model, pi)
    P_bar, r_bar = model.marginal()
    for s in range(3):
        rj, tj = data.reward_joint[s], data.transition_joint[s]
        assert rj[0].sum() == pytest.approx(f)
        lo, hi = reward_bounds(rj, data.reward_values, support="observed", behaviour_floor=f)
        conditional = rj[0] @ data.reward_values / rj[0].sum()
        assert lo[0] == pytest.approx(conditional, abs=1e-9) and hi[0] == pytest.approx(conditional, abs=1e-9)
        assert conditional == pytest.approx(r_bar[s, 0], abs=1e-9)
        plo, phi = transition_bounds(tj, support="observed", behaviour_floor=f)
        np.testing.assert_allclose(plo[0], tj[0] / f, atol=1e-9)
        np.testing.assert_allclose(phi[0], tj[0] / f, atol=1e-9)
        np.testing.assert_allclose(plo[0], P_bar[s, 0], atol=1e-9)


def test_the_uniform_demonstrator_identifies_everything():
    """f = 1/A: the only policy is uniform, so no action is confounded."""
    rng = np.random.default_rng(8)
    model = random_contextual_mdp(rng, S=3, A=4, U=2, R=3)
    data = exact_joints(model, np.full((2, 3, 4), 0.25))
    P_bar, r_bar = model.marginal()
    iv = model_intervals(data, behaviour_floor=0.25)
    np.testing.assert_allclose(iv.r_lo, r_bar, atol=1e-9)
    np.testing.assert_allclose(iv.r_hi, r_bar, atol=1e-9)
    np.testing.assert_allclose(iv.p_lo, P_bar, atol=1e-9)
    np.testing.assert_allclose(iv.p_hi, P_bar, atol=1e-9)


def test_the_per_action_quantile_formula_is_valid_but_looser():
    """NOTES' formula (the floor of the action alone) contains the sharp bounds, and is strictly
    wider on some instance: the other actions' floors cap pi(a | u) at 1 - (A - 1) f."""
    widest_gap = 0.0
    for seed in range(20):
        model, pi, data = _instance(seed, A=4, floor=0.1)
        _, r_bar = model.marginal()
        for s in range(model.n_states):
            rj = data.reward_joint[s]
            q_lo, q_hi = _quantile_reward_bounds(rj, data.reward_values, 0.1)
            lo, hi = reward_bounds(rj, data.reward_values, support="observed", behaviour_floor=0.1)
            assert np.all(q_lo <= r_bar[s] + TOL) and np.all(r_bar[s] <= q_hi + TOL)
            assert np.all(q_lo <= lo + TOL) and np.all(hi <= q_hi + TOL)
            widest_gap = max(widest_gap, float(((q_hi - q_lo) - (hi - lo)).max()))
    assert widest_gap > 0.1


# --- contradicting floors ----------------------------------------------------------------------


def test_a_floor_the_data_contradict_names_state_and_action():
    joint = np.array([[0.05, 0.15], [0.3, 0.1], [0.2, 0.2]])  # P(a = index 0) = 0.2
    values = np.array([0.0, 1.0])
    reward_bounds(joint, values, behaviour_floor=0.2)  # exactly at the floor: fine
    with pytest.raises(InfeasibleFloorError, match=r"action index 0: .*P\(a \| s\) = 0.2.*below the behaviour floor 0.25") as err:
        reward_bounds(joint, values, behaviour_floor=0.25)
    assert isinstance(err.value, ValueError) and err.value.action == 0
    with pytest.raises(ValueError, match=r"behaviour_floor must lie in \[0, 1/A\]"):
        transition_bounds(joint, behaviour_floor=0.4)
    with pytest.raises(ValueError, match="behaviour_floor"):
        transition_bounds(joint, behaviour_floor=-0.1)
    # model_intervals names the state.
    rng = np.random.default_rng(1)
    model = random_contextual_mdp(rng, S=3, A=3, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 3, 3, floor=0.2)
    pi[:, 1, 2], pi[:, 1, 0] = 0.05, pi[:, 1, 0] + pi[:, 1, 2] - 0.05
    data = exact_joints(model, pi)
    with pytest.raises(InfeasibleFloorError, match=r"state 1, action index 2: .*0.05.*at most 0.05") as err:
        model_intervals(data, behaviour_floor=0.1)
    assert (err.value.state, err.value.action) == (1, 2)
    with pytest.raises(InfeasibleFloorError, match=r"state 1, action index 2"):
        model_intervals(data, behaviour_floor=0.1, method="lp")


def test_sampling_error_is_not_a_contradiction_but_a_clear_shortfall_is():
    values = np.array([0.0, 1.0])
    n = 200
    # Observed P(a0) = 0.09 from 200 records: within sampling error of a floor 0.1.
    joint = np.array([[0.04, 0.05], [0.30, 0.21], [0.2, 0.2]])
    with pytest.raises(InfeasibleFloorError):
        reward_bounds(joint, values, behaviour_floor=0.1)  # exact data: a contradiction
    reward_bounds(joint, values, n=n, delta=0.05, behaviour_floor=0.1)
    # Observed P(a0) = 0.02 from 2000 records: no sampling error explains that.
    joint = np.array([[0.01, 0.01], [0.38, 0.2], [0.2, 0.2]])
    with pytest.raises(InfeasibleFloorError, match="beyond sampling error"):
        reward_bounds(joint, values, n=2000, delta=0.05, behaviour_floor=0.1)


def test_the_run_pipeline_reports_the_cell_and_the_paper_action(tmp_path):
    from causalnav.experiments.bounds_stage import compute_bounds

    path = tmp_path / "c.toml"
    path.write_text('extends = "paper-reward"\n[demonstrator]\nepsilon = 0.15\n[bounds]\nbehaviour_floor = 0.1\n')
    with pytest.raises(ConfigError, match=r"bounds.behaviour_floor = 0.1 contradicts the demonstrator's data at cell \[\d, \d\], action \d \((up|right|down|left)\): the demonstrator took"):
        compute_bounds(load_run_config(path))


# --- finite samples ----------------------------------------------------------------------------


def _sample_dataset(model, pi, n_per_state, rng):
    """Independent (state, context) draws: ``n_per_state`` records per state, the context from the prior."""
    S, A = model.n_states, model.n_actions
    s = np.repeat(np.arange(S), n_per_state)
    u = rng.choice(model.n_contexts, size=s.size, p=model.rho)
    a = (rng.random((s.size, 1)) > pi[u, s].cumsum(-1)).sum(-1)
    s2 = (rng.random((s.size, 1)) > model.P[u, s, a].cumsum(-1)).sum(-1)
    r = model.reward_values[(rng.random((s.size, 1)) > model.reward_probs[u, s, a, s2].cumsum(-1)).sum(-1)]
    return empirical_joints(s, a, s2, r, n_states=S, n_actions=A, reward_values=model.reward_values)


def test_finite_sample_floor_bounds_cover_with_probability_one_minus_delta():
    model_rng = np.random.default_rng(11)
    model = random_contextual_mdp(model_rng, S=4, A=3, U=2, R=3)
    pi = random_confounding_policy(model_rng, 2, 4, 3, floor=0.15)
    P_bar, r_bar = model.marginal()
    delta, trials, f = 0.1, 200, 0.15
    covered = {"finite": 0, "plug-in": 0}
    for t in range(trials):
        data = _sample_dataset(model, pi, 150, np.random.default_rng([11, t]))
        for d, key in ((delta, "finite"), (None, "plug-in")):
            try:
                iv = model_intervals(data, support="global", delta=d, behaviour_floor=f)
            except InfeasibleFloorError:
                continue  # no bounds is a miss
            covered[key] += bool(
                np.all(iv.r_lo <= r_bar + 1e-12) and np.all(r_bar <= iv.r_hi + 1e-12)
                and np.all(iv.p_lo <= P_bar + 1e-12) and np.all(P_bar <= iv.p_hi + 1e-12)
            )
    assert covered["finite"] / trials >= 1 - delta
    # Plug-in bounds under the floor are often wrong (or refused) on these datasets, so the check can fail.
    assert covered["plug-in"] < 0.5 * trials


def test_finite_sample_floor_bounds_contain_the_box_lp_and_shrink_to_the_sharp_ones():
    rng = np.random.default_rng(4)
    model = random_contextual_mdp(rng, S=2, A=3, U=2, R=3, max_succ=2)
    pi = random_confounding_policy(rng, 2, 2, 3, floor=0.12)
    exact = exact_joints(model, pi)
    f = 0.12
    mask = resolve_support(exact.reward_joint[0], "observed")
    sharp = floor_reward_bounds(exact.reward_joint[0], exact.reward_values, mask, f)
    widths = []
    for n in (200, 2000, 20000):
        data = _sample_dataset(model, pi, n, np.random.default_rng(n))
        rj, k = data.reward_joint[0], int(data.counts[0])
        lo, hi = reward_bounds(rj, data.reward_values, support=mask, n=k, delta=0.05, behaviour_floor=f)
        # The closed form over the confidence box contains the LP over the same box (the LP also
        # knows that the joint sums to one).
        box = joint_box(rj, mask, n=k, delta=0.05)
        lp_lo, lp_hi = type_lp_reward_bounds(rj, data.reward_values, support=mask, behaviour_floor=f, box=box)
        assert np.all(lo <= lp_lo + 1e-7) and np.all(lp_hi <= hi + 1e-7)
        widths.append(float((hi - lo).sum()))
    sharp_width = float((sharp[1] - sharp[0]).sum())
    assert widths[0] > widths[1] > widths[2] > sharp_width - 1e-9
    assert widths[2] - sharp_width < 0.2 * (widths[0] - sharp_width)


def test_no_samples_give_the_vacuous_bounds_under_a_floor():
    values = np.array([-1.0, 0.0, 10.0])
    lo, hi = reward_bounds(np.full((2, 3), 1 / 6), values, n=0, delta=0.1, behaviour_floor=0.2)
    np.testing.assert_allclose(lo, [-1, -1])
    np.testing.assert_allclose(hi, [10, 10])
    plo, phi = transition_bounds(np.full((2, 2), 0.25), n=0, delta=0.1, behaviour_floor=0.2)
    np.testing.assert_allclose(plo, 0)
    np.testing.assert_allclose(phi, 1)


# --- config and the shipped scenarios ----------------------------------------------------------


def test_config_key_is_validated(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('extends = "paper-reward"\n[bounds]\nbehaviour_floor = 0.3\n')
    with pytest.raises(ConfigError, match=r"behaviour_floor must lie in \[0, 1/4\]"):
        load_run_config(path)
    assert load_run_config("paper-reward").bounds.behaviour_floor == 0.0
    assert load_run_config("paper-transition-floor").bounds.behaviour_floor == 0.1


@pytest.mark.parametrize("name", ["paper-reward", "paper-transition"])
def test_the_shipped_floor_tightens_the_paper_scenarios_and_keeps_v_star(name):
    from causalnav.experiments.bounds_stage import compute_bounds

    base = load_run_config(name)
    floor = load_run_config(f"{name}-floor")
    assert dataclasses.replace(floor.bounds, behaviour_floor=0.0) == base.bounds
    r0, r1 = compute_bounds(base), compute_bounds(floor)
    P_bar, r_bar = r1.scenario.model.marginal()
    iv = r1.intervals
    assert np.all(iv.r_lo <= r_bar + TOL) and np.all(r_bar <= iv.r_hi + TOL)
    assert np.all(iv.p_lo <= P_bar + TOL) and np.all(P_bar <= iv.p_hi + TOL)
    s0 = r1.scenario.start_state
    v = r1.optimum.V[s0]
    assert r1.values.V_lo[s0] - 1e-8 <= v <= r1.values.V_hi[s0] + 1e-8
    assert r1.values.V_hi[s0] - r1.values.V_lo[s0] < r0.values.V_hi[s0] - r0.values.V_lo[s0] - 0.1


def test_the_sensitivity_sweep_writes_a_curve_that_reads_back(tmp_path):
    import csv

    from causalnav.experiments.floor_sensitivity import sweep, tabular_inputs, write_csv
    from causalnav.experiments.plots import plot_floor_sensitivity

    points = sweep(tabular_inputs("paper-reward"), [0.0, 0.05, 0.1, 0.15])
    write_csv(tmp_path / "s.csv", points)
    plot_floor_sensitivity(tmp_path / "s.png", points, marks={"0.1": 0.1})
    rows = list(csv.DictReader(open(tmp_path / "s.csv")))
    assert [r["feasible"] for r in rows] == ["1", "1", "1", "0"]  # the demonstrator's true floor is 0.1
    widths = [float(r["width"]) for r in rows[:3]]
    assert widths[0] > widths[1] > widths[2]
    assert all(float(r["V_lo"]) - 1e-8 <= float(r["V_star"]) <= float(r["V_hi"]) + 1e-8 for r in rows[:3])
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_the_floor_sensitivity_command_on_a_config_and_on_a_users_dataset(tmp_path, capsys):
    """`causalnav floor-sensitivity`: the config's curve (the demonstrator's true floor 0.1 the last admitted), and a
    user's file, whose every point equals `causalnav bounds --behaviour-floor F` on it; bad flags refused, no folder."""
    import csv
    import json

    from causalnav.cli import main
    from causalnav.tabular.dataset import write_dataset
    from causalnav.tabular.demonstrator import collect, demonstrator_policy
    from causalnav.tabular.scenario import build_model

    assert main(["floor-sensitivity", "paper-reward", "--floors", "0", "0.1", "0.15", "--out", str(tmp_path / "a")]) == 0
    printed = capsys.readouterr().out
    assert "largest floor the data admit on the grid: 0.100" in printed
    rows = list(csv.DictReader(open(tmp_path / "a" / "floor-sensitivity.csv")))
    assert [r["feasible"] for r in rows] == ["1", "1", "0"]
    assert float(rows[1]["width"]) < float(rows[0]["width"])
    assert (tmp_path / "a" / "floor-sensitivity.png").stat().st_size > 10_000

    cfg = load_run_config("paper-reward")
    sc = build_model(cfg.scenario)
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=100, episode_length=100,
                   rng=np.random.default_rng(2), mode="independent")
    data = write_dataset(tmp_path / "mine.csv", recs, sc.arena)
    assert main(["floor-sensitivity", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--floors", "0", "0.05",
                 "--out", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    rows = list(csv.DictReader(open(tmp_path / "b" / "floor-sensitivity.csv")))
    assert [r["V_star"] for r in rows] == ["nan", "nan"]  # a user's records: the truth is not known
    assert {r["data"] for r in rows} == {"dataset"}
    for r in rows:
        assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--behaviour-floor", r["floor"], "--json"]) == 0
        lo, hi = json.loads(capsys.readouterr().out)["value_bounds"]
        assert (float(r["V_lo"]), float(r["V_hi"])) == pytest.approx((lo, hi), abs=1e-6)
    # Floors the user asks for are the table's rows; floors all above what the data admit still give a table and a figure.
    assert main(["floor-sensitivity", "paper-reward", "--dataset", str(data), "--floors", "0.05", "0.15", "0.2",
                 "--out", str(tmp_path / "c")]) == 0
    printed = capsys.readouterr().out
    assert [ln.split()[2] for ln in printed.splitlines() if ln.startswith("paper-reward") and "dataset" in ln] == ["0.050", "0.150", "0.200"]
    assert "0.150 the data contradict this floor" in printed and "vs f=0" in printed
    assert main(["floor-sensitivity", "paper-reward", "--dataset", str(data), "--floors", "0.2", "--out", str(tmp_path / "d")]) == 0
    assert "largest floor the data admit on the grid: none" in capsys.readouterr().out
    assert_readable_plot(tmp_path / "d" / "floor-sensitivity.png")
    for argv, message in (
        (["paper-reward", "paper-transition", "--dataset", str(data)], "give exactly one CONFIG"),
        (["paper-reward", "--delta", "0.05"], "add --dataset FILE"),
        (["paper-reward", "--floors", "0.3"], "--floors must lie in [0, 0.25]"),
    ):
        assert main(["floor-sensitivity", *argv, "--out", str(tmp_path / "refused")]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "refused").exists()


# --- edges of the tolerances and the error reports --------------------------------------------


def test_a_floor_within_rounding_of_one_over_a_is_accepted_as_one_over_a():
    assert check_behaviour_floor(0.25 + 1e-12, 4) == 0.25
    assert check_behaviour_floor(1 / 3, 3) == 1 / 3
    with pytest.raises(ValueError, match=r"behaviour_floor must lie in \[0, 1/A\]"):
        check_behaviour_floor(0.25 + 1e-9, 4)


def test_bounds_stay_in_the_actions_own_range_at_the_edge_of_the_ceiling_tolerance():
    """P(a0) a hair above the ceiling c = 1 - (A - 1) f (inside the tolerance): a0's bounds stay at its only
    outcome, not above it, even though another action sees a larger outcome."""
    f, eps = 0.25, 4e-10
    reward_joint = np.array([[eps, 0.75 + eps, 0.0], [0.0, 0.0, 0.25 - 2 * eps]])
    support = np.array([[True, True, False], [False, False, True]])
    lo, hi = reward_bounds(reward_joint, np.array([0.5, 1.0, 2.0]), support=support, behaviour_floor=f)
    assert lo[0] <= 1.0 and hi[0] <= 1.0 and lo[0] == pytest.approx(1.0)
    assert 2.0 <= lo[1] <= hi[1] <= 2.0
    joint = np.array([[0.75 + eps, 0.0], [0.0, 0.25 - eps]])
    plo, phi = transition_bounds(joint, support="observed", behaviour_floor=f)
    assert np.all(plo <= 1.0) and np.all(phi <= 1.0) and np.all(plo >= 0.0)
    np.testing.assert_allclose(plo, np.eye(2), atol=1e-8)
    np.testing.assert_allclose(phi, np.eye(2), atol=1e-8)


def test_a_contradicted_exact_floor_is_said_to_be_contradicted_in_the_data():
    joint = np.array([[0.05, 0.15], [0.3, 0.1], [0.2, 0.2]])
    with pytest.raises(InfeasibleFloorError, match=r"below the behaviour floor 0.25 in the data; the records at this state admit a floor of at most 0.2\b") as err:
        reward_bounds(joint, np.array([0.0, 1.0]), behaviour_floor=0.25)
    assert (err.value.p_action, err.value.floor) == (pytest.approx(0.2), 0.25)


def test_of_several_actions_below_the_floor_the_one_that_sets_the_admitted_floor_is_named():
    """Two actions below the floor: the message names the rarer one, whose frequency is the floor the data admit."""
    joint = np.array([[0.3, 0.3], [0.1, 0.05], [0.0, 0.25]])  # P(a) = 0.6, 0.15, 0.25
    values = np.array([0.0, 1.0])
    with pytest.raises(InfeasibleFloorError, match=r"action index 1: .*P\(a \| s\) = 0.15, below .*at most 0.15\b") as err:
        reward_bounds(joint, values, behaviour_floor=0.3)
    assert err.value.action == 1
    reordered = joint[[2, 1, 0]]  # now the rarer action comes after the other one below the floor
    with pytest.raises(InfeasibleFloorError, match=r"action index 1: .*0.15") as err:
        transition_bounds(reordered, behaviour_floor=0.3)
    joint = np.array([[0.15, 0.05], [0.0, 0.25], [0.3, 0.25]])  # P(a) = 0.2, 0.25, 0.55: index 0 is rarer, not first-found
    with pytest.raises(InfeasibleFloorError, match=r"action index 0: .*0.2, below .*at most 0.2\b"):
        reward_bounds(joint, values, behaviour_floor=0.3)
    # Past the ceiling 1 - (A - 1) f (a confidence box can put two actions there), the most frequent is named.
    lower = np.array([[0.05, 0.0], [0.52, 0.0], [0.56, 0.0]])
    upper = np.array([[0.3, 0.0], [0.7, 0.0], [0.7, 0.0]])
    with pytest.raises(InfeasibleFloorError, match=r"action index 2: .*lower confidence bound 0.56\), above 1 - \(A - 1\) f = 0.5") as err:
        interventional_box(lower, upper, np.ones((3, 2), dtype=bool), 0.25, finite=True)
    assert err.value.action == 2


def test_a_box_over_the_ceiling_is_reported_with_the_plug_in_frequency_and_the_floor():
    """Called on a box without ``finite``, the ceiling error names the plug-in P(a | s) and no confidence bound."""
    mask = np.ones((3, 2), dtype=bool)
    plug_in = np.array([[0.9, 0.0], [0.05, 0.0], [0.05, 0.0]])
    L, U = plug_in - 0.02 * mask, plug_in + 0.1 * mask
    with pytest.raises(InfeasibleFloorError, match=r"action index 0: .*P\(a \| s\) = 0.9, above 1 - \(A - 1\) f = 0.8, ") as err:
        interventional_box(np.clip(L, 0, None), U, mask, 0.1, plug_in=plug_in)
    assert "confidence" not in str(err.value) and "in the data" in str(err.value)
    assert (err.value.action, err.value.p_action, err.value.floor) == (0, pytest.approx(0.9), 0.1)


def test_the_advised_floor_is_the_largest_the_confidence_box_admits():
    """From 200 records with P(a0) = 0.9 the ceiling binds: the error names the plug-in frequency, and the floor
    it advises is admitted while a slightly larger one is refused."""
    joint = np.array([[0.9, 0.0], [0.05, 0.0], [0.05, 0.0]])
    values = np.array([0.0, 1.0])
    with pytest.raises(InfeasibleFloorError, match=r"P\(a \| s\) = 0.9 \(lower confidence bound [\d.]+\), above .*beyond sampling error") as err:
        reward_bounds(joint, values, n=200, delta=0.05, behaviour_floor=0.1)
    assert err.value.p_action == pytest.approx(0.9) and err.value.floor == 0.1
    advised = float(re.search(r"at most ([\d.e-]+);", str(err.value)).group(1))
    assert 0.0 < advised < 0.1
    reward_bounds(joint, values, n=200, delta=0.05, behaviour_floor=advised * (1 - 1e-3))
    with pytest.raises(InfeasibleFloorError):
        reward_bounds(joint, values, n=200, delta=0.05, behaviour_floor=advised * 1.01)


def test_finite_sample_contradictions_are_beyond_sampling_error_for_transitions_and_the_lp():
    joint = np.array([[0.01, 0.01], [0.38, 0.2], [0.2, 0.2]])  # P(a0) = 0.02 from 2000 records
    with pytest.raises(InfeasibleFloorError, match="below the behaviour floor 0.1 beyond sampling error") as err:
        transition_bounds(joint, n=2000, delta=0.05, behaviour_floor=0.1)
    assert err.value.p_action == pytest.approx(0.02)
    box = joint_box(joint, np.ones(joint.shape, dtype=bool), n=2000, delta=0.05)
    with pytest.raises(InfeasibleFloorError, match=r"P\(a \| s\) = 0.02 \(upper confidence bound .*beyond sampling error") as err:
        type_lp_reward_bounds(joint, np.array([0.0, 1.0]), behaviour_floor=0.1, box=box)
    assert err.value.p_action == pytest.approx(0.02)
    with pytest.raises(InfeasibleFloorError, match=r"P\(a \| s\) = 0.02 \(upper confidence bound .*beyond sampling error") as err:
        type_lp_transition_bounds(joint, behaviour_floor=0.1, box=box, state=3)
    assert (err.value.state, err.value.p_action) == (3, pytest.approx(0.02))


def test_the_type_lp_names_the_state_when_no_demonstrator_fits_the_box():
    """Every action's share fits its floor, but the box's lower ends sum past one: the LP is infeasible."""
    L = np.full((2, 2), 0.3)
    joint = np.full((2, 2), 0.25)
    for f in (0.0, 0.2):
        with pytest.raises(InfeasibleFloorError, match=r"^state 7: no demonstrator obeying the behaviour floor fits the data") as err:
            type_lp_transition_bounds(joint, behaviour_floor=f, box=(L, L + 0.05), state=7)
        assert err.value.state == 7
        with pytest.raises(InfeasibleFloorError, match=r"^this state: no demonstrator") as err:
            type_lp_reward_bounds(joint, np.array([0.0, 1.0]), behaviour_floor=f, box=(L, L + 0.05))
        assert err.value.state is None


def test_the_type_lp_names_the_joint_it_refuses():
    with pytest.raises(ValueError, match=r"^transition joint must sum to one"):
        type_lp_transition_bounds(np.full((2, 2), 0.3))
    with pytest.raises(ValueError, match=r"^reward joint must be finite and non-negative"):
        type_lp_reward_bounds(np.array([[1.2, -0.2]]), np.array([0.0, 1.0]))


def test_finite_sample_floor_bounds_on_an_observed_support_with_gaps_contain_the_box_lp():
    joint = np.array([[0.3, 0.0, 0.1], [0.0, 0.25, 0.05], [0.1, 0.2, 0.0]])
    values = np.array([0.0, 0.5, 1.0])
    mask = resolve_support(joint, "observed")
    L, U = joint_box(joint, mask, n=500, delta=0.05)
    assert L.dtype == float and U.dtype == float
    assert np.all(L[~mask] == 0) and np.all(U[~mask] == 0) and np.all(L <= joint) and np.all(joint <= U)
    lo, hi = reward_bounds(joint, values, support="observed", n=500, delta=0.05, behaviour_floor=0.1)
    lp_lo, lp_hi = type_lp_reward_bounds(joint, values, support=mask, behaviour_floor=0.1, box=(L, U))
    assert np.all(lo <= lp_lo + 1e-7) and np.all(lp_hi <= hi + 1e-7)
    plo, phi = transition_bounds(joint, support="observed", n=500, delta=0.05, behaviour_floor=0.1)
    assert np.all(plo[~mask] == 0) and np.all(phi[~mask] == 0) and np.all(plo <= phi)


def test_the_bounds_command_says_what_the_floor_buys_on_the_same_data(tmp_path, capsys):
    import json

    from causalnav.cli import main
    from causalnav.experiments.bounds_stage import compute_bounds

    data = tmp_path / "demo.csv"
    assert main(["collect", "paper-reward", "--episodes", "500", "--out", str(data)]) == 0  # 50,000 independent records
    capsys.readouterr()
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--behaviour-floor", "0.1",
                 "--out", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "r.json").read_text())
    (lo, hi), (lo0, hi0) = report["value_bounds"], report["value_bounds_without_floor"]
    b = compute_bounds(load_run_config("paper-reward"))
    v_star = float(b.optimum.V[b.scenario.start_state])
    assert lo <= v_star <= hi and lo0 <= v_star <= hi0  # both valid
    assert hi - lo < 0.9 * (hi0 - lo0)
    assert f"without the behaviour floor the same data give [{lo0:.4f}, {hi0:.4f}]: the floor narrows the interval by" in out
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--out", str(tmp_path / "plain.json")]) == 0
    plain = json.loads((tmp_path / "plain.json").read_text())
    assert "value_bounds_without_floor" not in plain and plain["value_bounds"] == pytest.approx([lo0, hi0])


def test_the_finite_sample_box_spends_delta_over_the_supports_cells_by_the_exact_clopper_pearson_bound():
    """Each support cell's one-sided Clopper-Pearson bounds at level delta / (2 |support|): the union bound over the
    cells' two sides holds the box with probability 1 - delta. Checked against scipy's beta quantiles directly."""
    from scipy import stats

    mask = np.array([[True, True, False], [True, False, True]])
    n, delta = 40, 0.1
    counts = np.array([[6, 10, 0], [20, 0, 4]])
    L, U = joint_box(counts / n, mask, n=n, delta=delta)
    level = delta / (2 * mask.sum())
    for (a, y), k in np.ndenumerate(counts):
        if not mask[a, y]:
            assert L[a, y] == U[a, y] == 0.0
            continue
        assert L[a, y] == pytest.approx(stats.beta.ppf(level, k, n - k + 1) if k > 0 else 0.0, rel=1e-12)
        assert U[a, y] == pytest.approx(stats.beta.ppf(1 - level, k + 1, n - k), rel=1e-12)
    # Leading axes: one count per state, each state's level from its own support.
    L2, U2 = joint_box(np.stack([counts / n, counts / n]), np.stack([mask, mask]), n=np.array([n, n]), delta=delta)
    for state in (0, 1):
        np.testing.assert_allclose(L2[state], L)
        np.testing.assert_allclose(U2[state], U)


def test_a_directly_refused_box_names_the_state_and_its_midpoint_frequency():
    """Without a plug-in joint, the message's P(a | s) is the box's midpoint; the error carries the state it was given."""
    mask = np.ones((2, 1), dtype=bool)
    lo, hi = np.array([[0.02], [0.7]]), np.array([[0.06], [0.9]])
    with pytest.raises(InfeasibleFloorError, match=r"^state 7, action index 0: .*P\(a \| s\) = 0.04 \(upper confidence bound 0.06\), "
                                                   r"below the behaviour floor 0.1 beyond sampling error; the records at this state admit a floor of at most 0.06\b") as err:
        interventional_box(lo, hi, mask, 0.1, finite=True, state=7)
    assert (err.value.state, err.value.action, err.value.p_action) == (7, 0, pytest.approx(0.04))
    # Two actions: the admitted floor is also capped by (1 - the largest lower frequency) / (A - 1) = 0.35 < 0.45.
    lo, hi = np.array([[0.3], [0.65]]), np.array([[0.45], [0.7]])
    with pytest.raises(InfeasibleFloorError, match=r"action index 1: .*above 1 - \(A - 1\) f = 0.6, .*at most 0.35\b"):
        interventional_box(lo, hi, mask, 0.4, finite=True)
