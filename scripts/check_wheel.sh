#!/usr/bin/env bash
# Build the wheel, install it (not the checkout) into a fresh virtual environment outside the
# clone, and use it from a neutral folder as a new user would: the shipped configs and the MJCF
# must come from the installed package, and gymnasium.make must find the environments without
# `import causalnav`.
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
.venv/bin/python -m pip wheel -q --no-deps -w "$work/dist" . 2>&1 | grep -v "^WARNING: Location" || true
wheel=$(ls "$work"/dist/causalnav-*.whl)
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q "$wheel" -c constraints.txt 2>&1 | grep -v "^WARNING: Location" || true
mkdir -p "$work/neutral"
cd "$work/neutral"
"$work/venv/bin/causalnav" tables --json --config paper-reward --config paper-transition > tables.json
"$work/venv/bin/python" - <<'PY'
import json
t = json.load(open("tables.json"))
rows = t["table1"] + t["table2"]
assert len(rows) == 8 and sum(r["matches_paper"] for r in rows) >= 5, rows
print(f"wheel: causalnav tables --json from {__import__('os').getcwd()}: {sum(r['matches_paper'] for r in rows)} of 8 printed rows match")
PY
"$work/venv/bin/python" - <<'PY'
import sys

import gymnasium as gym

env = gym.make("causalnav/PointArenaGrid-v1")  # no `import causalnav` first
obs, info = env.reset(seed=0)
steps, done = 0, False
while not done:
    obs, r, terminated, truncated, info = env.step(env.action_space.sample())
    steps += 1
    done = terminated or truncated
env.close()
import causalnav

assert "site-packages" in causalnav.__file__, causalnav.__file__
print(f"wheel: one episode of causalnav/PointArenaGrid-v1 ({steps} macro-steps) from {causalnav.__file__}")
PY
