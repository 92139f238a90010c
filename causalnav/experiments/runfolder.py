"""What a run folder already holds is kept: a run with other inputs never overwrites an earlier one unseen.

Every command that writes into ``--out`` (``reproduce``, ``run``, their ``--tune``, ``sweep``, ``datasize``)
resumes there: a trial file is reused when its fingerprint matches its inputs and recomputed otherwise.
That is what a resumed run needs, but on its own it would let a changed config, seed or trial count replace
an earlier run's trial files, summary and figures without a word. So each command first calls
:func:`claim_run_folder`, which compares the folder's ``run-inputs.json`` (what the command, its studies and
their resolved inputs were) with the new run's:

- the same inputs (an interrupted run started again): nothing to keep, the run resumes;
- the same command and studies, or more of them, with other inputs (another trial count, a changed config):
  a copy of every file the folder holds goes to ``superseded/<UTC time>/`` first, then the run goes on and
  reuses the trials whose inputs did not change. The copy is made of hard links (no extra space; every
  result file is replaced by a rename, never written in place, so a link keeps the earlier bytes), or plain
  copies where the file system has none;
- files from a causalnav that wrote no ``run-inputs.json``: kept the same way, since what they are is unknown;
- another command, or a study the folder holds that this run leaves out: refused. The new run's summary
  would cover other studies than the figures and tables left beside it.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from causalnav.atomicio import atomic_write_json
from causalnav.errors import UserError

INPUTS_NAME = "run-inputs.json"
SUPERSEDED = "superseded"
#: Files a run folder holds that are no run's output: the lock (``runlock``) and the kept earlier runs.
_NOT_OUTPUT = {".lock", SUPERSEDED}


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def differences(old: Any, new: Any, where: str = "", *, most: int = 4) -> list[str]:
    """Up to ``most`` dotted paths at which two plain-data trees differ, each ``path: old -> new``."""
    out: list[str] = []

    def walk(a: Any, b: Any, at: str) -> None:
        if len(out) >= most:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b), key=str):
                walk(a.get(k, "(absent)"), b.get(k, "(absent)"), f"{at}.{k}" if at else str(k))
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{at}[{i}]")
        elif a != b:
            short = lambda v: (s if len(s := repr(v)) <= 40 else s[:37] + "...")  # noqa: E731
            out.append(f"{at or '(top)'}: {short(a)} -> {short(b)}")

    walk(old, new, where)
    return out


def _outputs(out: Path) -> list[Path]:
    """Every file below ``out`` but the lock and the kept earlier runs, relative to ``out``."""
    found = []
    for root, dirs, files in os.walk(out):
        rel_root = Path(root).relative_to(out)
        if rel_root == Path("."):
            dirs[:] = [d for d in dirs if d not in _NOT_OUTPUT]
            files = [f for f in files if f not in _NOT_OUTPUT]
        found.extend(rel_root / f for f in files)
    return sorted(found)


def keep_copy(out: Path, files: list[Path]) -> Path:
    """Hard-link (or copy) ``files`` (relative to ``out``) into a new ``out/superseded/<UTC time>/``; returns it."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    dest = out / SUPERSEDED / stamp
    k = 1
    while dest.exists():
        k += 1
        dest = out / SUPERSEDED / f"{stamp}-{k}"
    for rel in files:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(out / rel, target)
        except OSError:
            shutil.copy2(out / rel, target)
    return dest


def claim_run_folder(out: Path, *, command: str, studies: list[str], inputs: Any,
                     log: Callable[[str], None] = print) -> Path | None:
    """Make ``out`` ready for a ``command`` run of ``studies`` with ``inputs``, keeping what it held (module docstring).

    Args:
        out: the run folder (it exists; the caller holds its lock).
        command: e.g. ``"reproduce"``, ``"run --tune"``.
        studies: the names of what the run covers (its configs' keys, the sweep's name).
        inputs: plain data (JSON-able) that decides the results: the resolved configs and the overrides, the
            trial format; not the worker count or the backend, which change no result.

    Returns:
        the folder the earlier files were kept in, or None when there was nothing to keep.

    Raises:
        UserError: the folder holds another command's run, or studies this run leaves out.
    """
    record = {"command": command, "studies": sorted(studies), "inputs": inputs}
    # A round trip through JSON, so that tuples and lists, ints and floats compare as they will be read back.
    record = json.loads(json.dumps(record, default=str))
    held = _outputs(out)
    earlier = _load_json(out / INPUTS_NAME)
    kept = None
    if earlier == record:
        return None
    if held and isinstance(earlier, dict):
        left_out = sorted(set(earlier.get("studies", [])) - set(record["studies"]))
        if earlier.get("command") != command or left_out:
            what = f"a `{earlier.get('command')}` run of {', '.join(earlier.get('studies', [])) or 'nothing named'}"
            why = (f"this run leaves out {', '.join(left_out)}, whose results would stay beside this run's"
                   if earlier.get("command") == command else f"this is a `{command}` run")
            raise UserError(f"--out {out} holds {what} ({INPUTS_NAME}); {why}: give another --out (a run resumes "
                            "in a folder of the same command and studies, or more of them)")
    if held:
        kept = keep_copy(out, held)
        changed = (differences(earlier.get("inputs"), record["inputs"]) if isinstance(earlier, dict)
                   else ["the folder was written by a causalnav that did not record its inputs"])
        log(f"{out} held a run with other inputs ({'; '.join(changed)}); its {len(held)} file(s) are kept in {kept}, "
            "and the trials whose inputs did not change are reused")
    atomic_write_json(out / INPUTS_NAME, record)
    return kept
