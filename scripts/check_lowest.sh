#!/usr/bin/env bash
# The test suite at the oldest versions pyproject.toml admits: every direct requirement (the
# dependencies and the extras that `bootstrap.sh --test` installs) at its lower bound, the
# packages they pull in at their newest. pyproject.toml's lower bounds are a promise to users
# who `pip install causalnav` beside other packages; this is what keeps it checked. uv resolves
# it ("lowest-direct"), because pip has no such mode and a hand-written list of pins would drift.
#
# It tests the committed HEAD, from a clone in a temporary folder outside the checkout, and
# leaves nothing behind. Arguments go to pytest (e.g. `-x`, or a test file). It is not part of
# CI: the suite is 4-6 minutes on this 2-core machine, and CI's own run of it takes that already.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

python3 -m venv "$work/tool"
"$work/tool/bin/python" -m pip install -q uv -c constraints.txt 2>&1 | grep -v "^WARNING: Location" || true
uv="$work/tool/bin/uv"

git clone -q "$repo" "$work/src"
cd "$work/src"
"$uv" venv -q -p python3 .venv
VIRTUAL_ENV=$PWD/.venv "$uv" pip install -q --resolution lowest-direct -e ".[test]"
# As bootstrap.sh does: the editable install lacks the wheel's Gymnasium registration hook.
cp causalnav_gymnasium.pth "$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/"

echo "check_lowest: causalnav $(git rev-parse --short HEAD) with its direct requirements at their lower bounds:" >&2
# The direct requirements are the ones tests/test_constraints.py checks the pins of: one definition.
VIRTUAL_ENV=$PWD/.venv "$uv" pip freeze 2>/dev/null | .venv/bin/python -c '
import sys
sys.path.insert(0, "tests")
from packaging.utils import canonicalize_name
from test_constraints import requirements
direct = {canonicalize_name(r.name) for r in requirements()}
for line in sys.stdin:
    if canonicalize_name(line.split("==")[0]) in direct:
        print("  " + line.strip(), file=sys.stderr)
'
.venv/bin/python -m pytest -p no:cacheprovider "$@"
