"""Join a real Ray cluster two ways and check the results against the local backend (a check, not a test).

The test suite runs the Ray backend on a Ray instance of its own (``tests/test_ray_backend.py``).
This script covers what that cannot: joining a cluster started by ``ray start --head``, once from
one of its nodes (``--address auto``) and once through Ray Client (``--address ray://HOST:PORT``),
the way a user with a cluster runs ``causalnav``. It starts a head on this machine, runs the same
small ``causalnav reproduce`` three times (local, ``auto``, ``ray://``), stops the head, and
compares every trial array, ``curves.csv`` and ``summary.json``: they must be identical.

Two things it does on purpose, both measured with Ray 2.60 on this sandbox:

- the head's runtime-env agent gets a fixed port (``--runtime-env-agent-port``): with the
  automatic choice the client server was handed port 0 and could not start its per-client
  server, and every Ray Client connection timed out;
- the Ray Client run gets ``RAY_AUTH_MODE=token`` and the head's token: ``ray start`` turns token
  authentication on, and a client that sends no token only times out (``RAY_AUTH_TOKEN`` alone
  is not sent).

Usage::

    python benchmarks/ray_cluster.py [--out DIR] [--trials 2] [--episodes 100]

Exit 0 when all three runs agree, 1 when they differ, 2 when the cluster cannot be set up
(for instance a Ray already running here: stop it with ``ray stop``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GCS_PORT, CLIENT_PORT, AGENT_PORT = 6390, 10001, 52400  # the client port is Ray's default (its worker ports start at 10002)


def _bin(name: str) -> str:
    """The console script ``name`` next to this interpreter (the same environment as the causalnav under test)."""
    here = Path(sys.executable).parent / name
    return str(here) if here.exists() else name


def _reproduce(out: Path, trials: int, episodes: int, extra: list[str], env: dict[str, str]) -> float:
    cmd = [_bin("causalnav"), "reproduce", "--trials", str(trials), "--episodes", str(episodes), "--out", str(out), *extra]
    t = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[1:])} exited {done.returncode}:\n{done.stderr.strip()[-2000:]}")
    return time.perf_counter() - t


def differences(a: Path, b: Path) -> list[str]:
    """What differs between two ``reproduce`` folders: trial arrays, ``curves.csv``, ``summary.json``; empty when identical."""
    out = []
    files_a = sorted(p.relative_to(a) for p in a.glob("trials/*/*/*.npz"))
    files_b = sorted(p.relative_to(b) for p in b.glob("trials/*/*/*.npz"))
    if files_a != files_b:
        out.append(f"trial files: {len(files_a)} against {len(files_b)}")
    for rel in set(files_a) & set(files_b):
        x, y = np.load(a / rel), np.load(b / rel)
        if set(x.files) != set(y.files) or any(not np.array_equal(x[k], y[k]) for k in x.files):
            out.append(f"{rel}: arrays differ")
    if (a / "curves.csv").read_bytes() != (b / "curves.csv").read_bytes():
        out.append("curves.csv differs")
    if json.loads((a / "summary.json").read_text()) != json.loads((b / "summary.json").read_text()):
        out.append("summary.json differs")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=None, help="folder for the three runs (default: a temporary one, removed)")
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--episodes", type=int, default=100)
    args = p.parse_args(argv)
    if args.trials < 1 or args.episodes < 1:
        p.error("--trials and --episodes must be at least 1")
    if shutil.which(_bin("ray")) is None:
        print("ray_cluster.py: no `ray` command; install the extra: pip install 'causalnav[ray]'", file=sys.stderr)
        return 2
    root = args.out or Path(tempfile.mkdtemp(prefix="causalnav-ray-"))
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    start = [_bin("ray"), "start", "--head", "--num-cpus", "2", "--include-dashboard=false", "--disable-usage-stats",
             "--port", str(GCS_PORT), "--ray-client-server-port", str(CLIENT_PORT), "--runtime-env-agent-port", str(AGENT_PORT)]
    up = subprocess.run(start, env=env, capture_output=True, text=True)
    if up.returncode != 0:
        last = (up.stderr.strip().splitlines() or ["(no output)"])[-1]
        print(f"ray_cluster.py: `ray start --head` failed ({last}); is a Ray already running here? `ray stop` stops it", file=sys.stderr)
        return 2
    try:
        token = subprocess.run([_bin("ray"), "get-auth-token"], env=env, capture_output=True, text=True).stdout.strip().splitlines()
        client_env = dict(env, RAY_AUTH_MODE="token", **({"RAY_AUTH_TOKEN": token[-1]} if token else {}))
        runs = {
            "local": ([], env),
            "auto": (["--backend", "ray", "--address", "auto"], env),
            "ray-client": (["--backend", "ray", "--address", f"ray://127.0.0.1:{CLIENT_PORT}"], client_env),
        }
        seconds = {}
        for name, (extra, e) in runs.items():
            seconds[name] = _reproduce(root / name, args.trials, args.episodes, extra, e)
    except RuntimeError as exc:
        print(f"ray_cluster.py: {exc}", file=sys.stderr)
        return 2
    finally:
        subprocess.run([_bin("ray"), "stop", "--force"], env=env, capture_output=True)
    bad = 0
    for name in ("auto", "ray-client"):
        diff = differences(root / "local", root / name)
        n = len(list((root / name).glob("trials/*/*/*.npz")))
        print(f"{name}: {seconds[name]:.1f} s (local {seconds['local']:.1f} s); {n} trial files; "
              + ("identical to the local backend" if not diff else "DIFFERS: " + "; ".join(diff[:5])))
        bad += bool(diff)
    if args.out is None:
        shutil.rmtree(root, ignore_errors=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
