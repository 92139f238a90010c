"""Where the shipped files are, in a source checkout and in an installed wheel alike.

The wheel carries the repository's top-level ``runs/`` (the shipped configs) and
``assets/mjcf/`` (the robot's MJCF) as the subpackages ``causalnav._shipped.runs`` and
``causalnav._shipped.mjcf``; a source checkout on ``PYTHONPATH`` has no such
subpackages, and the files are read from the checkout instead. Outputs never go here:
see :func:`default_output_root`.
"""

from __future__ import annotations

import importlib.resources
import os
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Literal

from causalnav.configio import ConfigError

_CHECKOUT = Path(__file__).resolve().parent.parent


def _shipped(package: str, checkout_dir: Path) -> Traversable:
    try:
        files = importlib.resources.files(package)
    except ModuleNotFoundError:
        return checkout_dir
    return files


def shipped_configs() -> Traversable:
    """The folder of shipped run configs (``runs/*.toml``)."""
    return _shipped("causalnav._shipped.runs", _CHECKOUT / "runs")


#: Shipped files named ``sweep-*.toml`` in ``runs/`` are sweep files (``causalnav sweep``), not run configs.
SWEEP_PREFIX = "sweep-"


def shipped_config_names() -> list[str]:
    """The names of the shipped run configs, sorted (``paper-reward``, ...)."""
    return sorted(p.name[: -len(".toml")] for p in shipped_configs().iterdir()
                  if p.name.endswith(".toml") and not p.name.startswith(SWEEP_PREFIX))


def shipped_sweep_names() -> list[str]:
    """The names of the shipped sweep files, sorted (``sweep-wind-data``, ...)."""
    return sorted(p.name[: -len(".toml")] for p in shipped_configs().iterdir()
                  if p.name.endswith(".toml") and p.name.startswith(SWEEP_PREFIX))


def _is_bare(name_or_path: str | Path) -> bool:
    """A name without any folder, as typed (``./x.toml`` names the current folder, which ``Path`` would drop)."""
    text = str(name_or_path)
    return "/" not in text and os.sep not in text


def _stem(name_or_path: str | Path) -> str:
    """The file name without its ``.toml``: the name a shipped file goes by."""
    name = Path(name_or_path).name
    return name[: -len(".toml")] if name.endswith(".toml") else name


def shipped_by_name(name_or_path: str | Path, names: list[str]) -> Traversable | None:
    """The shipped file that a bare name means (``paper-reward`` or ``paper-reward.toml``, one of ``names``), else None.

    A name with a folder in it (``my-runs/paper-reward.toml``) is a path the user meant, never a shipped file: a
    missing file there must not quietly run the shipped one of the same name.
    """
    if not _is_bare(name_or_path):
        return None
    stem = _stem(name_or_path)
    return shipped_configs() / f"{stem}.toml" if stem in names else None


def missing_file_hint(name_or_path: str | Path, names: list[str]) -> str:
    """What to say of a config or sweep file that is not there: a path's shipped namesake is named, not used."""
    stem = _stem(name_or_path)
    if not _is_bare(name_or_path) and stem in names:
        return f" (a path, so the shipped file of that name is not used: run it by its bare name, {stem})"
    return ""


def resolve_shipped(name_or_path: str | Path, *, kind: Literal["config", "sweep"]) -> Path | Traversable:
    """A file path as given, or the shipped run config or sweep file that a bare name means (``paper-reward``).

    Args:
        kind: ``"config"`` (a run config) or ``"sweep"`` (a ``sweep-*.toml`` file): which shipped names count.

    Returns:
        the :class:`pathlib.Path` given, or the shipped file as an ``importlib.resources`` file, which need not
        be on disk (a zipped install): read it with ``read_text``, never through ``Path(str(...))``.

    Raises:
        ConfigError: neither exists; a path whose shipped namesake exists is told to use the bare name.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    names = shipped_config_names() if kind == "config" else shipped_sweep_names()
    shipped = shipped_by_name(name_or_path, names)
    if shipped is not None:
        return shipped
    hint = missing_file_hint(name_or_path, names)
    raise ConfigError(f"no {kind} file {name_or_path!s}" + (hint or f"; shipped {kind}s: {names}"))


def mjcf_asset(name: str = "point_robot.xml") -> Traversable:
    """An MJCF file shipped in ``assets/mjcf/``."""
    return _shipped("causalnav._shipped.mjcf", _CHECKOUT / "assets" / "mjcf") / name


def default_output_root() -> Path:
    """``runs/out`` under the working directory: run outputs are the user's, never inside the package."""
    return Path.cwd() / "runs" / "out"
