"""Run folders and atomic writes: results appear whole or not at all, and a rerun can resume."""

from __future__ import annotations

import time
from pathlib import Path

from causalnav.atomicio import atomic_save_npz, atomic_write_bytes, atomic_write_json, atomic_write_text
from causalnav.config import RUNS_DIR

__all__ = ["OUT_DIR", "run_dir", "atomic_write_bytes", "atomic_write_text", "atomic_write_json", "atomic_save_npz"]

OUT_DIR = RUNS_DIR / "out"


def run_dir(config_name: str, out: str | Path | None = None) -> Path:
    """``out`` if given (created if needed), else ``runs/out/<config>-<timestamp>/``."""
    if out is not None:
        path = Path(out)
    else:
        path = OUT_DIR / f"{config_name}-{time.strftime('%Y%m%d-%H%M%S')}"
    path.mkdir(parents=True, exist_ok=True)
    return path
