"""constraints.txt, the tested versions that bootstrap and CI install, against pyproject.toml's requirements.

The two must not drift: a dependency added to pyproject.toml but not pinned would be installed
at whatever version is newest on the day, and a pin below a raised lower bound would make pip
refuse the install.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
# The extras that bootstrap.sh --test installs (the test extra pulls sweep, ray and minari in);
# mutation (mutmut) is installed by hand for benchmarks/mutation.sh and is not pinned.
INSTALLED_EXTRAS = ("sweep", "ray", "minari", "test")


def pins() -> dict[str, Version]:
    """constraints.txt as {canonical name: pinned version}; every line must be ``name==version``."""
    out = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        req = Requirement(line)
        specs = list(req.specifier)
        assert len(specs) == 1 and specs[0].operator == "==", f"constraints.txt: {line!r} is not an exact pin"
        name = canonicalize_name(req.name)
        assert name not in out, f"constraints.txt pins {name} twice"
        out[name] = Version(specs[0].version)
    return out


def requirements() -> list[Requirement]:
    """Every requirement of pyproject.toml that bootstrap installs, the package's own extras left out."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = list(project["dependencies"])
    for extra in INSTALLED_EXTRAS:
        lines += project["optional-dependencies"][extra]
    reqs = [Requirement(line) for line in lines]
    return [r for r in reqs if canonicalize_name(r.name) != "causalnav"]


@pytest.mark.parametrize("req", requirements(), ids=str)
def test_every_requirement_is_pinned_within_its_bounds(req: Requirement) -> None:
    pinned = pins()
    name = canonicalize_name(req.name)
    assert name in pinned, f"{req.name} is required by pyproject.toml but not pinned in constraints.txt"
    assert req.specifier.contains(pinned[name], prereleases=True), (
        f"constraints.txt pins {name}=={pinned[name]}, outside pyproject.toml's {req.specifier}")

