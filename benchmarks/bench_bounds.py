"""Benchmarks of the bounds core (not part of the test run).

1. The closed form against the paper's response-function LP (cvxpy + HiGHS) on the same
   inputs: the paper's two scenarios and random instances, as a time ratio, with the
   largest disagreement between the two.
2. All-pairs causal bounds plus interval value iteration on a generated arena (100x100:
   8,809 free cells, 4 actions, 2 contexts, gamma 0.95), on successor lists (a dense
   kernel would take 5 GB). Every option is timed in one run, with its ratio to today's
   implementation (the per-state loop of closed-form bounds; plain interval value
   iteration) and its largest difference from today's results (must be <= 1e-8):

   - bounds: the per-state loop (old) against :mod:`causalnav.bounds.batched`;
   - IVI: plain sweeps (old), the default (``method="auto"``: policy iteration up to 20,000
     states, cached-vertex sweeps above), cached-vertex sweeps, Gauss-Seidel over colour
     classes, policy iteration with a sparse LU, and with BiCGSTAB.
3. ``--large N``: the same on an N x N arena (1000: about 880,000 free cells), the fast
   path only (``--large-options`` adds the other options, ``--large-reference`` the old
   sweeps, which take tens of minutes), with the process's peak resident memory.

Run: ``python benchmarks/bench_bounds.py [--skip-lp] [--size 100] [--large 1000] [--floor 0.05]``
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from causalnav.bounds import interval_value_iteration, reward_bounds, transition_bounds  # noqa: E402
from causalnav.bounds.batched import reward_bounds_all, transition_bounds_all  # noqa: E402
from causalnav.bounds.value import SuccessorIntervals  # noqa: E402

EQUAL_TOL = 1e-8


def closed_form_vs_lp() -> None:
    from causalnav.bounds.lp import lp_reward_bounds, lp_transition_bounds
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.observational import exact_joints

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


# ---------------------------------------------------------------------------- the generated arena


def generated_grid(size: int, rng: np.random.Generator) -> np.ndarray:
    """The arena's ASCII characters, shape (size, size), first row the top: 12% random walls, two open corridors."""
    grid = np.where(rng.random((size, size)) < 0.12, "#", ".")
    grid[size // 2, :] = "."  # keep a corridor so most of the arena is connected
    grid[:, size // 2] = "."
    grid[-1, 0] = "S"
    grid[0, -1] = "G"
    grid[0, 0] = "R"
    return grid


def arena_problem(size: int, seed: int = 1) -> dict:
    """The generated arena's observational joints on successor lists, built with array operations.

    Cell order and every random draw are those of the original benchmark (``parse_map`` order:
    by ``(y, x)``, bottom row first), so size 100 is the instance the issue measured.

    Returns:
        dict with ``succ`` (S, A, 5) (up, right, down, left, stay: a blocked move stays),
        ``tj`` (S, A, 5) ``P(a, succ_k | s)``, ``rj`` (S, A, 3) ``P(a, r | s)``, ``values`` (3,).
    """
    rng = np.random.default_rng(seed)
    grid = generated_grid(size, rng)
    free = (grid != "#")[::-1]  # free[y, x], y = 0 the bottom row
    H, W = free.shape
    index = np.full((H, W), -1, dtype=np.int64)
    ys, xs = np.nonzero(free)  # row-major: sorted by (y, x)
    S, A, U = len(ys), 4, 2
    index[ys, xs] = np.arange(S)
    own = np.arange(S)
    moves = []
    for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0)):  # paper actions 1-4
        tx, ty = xs + dx, ys + dy
        inside = (tx >= 0) & (tx < W) & (ty >= 0) & (ty < H)
        target = np.where(inside, index[np.clip(ty, 0, H - 1), np.clip(tx, 0, W - 1)], -1)
        moves.append(np.where(target >= 0, target, own))
    local = np.stack(moves + [own], axis=1)  # (S, 5)
    succ = np.broadcast_to(local[:, None, :], (S, A, 5)).copy()
    goal_mask = np.zeros(S, dtype=bool)
    for ch in ("G", "R"):
        gy, gx = np.nonzero((grid == ch)[::-1])
        goal_mask[index[gy, gx]] = True
    windy = rng.random(S) < 0.2
    success = np.where(windy[None, :], rng.uniform(0.05, 0.95, (U, S)), 1.0)
    local_p = np.zeros((U, S, A, 5))
    for a in range(A):
        local_p[:, :, a, a] = success
        local_p[:, :, a, 4] = 1 - success
    rho = np.array([0.3, 0.7])
    values = np.array([-1.0, 0.0, 10.0])
    reward_law = np.zeros((U, S, A, 3))
    reward_law[..., 0] = 1.0
    reward_law[:, goal_mask] = [0.0, 1.0, 0.0]
    pay = rng.uniform(0, 1, (U,))
    enters = goal_mask[local[:, :4]] & ~goal_mask[:, None]  # (S, A): the intended move enters a goal
    law = np.stack([1 - pay, np.zeros(U), pay], axis=-1)  # (U, 3)
    reward_law[:, enters] = law[:, None, :]
    pi = rng.dirichlet(np.ones(A), size=(U, S)) * 0.8 + 0.05
    w = rho[:, None, None] * pi
    rj = np.einsum("usa,usaj->saj", w, reward_law)
    tj = np.einsum("usa,usak->sak", w, local_p)
    return {"succ": succ, "tj": tj, "rj": rj, "values": values, "size": size}


def pairs_per_state(p: dict):
    """Today's implementation: one ``reward_bounds`` / ``transition_bounds`` call per state."""
    succ, tj, rj, values = p["succ"], p["tj"], p["rj"], p["values"]
    S, A, K = succ.shape
    r_lo = np.empty((S, A))
    r_hi = np.empty((S, A))
    p_lo = np.empty((S, A, K))
    p_hi = np.empty((S, A, K))
    for s in range(S):
        # Merge duplicate successors (a blocked move stays) into one outcome per distinct state.
        distinct, inverse = np.unique(succ[s], return_inverse=True)
        joint = np.zeros((A, distinct.size))
        np.add.at(joint, (np.repeat(np.arange(A), K), inverse.ravel()), tj[s].ravel())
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
    return r_lo, r_hi, SuccessorIntervals(succ, p_lo, p_hi)


def pairs_batched(p: dict):
    """All states at once (:mod:`causalnav.bounds.batched`); duplicates merged onto their first slot."""
    succ, tj, rj, values = p["succ"], p["tj"], p["rj"], p["values"]
    local = succ[:, 0, :]  # every action lists the same successors here
    # first[s, k]: slot k holds the first occurrence of its state; inverse[s, k]: that first slot.
    inverse = (local[:, :, None] == local[:, None, :]).argmax(axis=2)
    first = inverse == np.arange(local.shape[1])
    onehot = (inverse[:, :, None] == np.arange(local.shape[1])).astype(float)  # (S, K, K)
    merged = np.einsum("sak,skj->saj", tj, onehot)
    p_lo, p_hi = transition_bounds_all(merged, valid=first, support="observed")
    r_lo, r_hi = reward_bounds_all(rj, values, support="observed")
    return r_lo, r_hi, SuccessorIntervals(succ, p_lo, p_hi)


def _gap(a, b) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(a, b))


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


IVI_OPTIONS = {
    "cached-vertex sweeps": dict(method="cached_vertex"),
    "Gauss-Seidel, colour classes": dict(method="gauss_seidel"),
    "policy iteration, sparse LU": dict(method="policy_iteration", solver="direct"),
    "policy iteration, BiCGSTAB": dict(method="policy_iteration", solver="iterative"),
}


def floor_batched(p: dict, floor: float):
    """The behaviour floor's bounds at every state at once (:func:`causalnav.bounds.batched.floor_bounds_all`)."""
    from causalnav.bounds.batched import _resolve_supports, floor_bounds_all

    local = p["succ"][:, 0, :]
    inverse = (local[:, :, None] == local[:, None, :]).argmax(axis=2)
    first = inverse == np.arange(local.shape[1])
    merged = np.einsum("sak,skj->saj", p["tj"], (inverse[:, :, None] == np.arange(local.shape[1])).astype(float))
    t_mask = _resolve_supports(merged, "observed", first)
    r_mask = _resolve_supports(p["rj"], "observed", None)
    return floor_bounds_all(p["rj"], p["values"], r_mask, merged, t_mask, floor), merged, r_mask, t_mask


def floor_per_state(p: dict, merged: np.ndarray, r_mask: np.ndarray, t_mask: np.ndarray, floor: float):
    """The same, one ``reward_bounds`` / ``transition_bounds`` call per state (the reference)."""
    S, A, K = merged.shape
    out = (np.empty((S, A)), np.empty((S, A)), np.empty((S, A, K)), np.empty((S, A, K)))
    for s in range(S):
        out[0][s], out[1][s] = reward_bounds(p["rj"][s], p["values"], support=r_mask[s], behaviour_floor=floor)
        out[2][s], out[3][s] = transition_bounds(merged[s], support=t_mask[s], behaviour_floor=floor)
    return out


def arena_bench(size: int, *, gamma: float, old: bool, options: bool, floor: float = 0.0) -> bool:
    """Time every option on one generated arena; True if every result equals today's to 1e-8."""
    t_build, prob = _timed(lambda: arena_problem(size))
    S, A, K = prob["succ"].shape
    print(f"generated {size}x{size} arena: {S:,} free cells, {S * A:,} state-action pairs, 2 contexts, gamma {gamma}")
    print(f"  building local observational joints (arrays): {t_build:7.2f} s")
    ok = True

    t_new, new = _timed(lambda: pairs_batched(prob))
    if old:
        t_old, ref_pairs = _timed(lambda: pairs_per_state(prob))
        gap = _gap((new[0], new[1], new[2].lo, new[2].hi), (ref_pairs[0], ref_pairs[1], ref_pairs[2].lo, ref_pairs[2].hi))
        ok &= gap <= EQUAL_TOL
        print(f"  all-pairs bounds, per-state loop (old)  {t_old:8.3f} s")
        print(f"  all-pairs bounds, batched               {t_new:8.3f} s   {t_old / t_new:6.1f}x faster   max |diff| {gap:.1e}")
    else:
        print(f"  all-pairs bounds, batched               {t_new:8.3f} s")
    r_lo, r_hi, kernel = new
    if floor:
        t_fb, (fb, merged, r_mask, t_mask) = _timed(lambda: floor_batched(prob, floor))
        line = f"  behaviour floor {floor:g}, batched        {t_fb:8.3f} s"
        if old:
            t_fl, fl = _timed(lambda: floor_per_state(prob, merged, r_mask, t_mask, floor))
            gap = _gap(fb, fl)
            ok &= gap <= EQUAL_TOL
            line += f"   per-state loop {t_fl:.3f} s, {t_fl / t_fb:.1f}x   max |diff| {gap:.1e}"
        print(line)

    t_pi, fast = _timed(lambda: interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma))
    ref = None
    t_ref = None
    if old:
        t_ref, ref = _timed(lambda: interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma, method="value_iteration"))
        print(f"  IVI, plain sweeps (old)              {t_ref:8.3f} s   ({ref.iterations} sweeps)")
    runs = {"default (method auto)": (t_pi, fast)}
    if options:
        for name, kw in IVI_OPTIONS.items():
            runs[name] = _timed(lambda kw=kw: interval_value_iteration(r_lo, r_hi, kernel, kernel, gamma, **kw))
    base = ref if ref is not None else fast
    for name, (t, vb) in runs.items():
        gap = _gap((vb.V_lo, vb.V_hi, vb.Q_lo, vb.Q_hi), (base.V_lo, base.V_hi, base.Q_lo, base.Q_hi))
        ok &= gap <= EQUAL_TOL
        ratio = f"{t_ref / t:6.1f}x faster" if t_ref else ""
        vs = "old" if ref is not None else "default"
        print(f"  IVI, {name:<30} {t:8.3f} s   {ratio:>13}   ({vb.iterations} steps)   max |diff| vs {vs} {gap:.1e}")
    total = t_new + t_pi
    line = f"  bounds + IVI, fast path: {total:7.3f} s"
    if old:
        line += f" (old: {t_old + t_ref:.2f} s, {(t_old + t_ref) / total:.1f}x)"
    print(line + f"; kernel memory {(kernel.succ.nbytes + kernel.lo.nbytes + kernel.hi.nbytes) / 1e6:,.0f} MB "
          f"(dense would be {S * A * S * 8 * 2 / 1e9:,.0f} GB)")
    print(f"  equal to {'today' if old else 'the default'} within {EQUAL_TOL:g}: {'yes' if ok else 'NO'}")
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-lp", action="store_true", help="skip the closed form vs LP comparison")
    ap.add_argument("--size", type=int, default=100, help="edge of the arena compared against today's implementation (0: skip)")
    ap.add_argument("--gamma", type=float, default=0.95)
    ap.add_argument("--large", type=int, default=0, help="edge of a large arena to time (1000: 10^6 cells); 0: none")
    ap.add_argument("--large-options", action="store_true", help="also time every IVI option on the large arena")
    ap.add_argument("--large-reference", action="store_true", help="also run today's implementation on the large arena (slow)")
    ap.add_argument("--floor", type=float, default=0.0,
                    help="also time the behaviour floor's bounds (the generated demonstrator plays every action >= 0.05)")
    args = ap.parse_args(argv)
    ok = True
    if not args.skip_lp:
        closed_form_vs_lp()
    if args.size:
        ok &= arena_bench(args.size, gamma=args.gamma, old=True, options=True, floor=args.floor)
    if args.large:
        ok &= arena_bench(args.large, gamma=args.gamma, old=args.large_reference, options=args.large_options, floor=args.floor)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kilobytes on Linux
    print(f"peak resident memory of this process: {peak:.2f} GB")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
