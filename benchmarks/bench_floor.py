"""Benchmark of the behaviour-floor bounds (not part of the test run).

The closed form of :mod:`causalnav.bounds.floor` against the full response-type LP (scipy
HiGHS) it reduces, on every state of the paper's two scenarios at the shipped floor 0.1:
time per state for each, the time ratio and the largest disagreement.

Run: ``python benchmarks/bench_floor.py``
"""

from __future__ import annotations

import time

import numpy as np

from causalnav.bounds import reward_bounds, transition_bounds
from causalnav.bounds.floor import type_lp_reward_bounds, type_lp_transition_bounds
from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.config import load_run_config


def main() -> None:
    instances = []
    for name in ("paper-reward-floor", "paper-transition-floor"):
        res = compute_bounds(load_run_config(name))
        d = res.data
        instances += [(d.reward_joint[s], d.transition_joint[s], d.reward_values) for s in range(d.n_states)]
    f = 0.1
    t = time.perf_counter()
    cf = [(reward_bounds(rj, v, support="observed", behaviour_floor=f), transition_bounds(tj, support="observed", behaviour_floor=f))
          for rj, tj, v in instances]
    t_cf = time.perf_counter() - t
    t = time.perf_counter()
    lp = [(type_lp_reward_bounds(rj, v, support="observed", behaviour_floor=f), type_lp_transition_bounds(tj, support="observed", behaviour_floor=f))
          for rj, tj, v in instances]
    t_lp = time.perf_counter() - t
    gap = max(float(np.abs(np.subtract(a, b)).max()) for x, y in zip(cf, lp) for a, b in zip(x, y))
    n = len(instances)
    print(f"{n} states at f = {f}: closed form {1e3 * t_cf / n:.3f} ms/state, type LP {1e3 * t_lp / n:.1f} ms/state "
          f"(x{t_lp / t_cf:.0f}); largest difference {gap:.2e}")


if __name__ == "__main__":
    main()
