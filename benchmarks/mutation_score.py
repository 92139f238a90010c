"""The mutation score of the core from mutmut's result files (``mutants/**/*.meta``), and the sample to run.

Used by ``benchmarks/mutation.sh``; not part of the test run.

The core: every function of ``causalnav/bounds``, ``causalnav/agents``, ``causalnav/tabular``
and ``causalnav/sim/discretise.py``, and the trial runner ``causalnav/experiments/trials.py``
(seeds, fingerprint, resume, atomic files, backends); mutmut also mutates
``causalnav/experiments/scoring.py`` (see pyproject's ``[tool.mutmut]``), which is not scored.

The sample: the core's mutants sorted by name (module, function, mutant number as an
integer), then every ``k``-th one starting with the first; the trial runner's mutants are
sampled the same way on their own. The same rule before and after
a change of tests gives comparable samples; a change of the code renumbers the mutants of
the functions it touches.

Score: ``killed / (killed + survived)`` over the sampled mutants that mutmut ran, a timeout
counting as killed and "no tests" (no selected test calls the function) as survived. Mutants
listed in ``benchmarks/mutation_equivalent.txt`` (one name per line, ``#`` comments: the
reason) are reported apart and left out of the denominator.

Usage::

    python benchmarks/mutation_score.py sample --every 10 [--pending | --survivors]   # names, one per line
    python benchmarks/mutation_score.py score --every 10 [--json out.json] [--recheck OTHER_CHECKOUT ...]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTANTS = ROOT / "mutants"
EQUIVALENT = ROOT / "benchmarks" / "mutation_equivalent.txt"

CORE_MODULES = ("causalnav.bounds.", "causalnav.agents.", "causalnav.tabular.", "causalnav.sim.discretise.")
# The trial runner moved out of reproduce.py into its own module (issue 7).
TRIAL_RUNNER = ("causalnav.experiments.trials.",)

KILLED = {1, 3, 36, -24, 24, 152, 255, -11, -9}  # killed, pytest internal error, timeouts, crashes
SURVIVED = {0, 5, 33}  # survived, no tests


def is_core(name: str) -> bool:
    return name.startswith(CORE_MODULES) or name.startswith(TRIAL_RUNNER)


def _key(name: str) -> tuple[str, int]:
    stem, _, num = name.rpartition("__mutmut_")
    return stem, int(num)


def load_results(mutants: Path = MUTANTS) -> dict[str, int | None]:
    """Mutant name -> mutmut exit code (None: not run), over the core."""
    out: dict[str, int | None] = {}
    for meta in mutants.rglob("*.py.meta"):
        data = json.loads(meta.read_text())
        for name, code in data["exit_code_by_key"].items():
            if is_core(name):
                out[name] = code
    if not out:
        sys.exit("mutation_score: no mutants under mutants/; run benchmarks/mutation.sh first")
    return out


def sample(names, every: int) -> list[str]:
    """Every ``every``-th mutant by name, the trial runner's drawn apart: so that adding it to the
    core (it moved to its own module) left the sample of the other modules as it was."""
    names = list(names)
    runner = [n for n in names if n.startswith(TRIAL_RUNNER)]
    rest = [n for n in names if not n.startswith(TRIAL_RUNNER)]
    return sorted(rest, key=_key)[::every] + sorted(runner, key=_key)[::every]


def load_equivalent() -> dict[str, str]:
    """Mutant name -> the reason it is equivalent (the comment block above it)."""
    reasons: dict[str, str] = {}
    if not EQUIVALENT.is_file():
        return reasons
    why: list[str] = []
    for line in EQUIVALENT.read_text().splitlines():
        line = line.strip()
        if not line:
            why = []
        elif line.startswith("#"):
            why.append(line.lstrip("# "))
        else:
            reasons[line] = " ".join(why)
    return reasons


def module_of(name: str) -> str:
    stem = _key(name)[0]
    return re.sub(r"\.x(ǁ[^ǁ]+ǁ|_).*$", "", stem)


def merged_results(rechecks: list[Path]) -> dict[str, int | None]:
    """This checkout's verdicts, each replaced by that of a later recheck folder that ran the mutant.

    A recheck is a fresh mutmut run (its own ``mutants/`` and call statistics) of the mutants
    without a kill, after tests were added: a test added can only kill more, and a fresh run
    also sees tests that the first run's statistics do not know.
    """
    results = load_results()
    for folder in rechecks:
        where = folder / "mutants" if (folder / "mutants").is_dir() else folder
        if not any(where.rglob("*.py.meta")):
            sys.exit(f"mutation_score: --recheck {folder}: no mutmut results there (give a checkout where mutmut ran, or its mutants/)")
        for name, code in load_results(where).items():
            if code is not None and name in results:
                results[name] = code
    return results


def score(every: int, rechecks: list[Path] | None = None) -> dict:
    results = merged_results(rechecks or [])
    picked = sample(results, every)
    equivalent = load_equivalent()
    per_module: dict[str, Counter] = defaultdict(Counter)
    survivors, not_run = [], []
    for name in picked:
        code = results[name]
        mod = module_of(name)
        if code is None:
            not_run.append(name)
            per_module[mod]["not run"] += 1
        elif name in equivalent:
            per_module[mod]["equivalent"] += 1
        elif code in KILLED:
            per_module[mod]["killed"] += 1
        elif code in SURVIVED:
            per_module[mod]["survived"] += 1
            survivors.append(name)
        else:
            per_module[mod]["other"] += 1
            survivors.append(name)
    total = Counter()
    for c in per_module.values():
        total.update(c)
    scored = total["killed"] + total["survived"] + total["other"]
    return {
        "every": every,
        "core_mutants": len(results),
        "sampled": len(picked),
        "totals": dict(total),
        "score": total["killed"] / scored if scored else None,
        "per_module": {m: dict(c) for m, c in sorted(per_module.items())},
        "survivors": survivors,
        "equivalent": {n: equivalent[n] for n in picked if n in equivalent},
        "not_run": not_run,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("sample", "score"))
    p.add_argument("--every", type=int, default=10, help="score every k-th core mutant (default 10; 1 = all)")
    p.add_argument("--json", type=Path, help="also write the score report as JSON")
    p.add_argument("--pending", action="store_true", help="sample: only the mutants without a verdict yet")
    p.add_argument("--survivors", action="store_true", help="sample: only the mutants that survived (to retest after adding tests)")
    p.add_argument("--recheck", type=Path, action="append", default=[],
                   help="score: a checkout (or its mutants/) of a fresh mutmut run of some sampled mutants; its verdicts replace these (repeatable)")
    args = p.parse_args()
    if args.every < 1:
        p.error("--every must be a positive whole number")
    if args.what == "sample":
        results = load_results()
        equivalent = load_equivalent()
        names = [n for n in sample(results, args.every)
                 if (not args.pending or results[n] is None)
                 and (not args.survivors or (results[n] is not None and results[n] not in KILLED and n not in equivalent))]
        print("\n".join(names))
        return 0
    rep = score(args.every, args.recheck)
    if args.json:
        args.json.write_text(json.dumps(rep, indent=2) + "\n")
    print(f"core mutants: {rep['core_mutants']}; sampled every {rep['every']}: {rep['sampled']}")
    print(f"{'module':<40} {'killed':>7} {'survived':>9} {'equiv.':>7} {'not run':>8}")
    for m, c in rep["per_module"].items():
        print(f"{m:<40} {c.get('killed', 0):>7} {c.get('survived', 0) + c.get('other', 0):>9} {c.get('equivalent', 0):>7} {c.get('not run', 0):>8}")
    t = rep["totals"]
    print(f"{'total':<40} {t.get('killed', 0):>7} {t.get('survived', 0) + t.get('other', 0):>9} {t.get('equivalent', 0):>7} {t.get('not run', 0):>8}")
    if rep["score"] is not None:
        print(f"mutation score (killed / non-equivalent): {100 * rep['score']:.1f}%")
    if rep["survivors"]:
        print("surviving mutants (show one with: mutmut show NAME):")
        for n in rep["survivors"]:
            print(f"  {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
