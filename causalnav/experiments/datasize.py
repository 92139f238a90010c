"""``causalnav datasize CONFIG``: how much data do I need? Bound width and coverage against dataset size.

For each dataset size ``n`` (records drawn from the config's demonstrator as independent
``(state, context)`` samples, the setting in which the bounds' guarantees hold), and a few
seeded repeats per size, the bounds stage is run twice: plug-in (``delta`` absent) and
finite-sample (``--delta``). Recorded per run:

- the value interval ``[V_lo(s0), V_hi(s0)]`` at the start state and its width, beside the
  exact interval (the bounds from the exact observational distribution);
- the coverage of the per-pair intervals: the fraction of non-terminal ``(s, a)`` whose
  reward and transition intervals contain the true interventional ``E[r | s, do(a)]`` and
  ``P(. | s, do(a))`` of the config's model (ground truth).

Writes ``datasize.csv`` (one row per size, repeat and kind) and ``datasize.png`` (width and
coverage against n, log scale, the exact width as a line).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from causalnav import argcheck
from causalnav.atomicio import atomic_write_text
from causalnav.bounds.floor import InfeasibleFloorError
from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments import seeds
from causalnav.experiments.arguments import (
    add_config_argument,
    add_dataset_reading_arguments,
    behaviour_floor_override,
    configs_of,
    dataset_reading,
    progress_bar,
    run_dir,
)
from causalnav.experiments.bounds_stage import bounds_from_data, compute_bounds, records_data
from causalnav.experiments.config import RunConfig, config_name, load_run_config
from causalnav.experiments.plots import plot_datasize
from causalnav.tabular.demonstrator import collect, demonstrator_policy
from causalnav.tabular.model import ContextualMDP
from causalnav.tabular.scenario import build_model

DEFAULT_SIZES = (100, 300, 1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)


def interventional_truth(model: ContextualMDP) -> tuple[np.ndarray, np.ndarray]:
    """``E[r | s, do(a)]`` shape (S, A) and ``P(s' | s, do(a))`` shape (S, A, S) under the context prior."""
    r = np.einsum("u,usa->sa", model.rho, model.expected_reward())
    P = np.einsum("u,usat->sat", model.rho, model.P)
    return r, P


def coverage(result, model: ContextualMDP, tol: float = 1e-9) -> float:
    """Fraction of non-terminal pairs whose reward and transition intervals both contain the truth."""
    r, P = interventional_truth(model)
    iv = result.intervals
    ok_r = (iv.r_lo - tol <= r) & (r <= iv.r_hi + tol)
    ok_p = ((iv.p_lo - tol <= P) & (P <= iv.p_hi + tol)).all(axis=2)
    live = ~model.absorbing
    return float((ok_r & ok_p)[live].mean())


def _bounded_rows(config: RunConfig, scenario, policy, data, *, n: int, repeat: int, delta: float,
                  reference: tuple[float, float], truth: ContextualMDP | None) -> list[dict[str, Any]]:
    """One dataset bounded plug-in and finite-sample: two rows, with the coverage of the truth when it is known."""
    s0 = scenario.start_state
    rows = []
    for kind, d in (("plug-in", None), ("finite-sample", delta)):
        cfg = dataclasses.replace(config, bounds=dataclasses.replace(config.bounds, data="sampled", delta=d))
        row = {"n": int(n), "repeat": repeat, "kind": kind, "delta": d, "exact_V_lo": reference[0], "exact_V_hi": reference[1],
               "floor_contradicted": False}
        try:
            res = bounds_from_data(cfg, scenario, policy, data)
        except ConfigError as exc:
            if not isinstance(exc.__cause__, InfeasibleFloorError):
                raise
            # Sampled frequencies fall below a true floor all the time (plug-in), or with probability at most
            # delta (finite-sample): a row without bounds, counted, not the end of the job.
            rows.append({**row, "V_lo": float("nan"), "V_hi": float("nan"), "width": float("nan"),
                         "coverage": float("nan"), "floor_contradicted": True})
            continue
        lo, hi = float(res.values.V_lo[s0]), float(res.values.V_hi[s0])
        rows.append({**row, "V_lo": lo, "V_hi": hi, "width": hi - lo,
                     "coverage": coverage(res, truth) if truth is not None else float("nan")})
    return rows


def measure(config: RunConfig, sizes: Sequence[int], *, repeats: int, delta: float, seed: int,
            progress: Callable[[], None] | None = None) -> tuple[list[dict[str, Any]], tuple[float, float]]:
    """Rows ``{n, repeat, kind, V_lo, V_hi, width, coverage}`` and the exact interval at the start state."""
    scenario = build_model(config.scenario)
    policy = demonstrator_policy(scenario, config.demonstrator)
    m, s0 = scenario.model, scenario.start_state
    # The exact bounds of the same support, from the exact observational distribution.
    exact = compute_bounds(dataclasses.replace(config, bounds=dataclasses.replace(config.bounds, data="exact", delta=None)))
    exact_iv = (float(exact.values.V_lo[s0]), float(exact.values.V_hi[s0]))
    rows = []
    for n in sizes:
        for k in range(repeats):
            rng = np.random.default_rng([seed, seeds.DATASIZE, int(n), k])
            # Independent (state, context) draws in batches of `length`: n records in all.
            length = min(int(n), 100)
            recs = collect(scenario, policy, episodes=-(-int(n) // length), episode_length=length, rng=rng, mode="independent")
            data = records_data(recs, m, outcomes=config.bounds.couple_outcomes, take=slice(None, int(n)))
            rows += _bounded_rows(config, scenario, policy, data, n=n, repeat=k, delta=delta, reference=exact_iv, truth=m)
            if progress is not None:
                progress()
    return rows, exact_iv


def measure_dataset(config: RunConfig, scenario, recs, sizes: Sequence[int], *, repeats: int, delta: float, seed: int,
                    progress: Callable[[], None] | None = None) -> tuple[list[dict[str, Any]], tuple[float, float], str]:
    """The same rows from the user's own records: random subsets of ``n`` of them (without replacement), beside all of them.

    There is no ground truth, so no coverage; the reference interval is the plug-in bounds of every record (the
    finite-sample ones where a behaviour floor leaves the plug-in frequencies without bounds), and how fast the
    subsets' intervals approach it says whether more data would still narrow the bounds.

    Args:
        recs: the dataset's records (:class:`causalnav.tabular.demonstrator.Transitions`, N records).
        sizes: subset sizes, each at most N; the whole dataset is one row of its own (``repeat`` 0).

    Returns:
        The rows (``exact_V_lo`` / ``exact_V_hi`` hold the reference's ends), the reference interval and its kind.

    Raises:
        UserError: the behaviour floor leaves the whole dataset without bounds of either kind.
    """
    policy = demonstrator_policy(scenario, config.demonstrator)
    m = scenario.model
    N = len(recs)

    outcomes = config.bounds.couple_outcomes
    whole = _bounded_rows(config, scenario, policy, records_data(recs, m, outcomes=outcomes), n=N, repeat=0, delta=delta,
                          reference=(float("nan"), float("nan")), truth=None)
    usable = [r for r in whole if not r["floor_contradicted"]]
    if not usable:
        raise UserError(f"the behaviour floor {config.bounds.behaviour_floor} is contradicted by the whole dataset, plug-in and "
                        f"finite-sample (delta {delta}): lower --behaviour-floor (causalnav bounds names the state and action)")
    reference = (usable[0]["V_lo"], usable[0]["V_hi"])
    rows = []
    for n in sizes:
        if n >= N:
            continue
        for k in range(repeats):
            rng = np.random.default_rng([seed, seeds.DATASIZE_SUBSET, int(n), k])
            idx = np.sort(rng.choice(N, size=int(n), replace=False))
            rows += _bounded_rows(config, scenario, policy, records_data(recs, m, outcomes=outcomes, take=idx), n=n, repeat=k, delta=delta, reference=reference, truth=None)
            if progress is not None:
                progress()
    rows += [{**r, "exact_V_lo": reference[0], "exact_V_hi": reference[1]} for r in whole]
    return rows, reference, usable[0]["kind"]


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    cols = ["n", "repeat", "kind", "delta", "V_lo", "V_hi", "width", "coverage", "exact_V_lo", "exact_V_hi", "floor_contradicted"]

    def cell(v: Any) -> str:
        if v is None or (isinstance(v, float) and np.isnan(v)):
            return ""  # no value: no delta (plug-in), or no bounds (a contradicted behaviour floor)
        return str(int(v)) if isinstance(v, bool) else (f"{v:.6g}" if isinstance(v, float) else str(v))

    lines = [",".join(cols)] + [",".join(cell(r[c]) for c in cols) for r in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("datasize", help="how much data do I need: bound width and coverage against dataset size (CSV and plot)",
                       description=__doc__.split("\n\n")[0])
    add_config_argument(p, multiple=False)
    p.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES), help="dataset sizes in records (default 1e2 to 1e6)")
    p.add_argument("--repeats", type=int, default=3, help="seeded datasets per size (default 3)")
    p.add_argument("--delta", default="0.05", help="the finite-sample curve's level, in (0, 1) (default 0.05); the plug-in "
                   "curve is always drawn beside it")
    p.add_argument("--seed", type=int, default=None, help="root seed, >= 0 (default: the config's seed)")
    p.add_argument("--support", choices=("observed", "global"), default=None,
                   help="outcomes allowed under do(a) (default: the config's bounds.support); 'observed' assumes "
                        "nothing possible went unseen, which small datasets break")
    p.add_argument("--behaviour-floor", default=None, metavar="F",
                   help="known least probability of every action under every context (default: the config's "
                        "bounds.behaviour_floor); a dataset whose frequencies contradict it gets no bounds, and is counted")
    p.add_argument("--dataset", default=None,
                   help="your own records (a CSV or a Minari dataset, as for causalnav bounds) instead of the config's demonstrator: "
                        "random subsets of each size beside the whole dataset (no ground truth, so no coverage)")
    add_dataset_reading_arguments(p, with_dataset=True)
    p.add_argument("--out", type=Path, help="output folder (default: runs/out/datasize-<config>-<timestamp>/); a folder of a run with other inputs first keeps its files in superseded/<time>/")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    (name,) = configs_of(args)
    level = argcheck.delta(args.delta)
    if level == "none":
        raise UserError("--delta none: datasize always draws the plug-in curve, beside a finite-sample one whose level "
                        "--delta sets; give a level in (0, 1), such as 0.05")
    args.delta = level
    if args.repeats < 1 or any(n < 1 for n in args.sizes):
        raise UserError("--repeats and every --sizes value must be positive whole numbers")
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed must be a whole number >= 0, got {args.seed}")
    reading = dataset_reading(args)
    config = load_run_config(name)
    if args.support is not None:
        config = dataclasses.replace(config, bounds=dataclasses.replace(config.bounds, support=args.support))
    if args.behaviour_floor is not None:
        config = behaviour_floor_override(config, args.behaviour_floor)
    from causalnav.configio import to_dict
    from causalnav.experiments.runfolder import claim_run_folder
    from causalnav.experiments.runlock import run_lock

    seed = config.seed if args.seed is None else args.seed
    inputs: dict[str, Any] = {"config": to_dict(config), "sizes": sorted(args.sizes), "repeats": args.repeats, "delta": args.delta,
                              "seed": seed}
    recs = None
    if args.dataset is not None:
        from causalnav.experiments import dataset_io

        scenario = build_model(config.scenario)
        recs = dataset_io.load_records(args.dataset, config, scenario, **reading).records
        for text in dataset_io.plausibility_warnings(config, scenario, recs):
            print(f"causalnav datasize: warning: {text}", file=sys.stderr)
        sizes = sorted(n for n in set(args.sizes) if n < len(recs))
        if not sizes:
            raise UserError(f"--sizes: every size is at least the dataset's {len(recs)} records; give smaller ones (subsets of it)")
        left_out = sorted(n for n in set(args.sizes) if n >= len(recs))
        if left_out:
            print(f"causalnav datasize: note: size(s) {', '.join(map(str, left_out))} are not below the dataset's {len(recs)} records "
                  "and are left out; the whole file is the reference curve", file=sys.stderr)
        # The records themselves are the input: a changed file is another run.
        inputs["dataset"] = {"name": args.dataset, "records": len(recs), "sha256": dataset_io.records_digest(recs)}
    else:
        if config.mujoco is not None:
            # Its draws would come from the [scenario] slips, which a MuJoCo config keeps for comparison only.
            raise UserError(f"{config_name(name)}: datasize draws its datasets from a tabular model, and a MuJoCo config's "
                            "[scenario] slips are not the simulator's dynamics; give the simulator's own records with "
                            "--dataset (the dataset.csv of `causalnav run`), or a tabular config")
        sizes = sorted(args.sizes)
    out = run_dir(f"datasize-{config_name(name)}", args.out)  # after every check, so a refused run makes no folder
    with run_lock(out):  # one run per folder, as for the other commands
        claim_run_folder(out, command="datasize", studies=[config_name(name)], inputs=inputs)
        bar = progress_bar("datasize", len(sizes) * args.repeats, show=not args.no_progress, unit="dataset")
        if recs is None:
            rows, exact = measure(config, sizes, repeats=args.repeats, delta=args.delta, seed=seed, progress=bar.update)
            what, reference = "independent samples", "exact"
        else:
            rows, exact, kind = measure_dataset(config, scenario, recs, sizes, repeats=args.repeats, delta=args.delta, seed=seed,
                                                progress=bar.update)
            what, reference = f"random subsets of {args.dataset}", f"all {len(recs)} records, {kind}"
        bar.close()
        write_csv(out / "datasize.csv", rows)
        plot_datasize(out / "datasize.png", rows, exact, reference=reference,
                      title=f"{config_name(name)}: how much data the bounds need ({config.bounds.support} support, {what})")
    for kind in ("plug-in", "finite-sample"):
        for n in sorted({r["n"] for r in rows}):
            everyone = [r for r in rows if r["kind"] == kind and r["n"] == n]
            rs = [r for r in everyone if not r["floor_contradicted"]]
            note = (f"; the behaviour floor {config.bounds.behaviour_floor} was contradicted by {len(everyone) - len(rs)} of "
                    f"{len(everyone)} datasets" if len(rs) < len(everyone) else "")
            if not rs:
                print(f"{kind:>13} n={n:>8}: no bounds{note}")
                continue
            whole = recs is not None and n == len(recs)
            of = f"median of {len(rs)} datasets" if len(rs) > 1 else ("every record" if whole else "1 dataset")
            beside = "" if whole else f"; {reference} [{exact[0]:.3f}, {exact[1]:.3f}]"
            cover = "" if recs is not None else f", coverage {np.mean([r['coverage'] for r in rs]):.3f}"
            print(f"{kind:>13} n={n:>8}: V*(s0) in [{np.median([r['V_lo'] for r in rs]):8.3f}, {np.median([r['V_hi'] for r in rs]):8.3f}] "
                  f"({of}{beside}){cover}{note}")
    print(f"wrote {out / 'datasize.csv'} and {out / 'datasize.png'}")
    return 0
