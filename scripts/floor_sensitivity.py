"""The start state's value-interval width against the behaviour floor f, in the paper scenarios and the MuJoCo configs.

Writes ``docs/floor-sensitivity.png`` and ``docs/floor-sensitivity.csv`` and prints, per
scenario, the interval at f = 0, at f = epsilon / A = 0.075 and at the shipped
demonstrator's floor 0.1 (epsilon = 0.3 split over the three other actions).

The same study as ``causalnav floor-sensitivity`` (which also takes your own dataset), writing into ``docs/``.

Run: ``python scripts/floor_sensitivity.py`` (about a minute on 2 cores the first time: the
MuJoCo configs need the simulator's Monte Carlo lifted model and demonstrator dataset,
which are kept in ``--work`` and reused).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from causalnav.experiments.floor_sensitivity import MARKS, mujoco_inputs, report, sweep, tabular_inputs, write_csv
from causalnav.experiments.plots import plot_floor_sensitivity

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tabular", nargs="*", default=["paper-reward", "paper-transition"], help="tabular configs (exact or sampled data, per the config)")
    p.add_argument("--mujoco", nargs="*", default=["mujoco-wind", "mujoco-lighting"], help="MuJoCo configs (simulator data)")
    p.add_argument("--work", type=Path, default=ROOT / "runs" / "out" / "floor-sensitivity", help="folder for the simulator's data (reused)")
    p.add_argument("--png", type=Path, default=ROOT / "docs" / "floor-sensitivity.png")
    p.add_argument("--csv", type=Path, default=ROOT / "docs" / "floor-sensitivity.csv")
    args = p.parse_args(argv)
    inputs = [tabular_inputs(name) for name in args.tabular]
    inputs += [mujoco_inputs(name, args.work / name) for name in args.mujoco]
    points = [pt for inp in inputs for pt in sweep(inp)]
    write_csv(args.csv, points)
    plot_floor_sensitivity(args.png, points, marks=MARKS)
    for line in report(points):
        print(line)
    print(f"wrote {args.png} and {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
