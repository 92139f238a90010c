"""What pooling the payouts of a cell buys (bounds.reward_by_entered_cell): the start state's value interval in the four
shipped scenarios, with and without the pooling and the demonstrator's behaviour floor ``f = 0.1``.

The paper scenarios use their exact joints, the MuJoCo configs their tabular stand-in for the simulator (the Monte
Carlo lifted model and the finite-sample bounds, ``delta = 0.05``, from the simulator's demonstrator records), as
``causalnav reproduce`` and ``causalnav run --tune`` do. Each row also says whether ``V*(s0)`` lies inside, and, for
the pooled bounds, how many pairs the pooling narrowed.

Run: ``python benchmarks/pooled_payouts.py [--configs ...] [--plot docs/pooled-payouts.png]`` (about a minute on 2 cores;
each MuJoCo config collects its simulator records once per setting). Bad configs or a bad ``--plot`` path are
refused before any work.
"""

from __future__ import annotations

import argparse
import dataclasses

from causalnav import argcheck
from causalnav.bounds import pool_entry_rewards
from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.config import load_run_config
from causalnav.experiments.sim_stages import stand_in_bounds

SETTINGS = (("shipped", 0.0, False), ("pooled", 0.0, True), ("floor 0.1", 0.1, False), ("floor 0.1 and pooled", 0.1, True))


def bounds_of(name: str, floor: float, pooled: bool):
    """The bounds stage of config ``name`` with the floor and the pooling set as given."""
    base = load_run_config(name)
    cfg = dataclasses.replace(base, bounds=dataclasses.replace(base.bounds, behaviour_floor=floor, reward_by_entered_cell=pooled))
    return compute_bounds(cfg) if cfg.mujoco is None else stand_in_bounds(cfg, name)[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", default=["paper-reward", "paper-transition", "mujoco-wind", "mujoco-lighting"])
    p.add_argument("--plot", default=None, help="also draw the intervals as a PNG here")
    args = p.parse_args()
    try:  # the inputs checked before minutes of work: every config loads, the figure's folder is writable
        for name in args.configs:
            load_run_config(name)
        argcheck.out_file(args.plot, flag="--plot", example="pooled-payouts.png")
    except (ConfigError, UserError) as exc:
        p.error(str(exc))
    rows = []
    print("| config | `V*(s0)` | " + " | ".join(label for label, _, _ in SETTINGS) + " | pairs narrowed (f = 0 / 0.1) |")
    print("| --- | ---: |" + " --- |" * len(SETTINGS) + " ---: |")
    for name in args.configs:
        cells, narrowed, intervals = [], [], []
        stage = {(floor, pooled): bounds_of(name, floor, pooled) for _, floor, pooled in SETTINGS}
        for label, floor, pooled in SETTINGS:
            b = stage[floor, pooled]
            s0 = b.scenario.start_state
            v_star = float(b.optimum.V[s0])
            lo, hi = float(b.values.V_lo[s0]), float(b.values.V_hi[s0])
            inside = "" if lo - 1e-9 <= v_star <= hi + 1e-9 else " (V* OUTSIDE)"
            cells.append(f"[{lo:.4f}, {hi:.4f}]{inside}")
            intervals.append((label, lo, hi))
            if pooled:  # the pairs it narrowed, counted against the same floor's unpooled intervals
                plain = stage[floor, False].intervals
                again = pool_entry_rewards(plain.r_lo, plain.r_hi, plain.p_lo, terminal=b.scenario.model.absorbing)
                narrowed.append(str(int(again.narrowed.sum())))
        print(f"| {name} | {v_star:.4f} | " + " | ".join(cells) + f" | {' / '.join(narrowed)} |", flush=True)
        rows.append({"config": name, "v_star": v_star, "intervals": intervals})
    if args.plot:
        from causalnav.experiments.plots import plot_start_intervals

        plot_start_intervals(args.plot, rows, title="The start state's value interval: as shipped, payouts pooled by the cell "
                                                    "entered, the behaviour floor, both")
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
