"""Generated mazes: deterministic per seed, connected, with goals, start and context cells where the docs put them;
the successor-list model of a large arena is the dense model; the shipped maze configs load and build."""

from __future__ import annotations

import re
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav.configio import ConfigError, from_dict
from causalnav.experiments.bounds_stage import bounds_from_data, compute_bounds
from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import parse_map
from causalnav.tabular.demonstrator import demonstrator_policy
from causalnav.tabular.maze import MazeError, MazeMap, generate_maze
from causalnav.tabular.model import policy_value, value_iteration
from causalnav.tabular.observational import exact_joints
from causalnav.tabular.scenario import ScenarioConfig, build_model
from causalnav.tabular.sparse import SparseContextualMDP, solve_mdp


def _reachable(arena, source):
    seen = {source}
    queue = deque([source])
    while queue:
        c = queue.popleft()
        for a in (1, 2, 3, 4):
            n = arena.move(c, a)
            if n not in seen:
                seen.add(n)
                queue.append(n)
    return seen


@settings(max_examples=25, deadline=None)
@given(W=st.integers(7, 31), H=st.integers(7, 31), seed=st.integers(0, 10_000), braid=st.sampled_from([0.0, 0.3, 1.0]))
def test_maze_is_deterministic_connected_and_places_what_it_promises(W, H, seed, braid):
    spec = MazeMap(generator="maze", size=(W, H), seed=seed, braid=braid, goals=("R", "G"), context_cells=2)
    try:
        maze = generate_maze(spec)
    except MazeError:
        return  # a small maze may lack dead ends or climbs: it must say so, not build something else
    assert generate_maze(spec).text == maze.text  # same seed, same maze
    arena = parse_map(maze.text)
    assert (arena.width, arena.height) == (W, H)
    assert set(arena.cells) == _reachable(arena, arena.start)  # one connected maze
    assert arena.start == maze.start and arena.start[1] == 0
    free = set(arena.cells)
    for label, cell in maze.goals.items():
        assert arena.labelled(label) == (cell,)
        assert cell[1] >= H // 2
        if braid == 0.0:  # a perfect maze: goals sit at dead ends
            assert sum((cell[0] + dx, cell[1] + dy) in free for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0))) == 1
    for k, cell in enumerate(maze.context_cells):
        assert arena.labelled(str(k + 1)) == (cell,)
        route = maze.routes[list(maze.goals)[k]]
        i = route.index(cell)  # on its goal's shortest route, and the route climbs from it
        assert route[i + 1] == (cell[0], cell[1] + 1)


def test_another_seed_gives_another_maze():
    a = generate_maze(MazeMap(generator="maze", size=(21, 21), seed=1))
    b = generate_maze(MazeMap(generator="maze", size=(21, 21), seed=2))
    assert a.text != b.text


def test_bad_maze_specs_name_the_field():
    with pytest.raises(ValueError, match="size must be at least"):
        MazeMap(generator="maze", size=(3, 20))
    with pytest.raises(ValueError, match="context_cells must lie in 0..2"):
        MazeMap(generator="maze", size=(20, 20), context_cells=3)
    with pytest.raises(ValueError, match="not a label"):
        MazeMap(generator="maze", size=(20, 20), goals=("S",))
    with pytest.raises(MazeError, match="fewer than the 5 goals"):
        generate_maze(MazeMap(generator="maze", size=(5, 5), goals=tuple("ABCDE"), context_cells=0))


def _scenario(**overrides) -> dict:
    data = {
        "name": "m", "gamma": 0.95, "context_prior": [0.5, 0.5],
        "map": {"generator": "maze", "size": [15, 15], "seed": 3, "goals": ["R", "G"], "context_cells": 2},
        "goals": [{"label": "R", "reward": 10.0, "hit_probability": [1.0, 1.0]}, {"label": "G", "reward": 5.0, "hit_probability": [1.0, 1.0]}],
        "slips": [{"state": "1", "action": 1, "success_probability": [0.9, 0.1], "failure_action": 3}],
    }
    data.update(overrides)
    return data


def test_a_maze_table_becomes_an_ascii_map_and_labels_become_cells():
    sc = from_dict(ScenarioConfig, _scenario())
    maze = generate_maze(sc.map_source)
    assert sc.map == maze.text and isinstance(sc.map_source, MazeMap)
    assert sc.slips[0].state == maze.context_cells[0]
    # The resolved config is plain data: it loads again as it is.
    from causalnav.configio import to_dict

    again = from_dict(ScenarioConfig, to_dict(sc))
    assert again == sc


def test_bad_maze_tables_and_labels_are_named():
    bad = _scenario(map={"generator": "maze", "size": [15, 15], "sed": 3})
    with pytest.raises(ConfigError, match="unknown key 'sed'"):
        from_dict(ScenarioConfig, bad)
    with pytest.raises(ConfigError, match="slip at '7'"):
        from_dict(ScenarioConfig, _scenario(slips=[{"state": "7", "action": 1, "success_probability": [0.9, 0.1], "failure_action": 3}]))


@pytest.mark.parametrize("name", ["maze-20", "mujoco-maze-20", "maze-100"])
def test_shipped_maze_configs_load(name):
    cfg = load_run_config(name)
    arena = cfg.scenario.arena()
    assert (arena.width, arena.height) == tuple(cfg.scenario.map_source.size)
    for sl in cfg.scenario.slips:
        assert arena.is_free(sl.state)
    if cfg.mujoco is not None:
        assert [tuple(w.cell) for w in cfg.mujoco.wind] == [sl.state for sl in cfg.scenario.slips]


def test_successor_list_model_is_the_dense_model_and_gives_the_same_bounds():
    cfg = load_run_config("maze-20")
    dense = build_model(cfg.scenario)
    listed = build_model(cfg.scenario, sparse=True)
    assert isinstance(listed.model, SparseContextualMDP)
    d = listed.model.dense()
    np.testing.assert_array_equal(d.P, dense.model.P)
    np.testing.assert_array_equal(d.reward_probs, dense.model.reward_probs)
    policy = demonstrator_policy(dense, cfg.demonstrator)
    a = bounds_from_data(cfg, dense, policy, exact_joints(dense.model, policy))
    b = bounds_from_data(cfg, listed, policy, exact_joints(listed.model, policy))
    for name in ("V_lo", "V_hi", "Q_lo", "Q_hi"):
        np.testing.assert_allclose(getattr(b.values, name), getattr(a.values, name), atol=1e-8)
    np.testing.assert_allclose(b.optimum.V, a.optimum.V, atol=1e-8)
    np.testing.assert_allclose(b.naive.V, a.naive.V, atol=1e-8)
    np.testing.assert_allclose(b.naive_policy_return, a.naive_policy_return, atol=1e-8)
    pi = a.optimum.policy
    np.testing.assert_allclose(policy_value(listed.model, pi), policy_value(dense.model, pi), atol=1e-8)


def test_sparse_mdp_solver_matches_value_iteration(rng):
    S, A = 30, 3
    P = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            succ = rng.choice(S, size=2, replace=False)
            P[s, a, succ] = rng.dirichlet(np.ones(2))
    r = rng.normal(size=(S, A))
    ref = value_iteration(P, r, 0.95)
    import scipy.sparse as sp

    got = solve_mdp(sp.csr_matrix(P.reshape(S * A, S)), r, 0.95)
    np.testing.assert_allclose(got.V, ref.V, atol=1e-9)
    np.testing.assert_allclose(got.Q, ref.Q, atol=1e-9)


def test_large_maze_builds_a_sparse_model_whose_bounds_contain_v_star():
    import dataclasses

    cfg = load_run_config("maze-100")
    res = compute_bounds(cfg)
    assert isinstance(res.scenario.model, SparseContextualMDP)
    assert res.scenario.model.n_states > 5000
    # With the demonstrator's floor (epsilon 0.3 over the other three actions: 0.1 each) as well.
    floored = compute_bounds(dataclasses.replace(cfg, bounds=dataclasses.replace(cfg.bounds, behaviour_floor=0.1)))
    for r in (res, floored):
        assert np.all(r.values.V_lo <= r.optimum.V + 1e-7) and np.all(r.optimum.V <= r.values.V_hi + 1e-7)
        assert np.all(r.values.Q_lo <= r.optimum.Q + 1e-7) and np.all(r.optimum.Q <= r.values.Q_hi + 1e-7)
    s0 = res.scenario.start_state
    width = [r.values.V_hi[s0] - r.values.V_lo[s0] for r in (floored, res)]
    assert width[0] < 0.8 * width[1]  # measured: 1.94 against 2.89


@pytest.mark.parametrize("config", ["maze-20", "maze-100"])
def test_reproduce_runs_on_a_shipped_maze(tmp_path, config):
    """The CLI end to end on a maze with a tiny budget and its default outputs: the summary reads back, V* lies in
    the value bounds, and the rerun recording (whose demonstrator episodes are sampled from the model, successor
    lists on maze-100) is written."""
    import json
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "causalnav.cli", "reproduce", "--config", config, "--trials", "1", "--episodes", "2",
                           "--workers", "1", "--no-progress", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (out / f"{config}.rrd").stat().st_size > 10_000
    S = json.loads((out / "summary.json").read_text())["scenarios"][config]
    lo, hi = S["value_bounds"]
    assert lo <= S["V_star"] <= hi
    assert set(S["methods"]) == {"q", "cbc_q", "ucb_q", "cb_ucb_q"}


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition", "maze-20"])
@pytest.mark.parametrize("mode", ["trajectories", "independent"])
def test_a_successor_list_model_samples_the_records_of_the_dense_model(config, mode):
    # The same seed gives the same records and hidden contexts from both representations of one arena,
    # so a large arena's dataset is what its dense model would have given.
    from causalnav.tabular.demonstrator import collect_with_contexts

    cfg = load_run_config(config)
    dense, listed = build_model(cfg.scenario), build_model(cfg.scenario, sparse=True)
    policy = demonstrator_policy(dense, cfg.demonstrator)
    a, ua = collect_with_contexts(dense, policy, episodes=40, episode_length=30, rng=np.random.default_rng(7), mode=mode)
    b, ub = collect_with_contexts(listed, policy, episodes=40, episode_length=30, rng=np.random.default_rng(7), mode=mode)
    assert len(a) > 300
    for field in ("state", "action", "next_state", "reward", "episode", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(b, field), getattr(a, field), err_msg=field)
    np.testing.assert_array_equal(ub, ua)


def _assert_listed_equals_dense(s, d, n_states: int, gamma: float):
    """Successor-list intervals ``s`` equal the dense ``d`` (rewards, both transition ends, Q bounds); returns ``s``'s value bounds."""
    from causalnav.bounds import interval_value_iteration

    np.testing.assert_allclose(s.r_lo, d.r_lo, atol=1e-12)
    np.testing.assert_allclose(s.r_hi, d.r_hi, atol=1e-12)
    np.testing.assert_allclose(_on_every_state(s.p_lo, s.p_lo.lo, n_states), d.p_lo, atol=1e-12)
    np.testing.assert_allclose(_on_every_state(s.p_hi, s.p_hi.hi, n_states), d.p_hi, atol=1e-12)
    vs = interval_value_iteration(s.r_lo, s.r_hi, s.p_lo, s.p_hi, gamma)
    vd = interval_value_iteration(d.r_lo, d.r_hi, d.p_lo, d.p_hi, gamma)
    np.testing.assert_allclose(vs.Q_lo, vd.Q_lo, atol=1e-7)
    np.testing.assert_allclose(vs.Q_hi, vd.Q_hi, atol=1e-7)
    return vs


def _on_every_state(kernel, ends: np.ndarray, n_states: int) -> np.ndarray:
    """Successor-list endpoints ``ends`` (S, A, K) written out over every next state, shape (S, A, S)."""
    out = np.zeros(kernel.succ.shape[:2] + (n_states,))
    s, a, _ = np.indices(kernel.succ.shape)
    np.add.at(out, (s, a, kernel.succ), ends)
    return out


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition", "maze-20"])  # random payouts, slips, a large map
@pytest.mark.parametrize("radius,widen", [(1, False), (2, True)])
@pytest.mark.parametrize("delta", [None, 0.05])
def test_sparse_joints_with_unvisited_pairs_give_the_dense_intervals_under_a_declared_support(config, radius, widen, delta):
    # Few demonstrator episodes leave states and actions without records; a declared support
    # (ReachableSupport) bounds where their moves go. On successor lists the intervals, and the value
    # bounds, must be those of the dense joint with transition_support_mask.
    from causalnav.bounds import ReachableSupport, model_intervals
    from causalnav.tabular.demonstrator import collect
    from causalnav.tabular.observational import empirical_joints
    from causalnav.tabular.support import support_mask

    cfg = load_run_config(config)
    sc = build_model(cfg.scenario)
    m = sc.model
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=4, episode_length=40, rng=np.random.default_rng(radius))
    kw = dict(n_states=m.n_states, n_actions=m.n_actions, reward_values=m.reward_values)
    fields = (recs.state, recs.action, recs.next_state, recs.reward)
    dense_data, listed_data = empirical_joints(*fields, sparse=False, **kw), empirical_joints(*fields, sparse=True, **kw)
    assert (dense_data.counts == 0).sum() >= 3 and (dense_data.action_probs() == 0).sum() > (dense_data.counts == 0).sum() * 4
    prior = ReachableSupport(support_mask(sc.arena, radius), (np.arange(m.n_states) % 4 == 0) if widen else None)
    d = model_intervals(dense_data, delta=delta, terminal=m.absorbing, transition_support=prior)
    s = model_intervals(listed_data, delta=delta, terminal=m.absorbing, transition_support=prior)
    _assert_listed_equals_dense(s, d, m.n_states, m.gamma)


@pytest.mark.parametrize("config", ["paper-reward", "paper-transition", "maze-20"])
@pytest.mark.parametrize("data", ["exact", "sampled, declared support", "sampled everywhere, observed support"])
def test_the_behaviour_floor_on_successor_lists_gives_the_dense_intervals(config, data):
    # The demonstrator is epsilon-greedy (0.3, split over the other three actions): every action at least 0.1.
    # Exact joints (sampled plug-in data contradict the floor); 100 sampled episodes, which leave pairs without records,
    # under a declared support; and independent draws that give every pair records, on the observed support (where
    # an outcome not seen at a pair is not one, and a finite-sample box would otherwise give it mass). The
    # successor-list intervals and value bounds must be the dense ones, and tighter than without the floor.
    from causalnav.bounds import ReachableSupport, interval_value_iteration, model_intervals
    from causalnav.tabular.demonstrator import collect
    from causalnav.tabular.observational import empirical_joints
    from causalnav.tabular.support import support_mask

    floor = 0.1
    cfg = load_run_config(config)
    assert cfg.demonstrator.epsilon == 0.3
    sc = build_model(cfg.scenario)
    m = sc.model
    pi = demonstrator_policy(sc, cfg.demonstrator)
    delta, prior = (None, None) if data == "exact" else (0.05, None)
    if data == "exact":
        dense_data = exact_joints(m, pi)
        listed_data = exact_joints(build_model(cfg.scenario, sparse=True).model, pi)
    else:
        everywhere = data.startswith("sampled everywhere")
        recs = collect(sc, pi, episodes=600 if everywhere else 100, episode_length=40, rng=np.random.default_rng(3),
                       mode="independent" if everywhere else "trajectories")
        kw = dict(n_states=m.n_states, n_actions=m.n_actions, reward_values=m.reward_values)
        fields = (recs.state, recs.action, recs.next_state, recs.reward)
        dense_data, listed_data = empirical_joints(*fields, sparse=False, **kw), empirical_joints(*fields, sparse=True, **kw)
        if everywhere:
            assert (listed_data.action_probs()[~m.absorbing] > 0).all()  # no declared support needed
        else:
            prior = ReachableSupport(support_mask(sc.arena, 1))
    assert not isinstance(listed_data.transition_joint, np.ndarray)
    d = model_intervals(dense_data, delta=delta, terminal=m.absorbing, transition_support=prior, behaviour_floor=floor)
    s = model_intervals(listed_data, delta=delta, terminal=m.absorbing, transition_support=prior, behaviour_floor=floor)
    vs = _assert_listed_equals_dense(s, d, m.n_states, m.gamma)
    none = model_intervals(listed_data, delta=delta, terminal=m.absorbing, transition_support=prior)
    widths = [(x.r_hi - x.r_lo).sum() + (x.p_lo.hi - x.p_lo.lo).sum() for x in (s, none)]  # one kernel holds both ends
    assert widths[0] < widths[1]
    if delta is None:  # from samples, unvisited states (maze-20) can keep the value bounds vacuous
        v0 = interval_value_iteration(none.r_lo, none.r_hi, none.p_lo, none.p_hi, m.gamma)
        assert (vs.V_hi - vs.V_lo).sum() < (v0.V_hi - v0.V_lo).sum()


@pytest.mark.parametrize("delta", [None, 0.05])
def test_an_unvisited_cell_that_can_only_stay_put_is_point_identified_on_successor_lists_as_densely(delta):
    # Three cells: 0 and 1 neighbours with records, 2 walled in (a move from it can only end in it) and never visited.
    # Its transitions are then known without data: P(2 | 2, do(a)) = 1 for every action, on both representations.
    import scipy.sparse as sp

    from causalnav.bounds import ReachableSupport, model_intervals
    from causalnav.tabular.observational import empirical_joints

    reachable = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 1]], dtype=bool)
    rng = np.random.default_rng(0)
    state = rng.integers(0, 2, 400)
    action = rng.integers(0, 4, 400)
    nxt = np.where(rng.random(400) < 0.7, 1 - state, state)
    reward = rng.choice([-1.0, 1.0], 400)
    kw = dict(n_states=3, n_actions=4, reward_values=np.array([-1.0, 1.0]))
    dense = empirical_joints(state, action, nxt, reward, sparse=False, **kw)
    listed = empirical_joints(state, action, nxt, reward, sparse=True, **kw)
    d = model_intervals(dense, delta=delta, transition_support=ReachableSupport(reachable))
    s = model_intervals(listed, delta=delta, transition_support=ReachableSupport(sp.csr_matrix(reachable)))
    np.testing.assert_array_equal(d.p_lo[2], np.tile([0.0, 0.0, 1.0], (4, 1)))
    np.testing.assert_array_equal(d.p_hi[2], d.p_lo[2])
    vs = _assert_listed_equals_dense(s, d, 3, 0.9)
    assert vs.V_lo[2] == pytest.approx(-10.0, abs=1e-6) and vs.V_hi[2] == pytest.approx(10.0, abs=1e-6)  # staying, any payout


def test_a_floor_that_sampled_records_contradict_on_successor_lists_names_the_state_and_action():
    from causalnav.bounds import InfeasibleFloorError, ReachableSupport, model_intervals
    from causalnav.tabular.support import support_mask

    sc, _, data = _sampled("maze-20", episodes=4, seed=3)
    with pytest.raises(InfeasibleFloorError, match=r"state \d+, action index \d: the demonstrator took this action") as info:
        model_intervals(data, terminal=sc.model.absorbing, transition_support=ReachableSupport(support_mask(sc.arena, 1)),
                        behaviour_floor=0.1)
    e = info.value
    assert data.action_probs()[e.state, e.action] < 0.1


def _sampled(config: str, *, episodes: int, seed: int, mode: str = "trajectories", sparse: bool = True):
    from causalnav.tabular.demonstrator import collect
    from causalnav.tabular.observational import empirical_joints

    cfg = load_run_config(config)
    sc = build_model(cfg.scenario)
    m = sc.model
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=episodes, episode_length=40,
                   rng=np.random.default_rng(seed), mode=mode)
    data = empirical_joints(recs.state, recs.action, recs.next_state, recs.reward, n_states=m.n_states, n_actions=m.n_actions,
                            reward_values=m.reward_values, sparse=sparse)
    return sc, recs, data


def test_sparse_joints_with_unvisited_pairs_and_no_declared_support_are_refused_with_what_to_do():
    from causalnav.bounds import model_intervals

    sc, _, data = _sampled("maze-20", episodes=2, seed=0)
    first = int(np.flatnonzero((data.counts == 0) & ~sc.model.absorbing)[0])
    with pytest.raises(ValueError, match=rf"^state {first} has no records, so without a declared support its transition bounds "
                                         rf"are vacuous over all {sc.model.n_states} states; declare where a move can end "
                                         r"\(bounds.support_radius, or causalnav.tabular.support.support_mask\) or give every state data$"):
        model_intervals(data, terminal=sc.model.absorbing)


def test_a_state_with_records_but_an_action_never_taken_is_named_with_the_action():
    # Every live state has records; one of them only a single one (three actions never taken there).
    import scipy.sparse as sp

    from causalnav.bounds import model_intervals
    from causalnav.tabular.observational import ObservationalData

    sc, _, data = _sampled("paper-reward", episodes=1, seed=0, mode="independent", sparse=True)
    S, A = sc.model.n_states, sc.model.n_actions
    live = np.flatnonzero(~sc.model.absorbing)
    counts = np.where(sc.model.absorbing, 0, 4)
    rj = np.zeros((S, A, len(sc.model.reward_values)))
    tj = np.zeros((S * A, S))
    for s in live:
        acts = [0] if s == live[3] else range(A)  # the fourth live state: one record, action index 0
        for a in acts:
            rj[s, a, 0] = 1.0 / len(acts)
            tj[s * A + a, s] = 1.0 / len(acts)
        counts[s] = len(acts)
    thin = ObservationalData(rj, sp.csr_matrix(tj), sc.model.reward_values, counts)
    with pytest.raises(ValueError, match=rf"^action index 1 was never taken at state {live[3]}, so without a declared support"):
        model_intervals(thin, terminal=sc.model.absorbing)


def test_without_a_declared_support_data_at_every_live_pair_give_the_dense_intervals():
    # Independent draws that cover every (state, action) but the goals': successor lists need no prior then.
    from causalnav.bounds import model_intervals

    sc, recs, listed = _sampled("paper-reward", episodes=100, seed=3, mode="independent", sparse=True)
    _, _, dense = _sampled("paper-reward", episodes=100, seed=3, mode="independent", sparse=False)
    m = sc.model
    assert (listed.action_probs()[~m.absorbing] > 0).all() and (listed.counts[m.absorbing] == 0).all()
    for delta in (None, 0.05):
        s = model_intervals(listed, delta=delta, terminal=m.absorbing)
        d = model_intervals(dense, delta=delta, terminal=m.absorbing)
        np.testing.assert_allclose(s.r_lo, d.r_lo, atol=1e-12)
        np.testing.assert_allclose(s.r_hi, d.r_hi, atol=1e-12)
        np.testing.assert_allclose(_on_every_state(s.p_lo, s.p_lo.lo, m.n_states), d.p_lo, atol=1e-12)
        np.testing.assert_allclose(_on_every_state(s.p_hi, s.p_hi.hi, m.n_states), d.p_hi, atol=1e-12)


def test_a_declared_support_reads_the_same_from_a_sparse_or_dense_matrix_and_keeps_the_support_setting():
    from causalnav.bounds import ReachableSupport, transition_support_mask
    from causalnav.tabular.support import support_mask, within_moves

    sc, _, data = _sampled("paper-reward", episodes=4, seed=1, sparse=False)
    dense_r, sparse_r = support_mask(sc.arena, 1), within_moves(sc.arena, 1)
    masks = {}
    for support in ("observed", "global"):
        want = transition_support_mask(data, support=support, reachable=dense_r)
        np.testing.assert_array_equal(ReachableSupport(sparse_r).mask(data, support), want)
        np.testing.assert_array_equal(ReachableSupport(dense_r).mask(data, support), want)
        masks[support] = want
    assert (masks["global"] & ~masks["observed"]).any()


def test_a_sampled_dataset_on_a_large_arena_gives_finite_sample_bounds_that_contain_the_truth():
    # maze-100 (5,258 cells, successor lists) from a sampled demonstrator: most cells have no record,
    # and the declared support (radius 1, the arena's moves) bounds where their moves go.
    from dataclasses import replace

    cfg = load_run_config("maze-100")
    cfg = replace(cfg, bounds=replace(cfg.bounds, data="sampled", collection="trajectories", delta=0.05,
                                             episodes=40, episode_length=400))
    res = compute_bounds(cfg)
    assert isinstance(res.scenario.model, SparseContextualMDP)
    assert (res.data.counts == 0).sum() > 1000  # the dataset leaves most of the maze unvisited
    assert np.all(res.values.Q_lo <= res.optimum.Q + 1e-7) and np.all(res.optimum.Q <= res.values.Q_hi + 1e-7)
    s0 = res.scenario.model.start.argmax()
    assert res.values.V_lo[s0] <= res.optimum.V[s0] <= res.values.V_hi[s0]


def test_a_slip_whose_failure_is_its_success_move_into_a_goal_keeps_one_payout_law(tmp_path):
    # [4, 3] --up--> the green goal; a slip there whose failure action is 'up' again reaches the goal by
    # both outcomes. The payout law of that next state must still be one distribution (it once summed to 2),
    # and the dense and successor-list builders must agree.
    cfg_path = tmp_path / "slip.toml"
    cfg_path.write_text('extends = "paper-reward"\n\n[[scenario.slips]]\nstate = [4, 3]\naction = 1\n'
                        'success_probability = [0.5, 0.9]\nfailure_action = 1\n')
    cfg = load_run_config(cfg_path)
    dense = build_model(cfg.scenario)
    m = dense.model
    s, a, g = dense.arena.state_index((4, 3)), 0, dense.arena.state_index((4, 4))
    np.testing.assert_allclose(m.P[:, s, a, g], 1.0)
    np.testing.assert_allclose(m.reward_probs[:, s, a, g].sum(axis=-1), 1.0)
    reached = m.P > 0
    np.testing.assert_allclose(m.reward_probs.sum(axis=-1)[reached], 1.0)
    d = build_model(cfg.scenario, sparse=True).model.dense()
    np.testing.assert_allclose(d.P, m.P)
    np.testing.assert_allclose(d.reward_probs[reached], m.reward_probs[reached])


@pytest.mark.parametrize("extra,expect", [
    (["--method", "lp"], "the paper's LP (bounds.method = 'lp') is not available on successor lists"),
    (["--support", "global"], "with a sparse (large-arena) joint use support = 'observed'"),
])
def test_a_large_arena_dataset_refuses_what_successor_lists_cannot_do_in_one_line(tmp_path, capsys, extra, expect):
    from causalnav.cli import main

    data = tmp_path / "maze-100.csv"
    assert main(["collect", "maze-100", "--episodes", "5", "--out", str(data)]) == 0
    capsys.readouterr()
    assert main(["bounds", "maze-100", "--dataset", str(data), *extra]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "5258 free cells" in lines[0] and expect in lines[0], lines


def test_a_large_arena_dataset_takes_a_behaviour_floor_from_the_command_line(tmp_path, capsys):
    import json

    from causalnav.cli import main

    data = tmp_path / "maze-100.csv"
    assert main(["collect", "maze-100", "--episodes", "5", "--out", str(data)]) == 0
    capsys.readouterr()
    args = ["bounds", "maze-100", "--dataset", str(data), "--delta", "0.05"]
    assert main([*args, "--out", str(tmp_path / "none.json")]) == 0
    assert main([*args, "--behaviour-floor", "0.1", "--out", str(tmp_path / "floor.json")]) == 0
    out = capsys.readouterr().out
    assert "behaviour floor = 0.1" in out
    none, floor = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("none", "floor"))
    assert len(floor["pairs"]) == len(none["pairs"])
    # Five episodes leave about one record per visited state, where a finite-sample box admits almost any law: the floor
    # cannot tighten much there (it does on exact joints and on plentiful records, the tests above); here it is no wider.
    width = [sum(p["reward"][1] - p["reward"][0] for p in r["pairs"]) for r in (floor, none)]
    assert width[0] <= width[1]
    # Plug-in frequencies of sampled records contradict it; a floor above 1/4 is no floor: one line each, exit 2.
    for extra, expect in [(["--delta", "none"], r"contradicts the demonstrator's data at cell \[\d+, \d+\], action \d \(\w+\): "
                                                  r".*ask for finite-sample bounds \(bounds.delta\)"),
                          (["--behaviour-floor", "0.3"], r"--behaviour-floor 0.3: bounds.behaviour_floor must lie in \[0, 1/4\]"),
                          (["--behaviour-floor", "a lot"], r"--behaviour-floor must be a number in \[0, 0.25\]")]:
        assert main(["bounds", "maze-100", "--dataset", str(data), "--behaviour-floor", "0.1", *extra]) == 2
        lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and "warning" not in ln]
        assert len(lines) == 1 and re.search(expect, lines[0]), lines


def test_the_bounds_table_of_a_large_arena_shows_the_states_with_records_and_the_json_every_pair(tmp_path, capsys):
    import json

    from causalnav.cli import main

    data = tmp_path / "maze-100.csv"
    assert main(["collect", "maze-100", "--episodes", "3", "--out", str(data)]) == 0
    capsys.readouterr()
    assert main(["bounds", "maze-100", "--dataset", str(data), "--out", str(tmp_path / "report.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    report = json.loads((tmp_path / "report.json").read_text())
    shown = [ln for ln in lines if ln.startswith("[")]
    with_records = [p for p in report["pairs"] if p["records_at_state"] > 0]
    assert len(shown) == len(with_records) < len(report["pairs"]) == 4 * (5258 - 2)  # every pair but the two goals'
    assert lines[-1].startswith(f"({len(report['pairs']) - len(with_records)} more pairs")
