"""Regenerate the README's screenshots of the default view of the recordings, as a reviewer opens them.

    python scripts/screenshots.py                       # runs the default jobs into a temporary folder
    python scripts/screenshots.py --reproduce DIR --run DIR   # or takes finished run folders

Each recording is served by ``rerun FILE --web-viewer`` and shot in headless Chromium
(:mod:`causalnav.experiments.browser`); the script waits until every panel of the default
blueprint shows content and fails, naming the empty panels, if one never does.
Writes ``docs/rerun-reproduce.png`` (``reward.rrd`` of ``causalnav reproduce``) and
``docs/rerun-mujoco-wind.png`` (``causalnav run mujoco-wind``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def layout_of(rrd: Path):
    """The default layout of a recording, from the entities it holds (which learners, pairs, camera)."""
    import rerun as rr

    from causalnav.experiments.recording import METHOD_NAMES, recording_layout

    ents = {c.entity_path for c in rr.chunk.RrdReader(str(rrd)).stream()}
    methods = [m for m in METHOD_NAMES if f"/policy/{m}" in ents or f"/policy/{m}/missing" in ents]
    pairs = sorted({e.split("/")[2] for e in ents if e.startswith("/curves/")})
    camera = any(e.startswith("/camera/") for e in ents)
    # Titles do not move a panel: the rectangles depend on the structure alone.
    return recording_layout(methods=methods, width=5, height=5, camera=camera, curve_titles={k: k for k in pairs})


def shoot(rrd: Path, png: Path) -> None:
    from causalnav.experiments.browser import screenshot

    verdict = screenshot(rrd, png, layout_of(rrd))
    empty = {n: why for n, (ok, why) in verdict.items() if not ok}
    for name, (ok, why) in verdict.items():
        print(f"  {'ok   ' if ok else 'EMPTY'} {name}: {why}")
    if empty:
        sys.exit(f"screenshots: panels without content in {png}: {sorted(empty)}")
    print(f"wrote {png} ({png.stat().st_size / 1e3:.0f} kB)")


def _job(args: list[str], out: Path) -> Path:
    cmd = [sys.executable, "-m", "causalnav", *args, "--out", str(out), "--no-progress"]
    print("running", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reproduce", type=Path, help="a finished `causalnav reproduce` run folder (default: run it)")
    ap.add_argument("--run", type=Path, help="a finished `causalnav run mujoco-wind` run folder (default: run it)")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs", help="where the PNGs go (default: docs/)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="causalnav-screenshots-") as tmp:
        rep = args.reproduce or _job(["reproduce"], Path(tmp) / "reproduce")
        wind = args.run or _job(["run", "mujoco-wind"], Path(tmp) / "mujoco-wind")
        args.docs.mkdir(parents=True, exist_ok=True)
        shoot(rep / "reward.rrd", args.docs / "rerun-reproduce.png")
        shoot(wind / "mujoco-wind.rrd", args.docs / "rerun-mujoco-wind.png")


if __name__ == "__main__":
    main()
