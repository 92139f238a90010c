"""Re-plant the bugs of issue 13 one at a time and check that the suite catches each; not part of the test run.

Each bug is a small edit of the source (a behaviour: "the finite-sample split over states dropped"), applied to
the working tree, the named test files run, and the file restored. A bug is caught when at least one test fails;
the failing tests are printed. The edits match the source lines as of the restructured house (issue 7): one that no longer applies (the
code moved or changed) is reported as such, not as caught.

Run: ``python benchmarks/planted_bugs.py [NAME ...]`` (from the repository root; ``--list`` names them).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BOUNDS_TESTS = ["tests/test_bounds_levels.py", "tests/test_bounds_closed_form.py", "tests/test_bounds_finite_sample.py"]

# The bounds command's checks before the BoundsConfig is made, and its guard after: the issue's
# traceback on `--method lp --delta 0.05` comes back when both are gone.
OLD_BOUNDS_BLOCK = '    if method == "lp" and d is not None:\n        given = f"--delta {delta}" if delta not in (None, "none") else f"the config\'s bounds.delta = {b.delta}"\n        raise UserError(f"--method lp gives plug-in bounds only, but {given} asks for finite-sample ones: use --method closed_form, or --delta none")\n    try:\n        nb = dataclasses.replace(b, data="sampled", delta=d, method=method, support=support or b.support,\n                                 couple_outcomes=b.couple_outcomes or couple_outcomes)\n    except ValueError as exc:'
NEW_BOUNDS_BLOCK = '    if False:\n        given = f"--delta {delta}" if delta not in (None, "none") else f"the config\'s bounds.delta = {b.delta}"\n        raise UserError(f"--method lp gives plug-in bounds only, but {given} asks for finite-sample ones: use --method closed_form, or --delta none")\n    try:\n        nb = dataclasses.replace(b, data="sampled", delta=d, method=method, support=support or b.support,\n                                 couple_outcomes=b.couple_outcomes or couple_outcomes)\n    except ZeroDivisionError as exc:'

# name: (file, old, new, tests to run)
BUGS: dict[str, tuple[str, str, str, list[str]]] = {
    "transition lower bound: wrong support test": (
        "causalnav/bounds/causal.py", "single = mask.sum(axis=1) == 1", "single = mask.sum(axis=1) >= 1", BOUNDS_TESTS),
    "Clopper-Pearson: wrong side for the complement": (
        "causalnav/bounds/causal.py", "other_lo, _ = clopper_pearson(count_other, n, level)",
        "_, other_lo = clopper_pearson(count_other, n, level)", BOUNDS_TESTS),
    "finite-sample split over states dropped": (
        "causalnav/bounds/causal.py", "    return delta / (2 * n_states)", "    return delta", BOUNDS_TESTS),
    "reward level not split over actions": (
        "causalnav/bounds/causal.py", "delta / (2 * joint.shape[0])", "delta / 2", BOUNDS_TESTS),
    # The pipeline's reward bounds are batched over states since issue 10: the same bug there.
    "reward level not split over actions (batched pipeline)": (
        "causalnav/bounds/batched.py", "np.maximum(counts, 1)[:, None], delta / (2 * A),",
        "np.maximum(counts, 1)[:, None], delta / 2,", BOUNDS_TESTS),
    # Chernoff's KL inversion (the reward endpoints since the Hoeffding radius was replaced): half its budget.
    "two-valued reward endpoint from the wrong Clopper-Pearson side": (
        "causalnav/bounds/causal.py", "out[binary], _ = clopper_pearson(np.rint(mean[binary] * n[binary]), n[binary], level)",
        "_, out[binary] = clopper_pearson(np.rint(mean[binary] * n[binary]), n[binary], level)", BOUNDS_TESTS),
    "Chernoff budget halved": (
        "causalnav/bounds/causal.py", "budget = np.log(1.0 / level) / np.asarray(n, dtype=float)",
        "budget = 0.5 * np.log(1.0 / level) / np.asarray(n, dtype=float)", BOUNDS_TESTS),
    # This session's code: the bounds' max-min policy, the safe report, the start axis's range.
    "max-min policy read from the upper bounds": (
        "causalnav/bounds/value.py", "return np.argmax(Q_lo, axis=1).astype(np.int64)",
        "return np.argmax(-Q_lo, axis=1).astype(np.int64)", ["tests/test_value_bounds.py", "tests/test_bound_learners.py"]),
    "SR-CBC-Q reports from its behaviour table": (
        "causalnav/agents/bound_learners.py", "        return np.array([greedy_action(row) for row in self.L], dtype=np.int64)",
        "        return np.array([greedy_action(row) for row in self.Q], dtype=np.int64)", ["tests/test_bound_learners.py"]),
    "start axis not bounded by the value range": (
        "causalnav/experiments/tuning.py", "if a.name == \"q_init\" else a", "if a.name == \"no-such-axis\" else a",
        ["tests/test_tuning.py"]),
    "CBC-Q without the projection": (
        "causalnav/agents/learners.py", "row[a] = lo if q < lo else (hi if q > hi else q)", "row[a] = q", ["tests/test_agents.py"]),
    "tabular env puts the context in info": (
        "causalnav/tabular/env.py", "return s2, r, terminated, truncated, {}",
        "return s2, r, terminated, truncated, {'context': self._context}", ["tests/test_env_tabular.py"]),
    "PointArena-v1 returns the context from reset": (
        "causalnav/sim/envs.py", "        self._start_context(fixed)\n        self._begin()\n        return self._obs(), {}",
        "        self._start_context(fixed)\n        self._begin()\n        return self._obs(), {'context': self._u}", ["tests/test_sim_context.py"]),
    "MuJoCo envs never redraw the context under per_step": (
        "causalnav/sim/envs.py", "        if self.task.per_step and not ended and not self._fixed:", "        if False:", ["tests/test_sim_context.py"]),
    "environment seed depends on the method": (
        "causalnav/experiments/trials.py", "SeedSequence([self.seed, c, self.trial, *tail])",
        "SeedSequence([self.seed, c, METHODS.index(self.method), self.trial, *tail])", ["tests/test_trials.py"]),
    "episodes-to-band off by one": (
        "causalnav/experiments/scoring.py", "return None if last == len(values) - 1 else last + 2",
        "return None if last == len(values) - 1 else last + 1", ["tests/test_reproduce.py::test_episodes_to_band_definition"]),
    "trial fingerprint ignores Q_lo, Q_hi": (
        "causalnav/experiments/trials.py", "m.absorbing, self.q_lo, self.q_hi,", "m.absorbing,", ["tests/test_trials.py"]),
    "Theorem 1 slack doubled": (
        "causalnav/bounds/paper.py", "upper = V_hi + (sum_hi_others - v_floor * others) / target_weight",
        "upper = V_hi + 2 * (sum_hi_others - v_floor * others) / target_weight", ["tests/test_bounds_levels.py", "tests/test_value_bounds.py"]),
    "a diagonal jump lifted y-first": (
        "causalnav/sim/discretise.py",
        "            path.append(x_first if arena.is_free(x_first) or not arena.is_free((int(a[0]), int(b[1]))) else (int(a[0]), int(b[1])))",
        "            path.append((int(a[0]), int(b[1])))",
        ["tests/test_sim_context.py", "tests/test_sim.py::test_lifting_rules"]),
    "naive model gives unseen pairs the largest reward": (
        "causalnav/bounds/naive.py", "r_hat[unseen_s, unseen_a] = data.reward_values.min()",
        "r_hat[unseen_s, unseen_a] = data.reward_values.max()", ["tests/test_bounds_levels.py"]),
    "dataset loader ignores the header's column order": (
        "causalnav/tabular/dataset.py", "col = {c: header.index(c) for c in header}",
        "col = {c: i for i, c in enumerate(REQUIRED + OPTIONAL)}", ["tests/test_dataset_format.py", "tests/test_dataset_and_config.py"]),
    "simulator bounds stop treating goals as terminal": (
        "causalnav/experiments/bounds_stage.py", "    terminal = m.absorbing\n", "    terminal = None\n", ["tests/test_sim_context.py"]),
    "simulator bounds ignore the support radius": (
        "causalnav/experiments/bounds_stage.py", "    if b.support_radius is None and not listed:\n        return None", "    if not listed:\n        return None",
        ["tests/test_sim_context.py"]),
    # The three real bugs of the issue, put back.
    "bounds --delta 1.5 ends in a traceback": (
        "causalnav/experiments/bound_dataset.py", OLD_BOUNDS_BLOCK, NEW_BOUNDS_BLOCK, ["tests/test_trials.py"]),
    "load_finished raises on a truncated file": (
        "causalnav/experiments/trials.py", "except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):",
        "except (OSError, KeyError, ValueError):", ["tests/test_trials.py"]),
    "trial fingerprint ignores the absorbing states": (
        "causalnav/experiments/trials.py", "m.start, m.absorbing, self.q_lo", "m.start, self.q_lo", ["tests/test_trials.py"]),
    # A trial whose greedy policy is never optimal has all its regret in the search, none before episode 1.
    "regret anatomy counts a never-optimal trial as optimal from the start": (
        "causalnav/experiments/scoring.py", "first = np.where(optimal.any(axis=1), optimal.argmax(axis=1), E)",
        "first = optimal.argmax(axis=1)", ["tests/test_regret.py"]),
    # Large arenas: the successor-list demonstrator and intervals with unvisited pairs.
    "successor-list demonstrator draws the slots in list order": (
        "causalnav/tabular/demonstrator.py", "        order = ascending[s, a]\n", "        order = np.arange(succ.shape[2])\n",
        ["tests/test_maze.py"]),
    "successor-list intervals ignore the widened (context) states": (
        "causalnav/bounds/batched.py", "            mask[wide] = (near_slot[wide] | seen_out[wide].any(axis=1))[:, None, :]",
        "            pass",
        ["tests/test_maze.py"]),
    # Stopping, the floor on successor lists, the live progress stream.
    "the pool's wait ignores a stop request": (
        "causalnav/experiments/backends.py", "    if stop_requested.is_set():\n", "    if False:\n", ["tests/test_stopping.py"]),
    "the floor on successor lists sees the padding slots as outcomes": (
        "causalnav/bounds/batched.py", 't_mask = _resolve_supports(joint[w], "observed", valid[w]) if isinstance(mask, str)',
        "t_mask = np.broadcast_to(valid[w, None, :], joint[w].shape) if isinstance(mask, str)",
        ["tests/test_maze.py"]),
    "the floor forgets the ceiling the other actions' floors imply": (
        "causalnav/bounds/floor.py", "    m_lo = np.where(mask, joint_lo / c, 0.0)", "    m_lo = np.where(mask, joint_lo, 0.0)",
        ["tests/test_fast_bounds.py", "tests/test_maze.py"]),
    "the live progress streams the per-episode gap, not the cumulative regret": (
        "causalnav/experiments/recording/progress.py", "        regret = np.cumsum(self._v_star - pv)", "        regret = self._v_star - pv",
        ["tests/test_rerun.py"]),
    # The coupled bounds: an observed pair's support widened to every combination, and the joint's share of delta.
    "coupled bounds pair every seen next state with every seen reward": (
        "causalnav/bounds/coupled.py", "    return (seen & transition_allowed[..., None]) | (product & unseen_successor[..., None])",
        "    return product", ["tests/test_bounds_coupled.py"]),
    "coupled bounds take the whole delta for the joint": (
        "causalnav/experiments/bounds_stage.py", "delta = b.delta * 2.0 / 3.0 if b.couple_outcomes", "delta = b.delta * 1.0 if b.couple_outcomes",
        ["tests/test_bounds_coupled.py", "tests/test_trials.py"]),
    # What a run folder held is kept (experiments/runfolder.py): each guard removed in turn.
    **{f"run folder: {name}": ("causalnav/experiments/runfolder.py", old, new, ["tests/test_runfolder.py"]) for name, old, new in (
        ("no copy kept of a run with other inputs", "        kept = keep_copy(out, held)\n", "        kept = None\n"),
        ("another command or a left-out study not refused", '        if earlier.get("command") != command or left_out:\n', "        if False:\n"),
        ("another command on the same studies not refused", 'earlier.get("command") != command or left_out', "left_out"),
        ("a left-out study not refused", 'set(earlier.get("studies", [])) - set(record["studies"])', "set()"),
        ("the same inputs copied again", "    if earlier == record:\n        return None\n", "    if False:\n        return None\n"),
        ("the inputs not recorded", "    atomic_write_json(out / INPUTS_NAME, record)\n", "    pass\n"),
        ("the lock counted as an output", '_NOT_OUTPUT = {".lock", SUPERSEDED}', "_NOT_OUTPUT = {SUPERSEDED}"),
        ("earlier copies copied into the new one", '_NOT_OUTPUT = {".lock", SUPERSEDED}', '_NOT_OUTPUT = {".lock"}'),
        ("the files moved, not linked", "            os.link(out / rel, target)\n", "            os.rename(out / rel, target)\n"),
        ("a folder without recorded inputs not kept", "    if held:\n        kept = keep_copy",
         "    if held and isinstance(earlier, dict):\n        kept = keep_copy"),
        ("only the first difference named", "        if len(out) >= most:", "        if len(out) >= 1:"),
    )},
    # The plausibility checks of a user's dataset (tabular/dataset_checks.py, experiments/bound_dataset.py): each one weakened.
    **{f"dataset checks: {name}": (rel, old, new, ["tests/test_dataset_checks.py"]) for name, rel, old, new in (
        ("direction judged per record, not per action", "causalnav/tabular/dataset_checks.py", "        if own <= 0.5:", "        if own <= 0.0:"),
        ("rewards checked against the alphabet only", "causalnav/tabular/dataset_checks.py",
         "    paid = reach & (model.reward_probs[u, s[None, :, None], a[None, :, None], slots, j[None, :, None]] > 0)",
         "    paid = reach"),
        ("trajectories without an episode column never recognised", "causalnav/tabular/dataset_checks.py",
         "    return bool((recs.next_state[:-1] == recs.state[1:])[counted].mean() > CHAINED_SHARE)", "    return False"),
        ("the per-episode warning given for per-step contexts only", "causalnav/experiments/dataset_io.py",
         '    if m.timing == "per_episode" and is_trajectory_data(recs, m.absorbing):',
         '    if m.timing == "per_step" and is_trajectory_data(recs, m.absorbing):'),
        ("warnings left out of the report", "causalnav/experiments/bound_dataset.py",
         '    report["warnings"] = dataset_warnings(config, scenario, recs, report)', '    report["warnings"] = []'),
        ("a made-up naive value at unrecorded pairs", "causalnav/experiments/bound_dataset.py",
         '"naive_reward": None if unseen[s, a] else float(r_hat[s, a]),', '"naive_reward": float(r_hat[s, a]),'),
    )},
}


def plant(name: str, python: str) -> tuple[str, list[str]]:
    rel, old, new, tests = BUGS[name]
    path = ROOT / rel
    original = path.read_text()
    if original.count(old) < 1:
        return "patch does not apply", []
    path.write_text(original.replace(old, new))
    try:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--tb=no", *tests], cwd=ROOT, env=env,
                              capture_output=True, text=True)
    finally:
        path.write_text(original)
    failed = re.findall(r"^FAILED (\S+)", proc.stdout, flags=re.M)
    if proc.returncode == 0:
        return "NOT caught", []
    return ("caught" if failed else f"pytest exit {proc.returncode}"), failed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", help="bugs to plant (default: all)")
    p.add_argument("--list", action="store_true")
    args = p.parse_args()
    if args.list:
        print("\n".join(BUGS))
        return 0
    names = args.names or list(BUGS)
    missed = 0
    for name in names:
        verdict, failed = plant(name, sys.executable)
        missed += verdict != "caught"
        shown = ", ".join(f.split("::", 1)[1] if "::" in f else f for f in failed[:4]) + (" ..." if len(failed) > 4 else "")
        print(f"{verdict:>12}  {name}  [{shown}]", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
