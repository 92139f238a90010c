#!/usr/bin/env bash
# Mutation score of the core with mutmut 3 (pip install -e ".[mutation]"); not part of CI.
#
#   bash benchmarks/mutation.sh            # every 10th core mutant (about 400; ~30 min on 2 busy cores)
#   EVERY=1 bash benchmarks/mutation.sh    # every core mutant (about 4,000; hours)
#   RESUME=1 bash benchmarks/mutation.sh   # keep mutants/ and run only the sampled mutants without a verdict
#   RETEST=1 bash benchmarks/mutation.sh   # keep mutants/ and rerun the sampled survivors (after adding tests:
#                                          # a test added can only kill more, so this equals a fresh run)
#
# What is mutated, and which tests run, is [tool.mutmut] in pyproject.toml; the core and
# the sampling rule are in benchmarks/mutation_score.py. mutmut copies causalnav/ into
# mutants/ (git-ignored) and runs, for each mutant, only the selected tests that call the
# mutated function, stopping at the first failure. Everything runs under nice.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-.venv/bin/python}
MUTMUT="$(dirname "$PY")/mutmut"
EVERY=${EVERY:-10}
JOBS=${JOBS:-2}
[ -x "$MUTMUT" ] || { echo "mutation.sh: no mutmut next to $PY; install it: $PY -m pip install 'mutmut>=3.8,<4'" >&2; exit 2; }

# The tests must import the mutated copy. mutmut puts mutants/ first on sys.path, but only
# after start-up, and an installed package may be imported before that (an editable install's
# .pth hook imports `causalnav` at interpreter start): so mutants/ goes first from the start.
export PYTHONPATH="$PWD/mutants"
# Derandomised hypothesis, no example database (tests/conftest.py).
export CAUSALNAV_HYPOTHESIS_PROFILE=mutation

if [ "${RESUME:-0}" != 1 ] && [ "${RETEST:-0}" != 1 ]; then
  rm -rf mutants
  # The package's __init__ (never mutated) must exist there at start-up; mutmut adds the rest.
  mkdir -p mutants/causalnav && cp -p causalnav/__init__.py mutants/causalnav/
  # Generate every mutant and collect the per-test call stats (one run of the selected tests),
  # with a single mutant run so that mutmut has something to do.
  nice -n 10 "$MUTMUT" run --max-children "$JOBS" "causalnav.bounds.naive.x_naive_model__mutmut_1" > mutants-setup.log 2>&1 || {
    echo "mutation.sh: mutmut could not set up; see mutants-setup.log" >&2; tail -5 mutants-setup.log >&2; exit 1; }
  mv mutants-setup.log mutants/setup.log
fi

which=--pending
[ "${RETEST:-0}" = 1 ] && which=--survivors
mapfile -t names < <("$PY" benchmarks/mutation_score.py sample --every "$EVERY" "$which")
echo "mutation.sh: ${#names[@]} sampled core mutants to run (every ${EVERY}th; $which)" >&2
if [ ${#names[@]} -gt 0 ]; then
  nice -n 10 "$MUTMUT" run --max-children "$JOBS" "${names[@]}" >> mutants/run.log 2>&1 || {
    echo "mutation.sh: mutmut failed; see mutants/run.log" >&2; tail -20 mutants/run.log >&2; exit 1; }
fi
"$PY" benchmarks/mutation_score.py score --every "$EVERY" --json mutants/score.json
