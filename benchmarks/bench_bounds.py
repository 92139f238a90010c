"""Benchmarks of the bounds core (not part of the test run).

1. The closed form against the paper's response-function LP (cvxpy + HiGHS) on the same
   inputs: the paper's two scenarios and random instances, as a time ratio, with the
   largest disagreement between the two.
2. All-pairs causal bounds plus interval value iteration on a generated 100x100 arena
   (10,000 cells, 4 actions, 2 contexts), in seconds, on successor lists (a dense kernel
   would take 3.2 GB).

Run: ``python benchmarks/bench_bounds.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from causalnav.bounds import interval_value_iteration, reward_bounds, transition_bounds  # noqa: E402
from causalnav.bounds.lp import lp_reward_bounds, lp_transition_bounds  # noqa: E402
from causalnav.bounds.value import SuccessorIntervals  # noqa: E402
from causalnav.experiments.bounds_stage import compute_bounds  # noqa: E402
from causalnav.experiments.config import load_run_config  # noqa: E402
from causalnav.tabular.arena import parse_map  # noqa: E402
from causalnav.tabular.observational import exact_joints  # noqa: E402


def closed_form_vs_lp() -> None:
    instances = []
    for name in ("paper-reward", "paper-transition"):
        res = compute_bounds(load_run_config(name))
        for s in range(res.data.n_states):
            instances.append((res.data.reward_joint[s], res.data.transition_joint[s], res.data.reward_values))
    from conftest import random_confounding_policy, random_contextual_mdp

    rng = np.random.default_rng(0)
    for _ in range(20):
        model = random_contextual_mdp(rng, S=4, A=4, U=3, R=3, max_succ=3)
        data = exact_joints(model, random_confounding_policy(rng, 3, 4, 4))
        for s in range(4):
            instances.append((data.reward_joint[s], data.transition_joint[s], data.reward_values))

    def run(reward_fn, transition_fn):
        t0 = time.perf_counter()
        out = [(reward_fn(rj, v, support="observed"), transition_fn(tj, support="observed")) for rj, tj, v in instances]
        return time.perf_counter() - t0, out

    t_cf, cf = run(reward_bounds, transition_bounds)
    t_lp, lp = run(lp_reward_bounds, lp_transition_bounds)
    gap = max(
        max(np.abs(a[0][0] - b[0][0]).max(), np.abs(a[0][1] - b[0][1]).max(), np.abs(a[1][0] - b[1][0]).max(), np.abs(a[1][1] - b[1][1]).max())
        for a, b in zip(cf, lp)
    )
    print(f"closed form vs LP on {len(instances)} states (paper scenarios + random, observed supports)")
    print(f"  closed form: {t_cf * 1e3:9.2f} ms   ({t_cf / len(instances) * 1e6:8.1f} us per state)")
    print(f"  LP (HiGHS):  {t_lp * 1e3:9.2f} ms   ({t_lp / len(instances) * 1e3:8.2f} ms per state)")
    print(f"  ratio LP / closed form: {t_lp / t_cf:,.0f}x; largest disagreement {gap:.2e}")


def generated_arena(size: int, rng: np.random.Generator) -> str:
    grid = np.where(rng.random((size, size)) < 0.12, "#", ".")
    grid[size // 2, :] = "."  # keep a corridor so most of the arena is connected
    grid[:, size // 2] = "."
    grid[-1, 0] = "S"
    grid[0, -1] = "G"
    grid[0, 0] = "R"
    return "\n".join("".join(row) for row in grid)


def big_arena(size: int = 100) -> None:
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    arena = parse_map(generated_arena(size, rng))
    S, A, U = arena.n_states, 4, 2
    goals = {arena.state_index(c) for lab in ("G", "R") for c in arena.labelled(lab)}
    # Local successor lists: the cell itself and its four neighbours (a blocked move stays).
    succ = np.zeros((S, A, 5), dtype=np.int64)
    for s, cell in enumerate(arena.cells):
        for a in range(A):
            succ[s, a] = [arena.state_index(arena.move(cell, b)) for b in (1, 2, 3, 4)] + [s]
    windy = rng.random(S) < 0.2
    # Per-context success of the intended move in windy cells; failures drift to a random neighbour.
    success = np.where(windy[None, :], rng.uniform(0.05, 0.95, (U, S)), 1.0)
    local_p = np.zeros((U, S, A, 5))
    for a in range(A):
        local_p[:, :, a, a] = success
        local_p[:, :, a, 4] = 1 - success
    rho = np.array([0.3, 0.7])
    values = np.array([-1.0, 0.0, 10.0])
    reward_law = np.zeros((U, S, A, 3))
    reward_law[..., 0] = 1.0
    goal_idx = np.array(sorted(goals))
    reward_law[:, goal_idx] = [0.0, 1.0, 0.0]
    pay = rng.uniform(0, 1, (U,))
    for s, cell in enumerate(arena.cells):
        for a in range(A):
            if int(succ[s, a, a]) in goals and s not in goals:
                reward_law[:, s, a] = np.stack([1 - pay, np.zeros(U), pay], axis=-1)
    pi = rng.dirichlet(np.ones(A), size=(U, S)) * 0.8 + 0.05
    w = rho[:, None, None] * pi
    rj = np.einsum("usa,usaj->saj", w, reward_law)
    tj_local = np.einsum("usa,usak->sak", w, local_p)
    t_model = time.perf_counter() - t0

    t0 = time.perf_counter()
    r_lo = np.empty((S, A))
    r_hi = np.empty((S, A))
    p_lo = np.empty((S, A, 5))
    p_hi = np.empty((S, A, 5))
    for s in range(S):
        # Merge duplicate successors (a blocked move stays) into one outcome per distinct state.
        distinct, inverse = np.unique(succ[s], return_inverse=True)
        joint = np.zeros((A, distinct.size))
        np.add.at(joint, (np.repeat(np.arange(A), 5), inverse.ravel()), tj_local[s].ravel())
        lo, hi = transition_bounds(joint, support="observed")
        p_lo[s] = lo[np.arange(A)[:, None], inverse]
        p_hi[s] = hi[np.arange(A)[:, None], inverse]
        # Keep each distinct successor once on the list: zero the repeats.
        first = np.zeros_like(inverse, dtype=bool)
        for a in range(A):
            _, idx = np.unique(inverse[a], return_index=True)
            first[a, idx] = True
        p_lo[s] *= first
        p_hi[s] *= first
        r_lo[s], r_hi[s] = reward_bounds(rj[s], values, support="observed")
    t_pairs = time.perf_counter() - t0

    t0 = time.perf_counter()
    kernel = SuccessorIntervals(succ, p_lo, p_hi)
    vb = interval_value_iteration(r_lo, r_hi, kernel, kernel, 0.95)
    t_ivi = time.perf_counter() - t0
    print(f"generated {size}x{size} arena: {S} free cells, {S * A} state-action pairs, 2 contexts")
    print(f"  building local observational joints: {t_model:6.2f} s")
    print(f"  all-pairs causal bounds (closed form): {t_pairs:6.2f} s")
    print(f"  interval value iteration (gamma 0.95, {vb.iterations} sweeps): {t_ivi:6.2f} s")
    print(f"  bounds + IVI: {t_pairs + t_ivi:6.2f} s; kernel memory {(succ.nbytes + p_lo.nbytes + p_hi.nbytes) / 1e6:.1f} MB (dense would be {S * A * S * 8 * 2 / 1e9:.1f} GB)")


if __name__ == "__main__":
    closed_form_vs_lp()
    big_arena()
