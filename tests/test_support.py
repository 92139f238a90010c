"""Declared supports and terminal states: the move distances are the arena's, and the check names the offending record."""

from __future__ import annotations

import numpy as np
import pytest

from causalnav.experiments.config import load_run_config
from causalnav.tabular.arena import parse_map
from causalnav.tabular.dataset import DatasetError, load_dataset, write_dataset
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.maze import MazeMap, generate_maze
from causalnav.tabular.scenario import build_model
from causalnav.tabular.support import (
    SupportError,
    check_support,
    move_distances,
    moves_between,
    support_mask,
    support_violations,
    terminal_states,
    within_moves,
)

ARENA = parse_map("R...G\n..##.\n.....\n.....\n..S..")


def test_one_move_is_exactly_the_arenas_moves():
    d = move_distances(ARENA)
    for s, c in enumerate(ARENA.cells):
        one = {ARENA.state_index(ARENA.move(c, a)) for a in (1, 2, 3, 4)} - {s}
        assert set(np.flatnonzero(d[s] == 1)) == one
        assert d[s, s] == 0


def test_distances_go_around_walls():
    d = move_distances(ARENA)
    s, t = ARENA.state_index((2, 2)), ARENA.state_index((2, 4))
    assert d[s, t] == 4  # Manhattan distance 2, but [2, 3] is a wall
    assert (d == d.T).all()
    walled = parse_map("S#.\n.#.")
    assert move_distances(walled)[walled.state_index((0, 1)), walled.state_index((2, 1))] >= walled.n_states  # unreachable


@pytest.mark.parametrize("seed", range(4))
def test_the_local_search_gives_the_all_pairs_distances_on_mazes(seed):
    # within_moves (a breadth-first search stopped at each cell's radius, for arenas of any size) against
    # the all-pairs distances, per-state radii 1-3, on braided mazes (loops, dead ends, corridors).
    rng = np.random.default_rng(seed)
    arena = parse_map(generate_maze(MazeMap("maze", (9, 9), seed=seed, goals=("R",), context_cells=1, braid=0.5)).text)
    d = move_distances(arena)
    radius = rng.integers(1, 4, size=arena.n_states)
    np.testing.assert_array_equal(within_moves(arena, radius).toarray(), d <= radius[:, None])
    np.testing.assert_array_equal(support_mask(arena, radius), d <= radius[:, None])
    for s, t in rng.integers(0, arena.n_states, size=(20, 2)):
        assert moves_between(arena, int(s), int(t)) == min(int(d[s, t]), arena.n_states)
    walled = parse_map("S#.\n.#.")
    assert moves_between(walled, walled.state_index((0, 1)), walled.state_index((2, 1))) == walled.n_states
    # Two components of two cells: the search runs out of cells before the radius.
    np.testing.assert_array_equal(within_moves(walled, 3).toarray(), move_distances(walled) <= 3)
    with pytest.raises(ValueError, match=r"support radii must be at least 1, got 0"):
        within_moves(walled, [1, 0, 1, 1])


def test_a_large_arena_gets_a_sparse_support_that_the_check_reads():
    arena = parse_map(generate_maze(MazeMap("maze", (70, 70), seed=1, goals=("R",), context_cells=1, braid=1.0)).text)
    assert arena.n_states > 2000
    mask = support_mask(arena, 1)
    assert not isinstance(mask, np.ndarray) and mask.shape == (arena.n_states, arena.n_states)
    s = arena.state_index(arena.cells[0])
    nxt = arena.state_index(arena.move(arena.cells[0], 1 if arena.move(arena.cells[0], 1) != arena.cells[0] else 2))
    far = next(t for t in range(arena.n_states) if moves_between(arena, s, t) == 3)
    assert support_violations(np.array([s, s]), np.array([0, 0]), np.array([nxt, far]), mask).tolist() == [1]
    with pytest.raises(SupportError, match=r"record 1: .* is 3 moves away"):
        check_support(arena, np.array([s, s]), np.array([0, 0]), np.array([nxt, far]), mask)
    none = np.zeros(0, dtype=int)
    assert support_violations(none, none, none, mask).size == 0  # an empty dataset against a sparse support


def test_support_check_names_the_first_offending_record():
    mask = support_mask(ARENA, 1)
    s = np.array([ARENA.state_index(c) for c in ((2, 0), (0, 0), (2, 2))])
    s2 = np.array([ARENA.state_index(c) for c in ((2, 1), (1, 1), (2, 4))])
    a = np.array([0, 1, 0])
    assert support_violations(s, a, s2, mask).tolist() == [1, 2]
    with pytest.raises(SupportError, match=r"line 7: transition \[0, 0\] --right--> \[1, 1\].*2 moves away.*2 records in all"):
        check_support(ARENA, s, a, s2, mask, where=lambda i: f"line {i + 6}")
    wide = support_mask(ARENA, 4)
    assert support_violations(s, a, s2, wide).size == 0
    per_action = np.broadcast_to(mask[:, None, :], (ARENA.n_states, 4, ARENA.n_states))
    assert support_violations(s, a, s2, per_action).tolist() == [1, 2]


def test_terminal_states_are_declared_or_marked():
    declared = np.zeros(ARENA.n_states, dtype=bool)
    declared[ARENA.state_index((0, 4))] = True
    marked = terminal_states(ARENA.n_states, declared, np.array([3, 5]), np.array([True, False]))
    assert set(np.flatnonzero(marked)) == {ARENA.state_index((0, 4)), 3}


def test_demonstrator_data_pass_their_own_checks_and_flags_round_trip(tmp_path):
    """Data drawn from the model lie inside its declared support and never start in a goal."""
    cfg = load_run_config("paper-transition")
    sc = build_model(cfg.scenario)
    recs = collect(sc, demonstrator_policy(sc, cfg.demonstrator), episodes=200, episode_length=30, rng=np.random.default_rng(1))
    assert recs.terminated.any() and recs.truncated.any() and not (recs.terminated & recs.truncated).any()
    path = write_dataset(tmp_path / "d.csv", recs, sc.arena)
    back = load_dataset(path, sc.arena, reward_values=sc.model.reward_values, terminal=sc.model.absorbing,
                        support=support_mask(sc.arena, cfg.support_radii(sc.arena)))
    for f in ("state", "action", "next_state", "reward", "episode", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(back, f), getattr(recs, f))


def test_a_declared_terminal_cell_is_absorbing_and_checked(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('extends = "paper-reward"\n[scenario]\nterminal = [[1, 1]]\n')
    sc = build_model(load_run_config(path).scenario)
    s = sc.state((1, 1))
    assert sc.model.absorbing[s] and (sc.model.P[:, s, :, s] == 1).all()
    (tmp_path / "d.csv").write_text("x,y,action,next_x,next_y,reward\n1,0,1,1,1,-1\n1,1,1,1,2,-1\n")
    with pytest.raises(DatasetError, match=r"line 3: the record starts in \[1, 1\]"):
        load_dataset(tmp_path / "d.csv", sc.arena, reward_values=sc.model.reward_values, terminal=sc.model.absorbing)


def test_a_record_outside_the_declared_support_is_named_with_the_declared_radius(tmp_path):
    """Through the dataset loader: the line, the pair, and the radius declared at the record's cell."""
    (tmp_path / "s.csv").write_text("x,y,action,next_x,next_y,reward\n0,0,1,0,1,-1\n0,0,2,2,0,-1\n")
    radius = np.ones(ARENA.n_states, dtype=int)
    radius[ARENA.state_index((1, 1))] = 3  # elsewhere, so only the record's own cell's radius may be named
    with pytest.raises(DatasetError, match=r"line 3: transition \[0, 0\] --right--> \[2, 0\] leaves the declared support "
                                           r"\(declared radius 1 at \[0, 0\]\): the next cell is 2 moves away"):
        load_dataset(tmp_path / "s.csv", ARENA, support=support_mask(ARENA, radius), support_radius=radius)


def test_terminated_flags_given_as_zeros_and_ones_mark_the_same_states_as_booleans():
    next_state = np.array([3, 5, 7])
    as_bool = terminal_states(ARENA.n_states, None, next_state, np.array([False, True, True]))
    as_int = terminal_states(ARENA.n_states, None, next_state, np.array([0, 1, 1]))
    assert set(np.flatnonzero(as_bool)) == {5, 7}
    np.testing.assert_array_equal(as_int, as_bool)
