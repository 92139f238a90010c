"""Wall-clock of the default ``causalnav reproduce`` (both paper scenarios, the configs' trials and episodes).

Usage: ``python benchmarks/bench_reproduce.py [--workers N] [--trials N] [--out DIR]``.
Prints the seconds taken and the per-method summary; the issue's budget is 2 minutes on 2 cores.
Not part of the test run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--trials", type=int, default=None, help="override the configs' trials (default: as shipped)")
    p.add_argument("--out", default=None, help="run folder (default: a fresh temporary folder, so nothing is resumed)")
    args = p.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="bench-reproduce-")
    cmd = [sys.executable, "-m", "causalnav.cli", "reproduce", "--workers", str(args.workers), "--out", out, "--no-progress"]
    if args.trials:
        cmd += ["--trials", str(args.trials)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    print(proc.stdout, end="")
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
        return proc.returncode
    print(f"causalnav reproduce ({os.cpu_count()} cores, --workers {args.workers}"
          f"{', --trials ' + str(args.trials) if args.trials else ''}): {elapsed:.1f} s wall-clock (budget 120 s); output in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
