"""Reward bounds pooled over the moves into a cell (bounds.reward_by_entered_cell): valid where the payout belongs to the
cell, never wider, tighter where one way in was rarely taken, and a clear error where the data contradict the assumption."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from tests_support import assert_readable_plot, renames_into

from causalnav.bounds import (
    ContradictedPoolingError,
    certain_entries,
    interval_value_iteration,
    model_intervals,
    pool_entry_rewards,
)
from causalnav.bounds.value import as_successor_intervals
from causalnav.configio import ConfigError
from causalnav.experiments.bounds_stage import bounds_from_data, compute_bounds, observational_data
from causalnav.experiments.config import load_run_config
from causalnav.experiments.plots import plot_start_intervals
from causalnav.tabular.demonstrator import demonstrator_policy
from causalnav.tabular.model import ContextualMDP, learner_optimum
from causalnav.tabular.observational import exact_joints
from causalnav.tabular.scenario import build_model

UP, LEFT = 0, 3  # action indices of 'up' (paper action 1) and 'left' (paper action 4)


def _entry_paid_mdp(rng: np.random.Generator, S: int = 6, A: int = 3, U: int = 2) -> ContextualMDP:
    """A random contextual MDP in which a move that leaves its cell is paid by the cell it enters and the context only.

    Half the pairs move to one fixed cell under every context (certain arrivals, often several into the same cell);
    the others keep random context-dependent kernels. Staying put pays on its own random law.
    """
    m = random_contextual_mdp(rng, S=S, A=A, U=U, R=3, max_succ=3)
    P = m.P.copy()
    for s in range(S):
        for a in range(A):
            if rng.random() < 0.5:
                c = int(rng.choice([x for x in range(S) if x != s][:3]))  # few target cells, so that entries share them
                P[:, s, a, :] = 0.0
                P[:, s, a, c] = 1.0
    entry_law = rng.dirichlet(np.ones(3), size=(U, S))  # P(r | s' entered, u)
    probs = m.reward_probs.copy()
    for s in range(S):
        for s2 in range(S):
            if s2 != s:
                probs[:, s, :, s2, :] = entry_law[:, None, s2, :]
    return dataclasses.replace(m, P=P, reward_probs=probs)


def _interventional_reward(m: ContextualMDP) -> np.ndarray:
    """``E[r | s, do(a)] = sum_u P(u) sum_s' P(s' | s, a, u) E[r | s, a, s', u]``, shape (S, A)."""
    mean = (m.reward_probs * m.reward_values).sum(-1)  # (U, S, A, S)
    return np.einsum("u,usat,usat->sa", m.rho, m.P, mean)


def test_pooled_rewards_contain_the_truth_never_widen_and_tighten_often():
    rng = np.random.default_rng(11)
    narrowed_problems = 0
    for _ in range(40):
        m = _entry_paid_mdp(rng)
        data = exact_joints(m, random_confounding_policy(rng, 2, m.n_states, m.n_actions, floor=0.05))
        iv = model_intervals(data)
        pooled = pool_entry_rewards(iv.r_lo, iv.r_hi, iv.p_lo)
        truth = _interventional_reward(m)
        assert np.all(pooled.r_lo <= truth + 1e-9) and np.all(truth <= pooled.r_hi + 1e-9)
        assert np.all(pooled.r_lo >= iv.r_lo - 1e-9) and np.all(pooled.r_hi <= iv.r_hi + 1e-9)
        untouched = pooled.entered < 0
        np.testing.assert_array_equal(pooled.r_lo[untouched], iv.r_lo[untouched])
        np.testing.assert_array_equal(pooled.r_hi[untouched], iv.r_hi[untouched])
        # Every pair entering one cell ends with that cell's one interval.
        for c in np.unique(pooled.entered[~untouched]):
            into = pooled.entered == c
            assert np.ptp(pooled.r_lo[into]) == 0 and np.ptp(pooled.r_hi[into]) == 0
        values = interval_value_iteration(pooled.r_lo, pooled.r_hi, iv.p_lo, iv.p_hi, m.gamma)
        q_star = learner_optimum(m).Q
        assert np.all(values.Q_lo <= q_star + 1e-7) and np.all(q_star <= values.Q_hi + 1e-7)
        narrowed_problems += bool(pooled.narrowed.any())
    assert narrowed_problems >= 20  # pooling changes something in most of these problems


def test_certain_entries_read_the_same_from_successor_lists():
    rng = np.random.default_rng(5)
    m = _entry_paid_mdp(rng)
    iv = model_intervals(exact_joints(m, random_confounding_policy(rng, 2, m.n_states, m.n_actions)))
    lists = as_successor_intervals(iv.p_lo, iv.p_hi)
    dense = certain_entries(iv.p_lo)
    np.testing.assert_array_equal(certain_entries(lists), dense)
    assert (dense >= 0).any()
    terminal = np.zeros(m.n_states, dtype=bool)
    terminal[0] = True
    assert np.all(certain_entries(iv.p_lo, terminal=terminal)[0] == -1)
    # A certain stay (p_lo[s, a, s] = 1) is not an entry.
    p = np.zeros((2, 1, 2))
    p[0, 0, 0] = p[1, 0, 0] = 1.0
    np.testing.assert_array_equal(certain_entries(p), [[-1], [0]])


def test_the_paper_reward_scenario_pools_each_goals_entries_and_keeps_v_star_inside():
    cfg = load_run_config("paper-reward")
    plain = compute_bounds(cfg)
    pooled = compute_bounds(load_run_config("paper-reward-pooled"))
    arena = plain.scenario.arena
    red_from_side, red_from_below = arena.state_index((1, 4)), arena.state_index((0, 3))
    r0, p0 = plain.intervals, pooled.intervals
    # Both ways into the red goal end with the narrower of their own two intervals: here the one from below.
    own = [(r0.r_lo[s, a], r0.r_hi[s, a]) for s, a in ((red_from_side, LEFT), (red_from_below, UP))]
    narrow = min(own, key=lambda iv: iv[1] - iv[0])
    assert own[0][1] - own[0][0] > narrow[1] - narrow[0]
    for s, a in ((red_from_side, LEFT), (red_from_below, UP)):
        assert (p0.r_lo[s, a], p0.r_hi[s, a]) == pytest.approx((max(iv[0] for iv in own), min(iv[1] for iv in own)))
    s0 = plain.scenario.start_state
    v_star = plain.optimum.V[s0]
    assert pooled.values.V_lo[s0] - 1e-9 <= v_star <= pooled.values.V_hi[s0] + 1e-9
    assert pooled.values.V_hi[s0] < plain.values.V_hi[s0] - 1.0  # the upper bound at the start falls by over a unit
    q_star = pooled.optimum.Q
    assert np.all(pooled.values.Q_lo <= q_star + 1e-8) and np.all(q_star <= pooled.values.Q_hi + 1e-8)


def test_finite_sample_pooled_bounds_hold_on_a_sampled_dataset():
    cfg = load_run_config("paper-reward-pooled")
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, data="sampled", collection="independent",
                                                              episodes=400, delta=0.05))
    b = compute_bounds(cfg)
    q_star = b.optimum.Q
    assert np.all(b.values.Q_lo <= q_star + 1e-8) and np.all(q_star <= b.values.Q_hi + 1e-8)
    plain = compute_bounds(dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, reward_by_entered_cell=False)))
    s0 = b.scenario.start_state
    assert b.values.V_hi[s0] <= plain.values.V_hi[s0] + 1e-9 and b.values.V_lo[s0] >= plain.values.V_lo[s0] - 1e-9


def test_non_overlapping_entries_raise_an_error_naming_the_cell_and_both_pairs():
    r_lo = np.array([[0.0], [5.0], [0.0]])
    r_hi = np.array([[1.0], [6.0], [0.0]])
    p_lo = np.zeros((3, 1, 3))
    p_lo[0, 0, 2] = p_lo[1, 0, 2] = p_lo[2, 0, 2] = 1.0
    with pytest.raises(ContradictedPoolingError) as info:
        pool_entry_rewards(r_lo, r_hi, p_lo)
    e = info.value
    assert (e.cell, e.low_pair, e.high_pair) == (2, (1, 0), (0, 0))
    assert "state 2" in str(e) and "[5, 6]" in str(e) and "[0, 1]" in str(e)


def test_a_config_whose_data_contradict_the_pooling_gets_a_config_error():
    """The red goal made to pay far more from [1, 4] than from [0, 3]: the two intervals cannot overlap."""
    cfg = load_run_config("paper-reward-pooled")
    scenario = build_model(cfg.scenario)
    policy = demonstrator_policy(scenario, cfg.demonstrator)
    data = observational_data(cfg, scenario, policy, np.random.default_rng(0))
    side = scenario.arena.state_index((1, 4))
    joint = data.reward_joint.copy()
    values = data.reward_values
    # At [1, 4]: 'left' with probability 0.9, always paying the top reward; the other actions as before, rescaled.
    others = joint[side].copy()
    others[LEFT] = 0.0
    joint[side] = 0.1 * others / others.sum()
    joint[side, LEFT, :] = 0.0
    joint[side, LEFT, np.argmax(values)] = 0.9
    tj = data.transition_joint.copy()
    t_others = tj[side].copy()
    t_others[LEFT] = 0.0
    left_to = tj[side, LEFT] / tj[side, LEFT].sum()
    tj[side] = 0.1 * t_others / t_others.sum()
    tj[side, LEFT] = 0.9 * left_to
    bad = dataclasses.replace(data, reward_joint=joint, transition_joint=tj)
    with pytest.raises(ConfigError, match=r"reward_by_entered_cell: the data contradict it at cell \[0, 4\].*left from \[1, 4\].*up from \[0, 3\]"):
        bounds_from_data(cfg, scenario, policy, bad)
    # Without the assumption the same data are bounded as before.
    plain = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, reward_by_entered_cell=False))
    assert bounds_from_data(plain, scenario, policy, bad).intervals.r_lo[side, LEFT] > 8.0


def test_the_bounds_command_pools_and_reports_the_unpooled_interval(tmp_path, capsys):
    from causalnav.cli import main

    data = tmp_path / "d.csv"
    assert main(["collect", "paper-reward", "--out", str(data), "--episodes", "300", "--mode", "independent"]) == 0
    out = tmp_path / "b.json"
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--reward-by-entered-cell", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    (lo, hi), (lo0, hi0) = report["value_bounds"], report["value_bounds_unpooled"]
    assert lo0 - 1e-9 <= lo <= hi <= hi0 + 1e-9 and hi < hi0 - 1e-3
    printed = capsys.readouterr().out
    assert "rewards pooled by entered cell" in printed
    assert f"with every move's reward bounded apart the same data give [{lo0:.4f}, {hi0:.4f}]: pooling narrows" in printed


def test_a_large_arena_pools_on_its_successor_lists():
    """maze-100's bounds live on successor lists: the pooled bounds stage runs there, never looser, V* inside."""
    cfg = load_run_config("maze-100")
    plain = compute_bounds(cfg)
    pooled = compute_bounds(dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, reward_by_entered_cell=True)))
    assert type(pooled.intervals.p_lo).__name__ == "SuccessorIntervals"
    assert np.all(pooled.intervals.r_lo >= plain.intervals.r_lo - 1e-9) and np.all(pooled.intervals.r_hi <= plain.intervals.r_hi + 1e-9)
    s0 = pooled.scenario.start_state
    assert pooled.values.V_lo[s0] - 1e-9 <= pooled.optimum.V[s0] <= pooled.values.V_hi[s0] + 1e-9


@pytest.mark.parametrize("settings", [{"couple_outcomes": True}, {"method": "lp"}, {"couple_outcomes": True, "behaviour_floor": 0.1}])
def test_pooling_combines_with_the_other_bound_options(settings):
    """The pooled intervals feed the coupled iteration and the LP path alike: never looser than without pooling, Q* inside."""
    cfg = load_run_config("paper-reward-pooled")
    cfg = dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, **settings))
    pooled = compute_bounds(cfg)
    plain = compute_bounds(dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, reward_by_entered_cell=False)))
    q_star = pooled.optimum.Q
    assert np.all(pooled.values.Q_lo <= q_star + 1e-7) and np.all(q_star <= pooled.values.Q_hi + 1e-7)
    assert np.all(pooled.values.Q_hi <= plain.values.Q_hi + 1e-7) and np.all(pooled.values.Q_lo >= plain.values.Q_lo - 1e-7)
    s0 = pooled.scenario.start_state
    assert pooled.values.V_hi[s0] < plain.values.V_hi[s0] - 0.3


def test_the_start_interval_plot_writes_a_png_with_a_point_interval(tmp_path, monkeypatch):
    rows = [{"config": "a", "v_star": -2.0, "intervals": [("shipped", -3.0, 1.0), ("pooled", -2.0, -2.0)]},
            {"config": "b", "v_star": -1.0, "intervals": [("shipped", -2.0, 0.5), ("pooled", -1.5, 0.0)]}]
    renamed = renames_into(monkeypatch)
    path = plot_start_intervals(tmp_path / "intervals.png", rows, title="t")
    assert_readable_plot(path)
    assert renamed == [path] and not list(tmp_path.glob(".*tmp*"))  # written whole, then renamed into place
