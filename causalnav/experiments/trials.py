"""The one trial runner of every job: a trial spec, its fingerprint, atomic results, resume, and the worker pool.

A trial is one learner trained in one environment for a budget of episodes. The
environment comes from a picklable factory (:class:`TabularEnvFactory` for the
tabular MDP, :class:`SimEnvFactory` for the MuJoCo arena), so the same spec runs in
this process or in a spawned worker. Each finished trial is written atomically with a
fingerprint of everything that determines it (and its settings and trial format, so that
a stale file's cause can be named); rerunning with the same output folder skips finished
trials and recomputes stale, missing or unreadable ones, saying which and why. Trials run
where a :class:`~causalnav.experiments.backends.Backend` says (a local process pool or
Ray), with identical results.

Randomness: trial ``k`` of learner ``m`` with seed key ``c`` uses the environment seed
``SeedSequence([seed, crc32(c), k])`` (shared by the learners, so they are compared on
paired environment streams) and the agent generator ``SeedSequence([seed, crc32(c),
index(m), k])`` with ``index`` the learner's row in the registry
(:data:`causalnav.agents.registry.METHODS`); tuning trials append their purpose tag.
Nothing depends on the number of workers or on which other trials run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from causalnav.agents import (
    METHODS,
    QLearningHyper,
    UCBQHyper,
    cached_policy_evaluator,
    contradictions_array,
    contradictions_records,
    make_agent,
    train,
)
from causalnav.atomicio import atomic_save_npz
from causalnav.experiments.backends import Backend, run_tasks
from causalnav.experiments.seeds import MEASURE
from causalnav.tabular.model import ContextualMDP, policy_value

#: Bumped when a trial's result could differ for the same inputs; old trial files are then recomputed.
FINGERPRINT_VERSION = 5  # 3: trial files gain ``returns`` and policy snapshots; 4: the contradicted bounds;
# 5: ties within TIE_TOLERANCE, and a UCB-family learner starts afresh when its bound test drops every bound

#: Folder suffix of a causal learner's trials run with its baseline's values (``learning.hyper`` ``baseline`` or ``both``).
BASELINE_VALUES_SUFFIX = "@baseline-values"

#: The arrays a trial returns and writes (``policies``, ``policy_episodes``: the thinned greedy policies for recordings).
RESULT_KEYS = ("values", "policy_values", "lengths", "returns")
SNAPSHOT_KEYS = ("policies", "policy_episodes")

#: Greedy policies kept per trial for the recordings (every ``episodes // POLICY_SNAPSHOTS``-th episode).
POLICY_SNAPSHOTS = 200

#: The bounds a causal learner's own data contradicted: int array (k, 4) of state, action,
#: side (0: below Q_lo, 1: above Q_hi), 1-based episode (causalnav.agents.bound_check).
#: Written and read beside RESULT_KEYS, not stacked (its length differs between trials).
CONTRADICTIONS = "contradictions"


def _kernel_arrays(model) -> tuple[np.ndarray, ...]:
    """The transition kernel's arrays: dense ``P``, or a sparse model's successor lists and probabilities."""
    return (model.P,) if isinstance(model, ContextualMDP) else (model.succ, model.probs)


class EnvFactory(Protocol):
    """A picklable callable building a fresh Gymnasium environment, with the data that identify it."""

    def __call__(self) -> Any: ...

    def identity(self) -> tuple[dict[str, Any], tuple[np.ndarray, ...]]: ...


@dataclass(frozen=True)
class TabularEnvFactory:
    """The tabular environment over ``model`` (:class:`causalnav.tabular.env.TabularArenaEnv`)."""

    model: ContextualMDP
    max_steps: int

    def __call__(self):
        from causalnav.tabular.env import TabularArenaEnv

        return TabularArenaEnv(self.model, max_episode_steps=self.max_steps)

    def identity(self) -> tuple[dict[str, Any], tuple[np.ndarray, ...]]:
        m = self.model
        return ({"env": "tabular", "timing": m.timing, "gamma": m.gamma, "max_steps": self.max_steps},
                (*_kernel_arrays(m), m.reward_values, m.reward_probs, m.rho, m.start, m.absorbing))


@dataclass(frozen=True)
class SimEnvFactory:
    """The MuJoCo grid environment (:class:`causalnav.sim.envs.PointArenaGridEnv`) of a scenario and ``[mujoco]`` table."""

    scenario: Any
    mujoco: Any

    def __call__(self):
        from causalnav.sim.envs import PointArenaGridEnv

        return PointArenaGridEnv(self.scenario, self.mujoco)

    def identity(self) -> tuple[dict[str, Any], tuple[np.ndarray, ...]]:
        from causalnav.configio import to_dict

        return {"env": "mujoco-grid", "scenario": to_dict(self.scenario), "mujoco": to_dict(self.mujoco)}, ()


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs; picklable, so it can go to a spawned worker.

    Attributes:
        key: the seed key (a scenario's key); seeds derive from it, not from file names.
        method: the learner's registry name. trial: trial index.
        seed: root seed. purpose: :data:`~causalnav.experiments.seeds.MEASURE` or :data:`~causalnav.experiments.seeds.TUNE`.
        episodes, max_steps: the budget.
        hyper: the learner's hyperparameters.
        model: the contextual MDP the learner's greedy policies are evaluated in (ground truth).
        env: the environment factory.
        q_lo, q_hi: causal Q bounds, shape (S, A).
        start_state: s0.
        path: where the result goes (None: return it, write nothing).
        q_start: optional initial table (S, A) (the noise-floor diagnostic starts Q-learning
            at ``Q*``); None: the hyperparameters' own start.
    """

    key: str
    method: str
    trial: int
    seed: int
    purpose: int
    episodes: int
    max_steps: int
    hyper: QLearningHyper | UCBQHyper
    model: ContextualMDP
    env: EnvFactory
    q_lo: np.ndarray
    q_hi: np.ndarray
    start_state: int
    path: str | None = None
    q_start: np.ndarray | None = None

    def seeds(self) -> tuple[int, np.random.Generator]:
        """The environment seed and the agent's generator (see the module docstring)."""
        c = zlib.crc32(self.key.encode())
        tail = [] if self.purpose == MEASURE else [self.purpose]
        env_seed = int(np.random.SeedSequence([self.seed, c, self.trial, *tail]).generate_state(1)[0])
        agent_ss = np.random.SeedSequence([self.seed, c, METHODS.index(self.method), self.trial, *tail])
        return env_seed, np.random.default_rng(agent_ss)

    def settings(self) -> dict[str, Any]:
        """The trial's inputs that are not arrays, as plain data (with the trial format, ``version``); written into its file."""
        env_meta, _ = self.env.identity()
        m = self.model
        return dict(key=self.key, method=self.method, trial=self.trial, seed=self.seed, purpose=self.purpose,
                    episodes=self.episodes, max_steps=self.max_steps, hyper=dataclasses.asdict(self.hyper),
                    hyper_type=type(self.hyper).__name__, gamma=m.gamma, timing=m.timing, start_state=self.start_state,
                    env=env_meta, q_start=self.q_start is not None, version=FINGERPRINT_VERSION)

    def fingerprint(self) -> str:
        """A hash of every input of the trial (everything but ``path``): :meth:`settings` and the arrays."""
        _, env_arrays = self.env.identity()
        m = self.model
        h = hashlib.sha256(json.dumps(self.settings(), sort_keys=True, default=str).encode())
        extra = () if self.q_start is None else (np.asarray(self.q_start),)
        for arr in (*_kernel_arrays(m), m.reward_values, m.reward_probs, m.rho, m.start, m.absorbing, self.q_lo, self.q_hi,
                    *env_arrays, *extra):
            a = np.asarray(arr)
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return h.hexdigest()[:24]


def run_trial(spec: TrialSpec) -> dict[str, np.ndarray]:
    """Train one learner for one trial; write the result atomically if ``spec.path`` is set.

    Returns:
        ``values`` (E,), ``policy_values`` (E,), ``lengths`` (E,), ``contradictions`` (k, 4).
    """
    model, s0 = spec.model, spec.start_state
    env = spec.env()
    env_seed, rng = spec.seeds()
    agent = make_agent(spec.method, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=spec.hyper,
                       q_bounds=(spec.q_lo, spec.q_hi), reward_range=model.reward_range, rng=rng)
    if spec.q_start is not None:
        agent.Q = np.asarray(spec.q_start, dtype=float).tolist()
    evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0])
    try:
        res = train(env, agent, episodes=spec.episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                    eval_policy_value=evaluate, gamma=model.gamma, policy_every=max(1, spec.episodes // POLICY_SNAPSHOTS))
    finally:
        env.close()
    out = {"values": res.values, "policy_values": res.policy_values, "lengths": res.lengths, "returns": res.returns,
           "policies": res.policies, "policy_episodes": res.policy_episodes, CONTRADICTIONS: contradictions_array(res.contradictions)}
    if spec.path is not None:
        atomic_save_npz(spec.path, **identity_arrays(spec), **out)
    return out


#: The arrays of a trial file that say what it was computed from: its fingerprint, and (since trial files record
#: them) the trial format and the settings (:meth:`TrialSpec.settings`, JSON), so that a stale file's cause can be named.
IDENTITY_KEYS = ("fingerprint", "trial_format", "settings")


def identity_arrays(spec: TrialSpec, fingerprint: str | None = None) -> dict[str, np.ndarray]:
    """The :data:`IDENTITY_KEYS` arrays of ``spec``'s file."""
    return {"fingerprint": np.array(fingerprint or spec.fingerprint()), "trial_format": np.array(FINGERPRINT_VERSION),
            "settings": np.array(json.dumps(spec.settings(), sort_keys=True, default=str))}


def why_stale(path: str | Path, spec: TrialSpec, expected_fingerprint: str) -> str:
    """Why the existing trial file at ``path`` is not ``spec``'s result (:func:`load_finished` returned None), in a few words.

    One of: unreadable; written by another causalnav (its trial format); computed from other settings (the first
    that differ, ``path: old -> new``); computed from other arrays (the causal bounds, the model) with the same
    settings; or, for a file from before trial files recorded their settings, other inputs or an older trial format.
    """
    from causalnav.experiments.runfolder import differences

    try:
        with np.load(path) as z:
            found = str(z["fingerprint"])
            fmt = int(z["trial_format"]) if "trial_format" in z else None
            old = json.loads(str(z["settings"])) if "settings" in z else None
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile):
        return "unreadable (cut short, empty or not a trial file)"
    if found == expected_fingerprint:
        return "unreadable (its result arrays are missing or damaged)"
    if fmt is None or old is None:
        return ("written before trial files recorded their settings, so from other inputs or an older trial format (the "
                "file does not say which)")
    if fmt != FINGERPRINT_VERSION:
        return f"written by {'an older' if fmt < FINGERPRINT_VERSION else 'a newer'} causalnav (trial format {fmt}; {FINGERPRINT_VERSION} now)"
    new = json.loads(json.dumps(spec.settings(), sort_keys=True, default=str))
    changed = differences(old, new, most=2)
    if changed:
        return f"computed from other inputs ({'; '.join(changed)})"
    return "computed from other causal bounds or another model (the same learner settings)"


def _say_stale(desc: str, causes: list[str]) -> None:
    """One line on stderr: how many trial files are recomputed, and why, per cause."""
    groups: dict[str, int] = {}
    for c in causes:
        groups[c] = groups.get(c, 0) + 1
    shown = sorted(groups.items(), key=lambda kv: -kv[1])
    parts = [f"{n} {c}" for c, n in shown[:4]] + ([f"{sum(n for _, n in shown[4:])} for other reasons"] if len(shown) > 4 else [])
    print(f"{desc}: {len(causes)} trial file(s) in the run folder are recomputed: {', '.join(parts)}", file=sys.stderr)


def load_finished(path: str | Path, expected_fingerprint: str, keys: tuple[str, ...] = RESULT_KEYS) -> dict[str, np.ndarray] | None:
    """A finished result's arrays, or None if missing, unreadable (truncated, empty, not a zip) or computed from other inputs.

    Args:
        keys: the arrays to read besides ``fingerprint`` (default: a trial's).
    """
    try:
        with np.load(path) as z:
            if str(z["fingerprint"]) != expected_fingerprint:
                return None
            out = {k: z[k] for k in keys}
            if keys == RESULT_KEYS:  # the recordings' greedy-policy snapshots and the contradicted bounds, when kept
                out.update({k: z[k] for k in (*SNAPSHOT_KEYS, CONTRADICTIONS) if k in z})
            return out
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        # A file cut short by a crash or a full disk is not a result: recompute it.
        return None


def save_trial(spec: TrialSpec, result: dict[str, np.ndarray], fingerprint: str | None = None,
               keys: tuple[str, ...] = RESULT_KEYS) -> None:
    """Write a trial's result arrays ``keys`` (and its policy snapshots) atomically to ``spec.path``, with the fingerprint of its inputs."""
    arrays = {k: result[k] for k in (*keys, *SNAPSHOT_KEYS, CONTRADICTIONS) if result.get(k) is not None}
    atomic_save_npz(spec.path, **identity_arrays(spec, fingerprint), **arrays)


def run_trials(specs: list[TrialSpec], *, workers: int, desc: str, show_progress: bool = True,
               trial_fn: Callable[[TrialSpec], dict[str, np.ndarray]] | None = None,
               backend: Backend | None = None, keys: tuple[str, ...] = RESULT_KEYS,
               on_trial: Callable[[TrialSpec, dict[str, np.ndarray]], None] | None = None) -> list[dict[str, np.ndarray]]:
    """Run trials (skipping finished ones) where ``backend`` says; results in the order of ``specs``.

    Each trial's file is written by this process as its result arrives (a Ray worker on
    another machine cannot see ``--out``), so an interrupted run keeps every finished trial.

    Args:
        specs: trial specs; one with a ``path`` whose file holds its fingerprint is reused.
        workers: processes (1: this process) when ``backend`` is None (the local backend).
        desc: the progress bar's label.
        trial_fn: a picklable function running one spec (top-level, or a ``functools.partial`` of one;
            default :func:`run_trial`).
        backend: where the trials run (default: the local pool with ``workers`` processes).
        keys: the arrays ``trial_fn`` returns, written to and read back from a trial's file.
        on_trial: called in this process with each trial's spec and result, once its file is
            written (the trials found finished first, in order); a live view's hook.
    """
    from causalnav.experiments.arguments import progress_bar

    trial_fn = trial_fn or run_trial
    backend = backend or Backend("local", workers=workers)
    results: list[dict[str, np.ndarray] | None] = [None] * len(specs)
    todo, prints = [], {}
    for i, spec in enumerate(specs):
        if spec.path:
            prints[i] = spec.fingerprint()
        done = load_finished(spec.path, prints[i], keys) if spec.path else None
        if done is None:
            todo.append(i)
        else:
            results[i] = done
    stale = [why_stale(specs[i].path, specs[i], prints[i]) for i in todo if specs[i].path and Path(specs[i].path).exists()]
    if stale:
        # Say it, and why: a resumed run whose inputs (or causalnav's trial format) changed starts those trials over.
        _say_stale(desc, stale)
    bar = progress_bar(desc, len(specs), show=show_progress, unit="trial", initial=len(specs) - len(todo))
    if on_trial is not None:
        for i, res in enumerate(results):
            if res is not None:
                on_trial(specs[i], res)

    def finished(j: int, res: dict[str, np.ndarray]) -> None:
        i = todo[j]
        results[i] = res
        if specs[i].path:
            save_trial(specs[i], res, prints[i], keys)
        if on_trial is not None:
            on_trial(specs[i], res)

    try:
        # The workers return results and never write: this process owns the output folder.
        run_tasks(trial_fn, [dataclasses.replace(specs[i], path=None) for i in todo], backend=backend,
                  on_result=finished, progress=bar.update)
    finally:
        bar.close()
    return results  # type: ignore[return-value]


def contradicted_pairs(specs: list[TrialSpec], results: list[dict[str, np.ndarray]], *,
                       cell: Callable[[int], Any] | None = None) -> dict[str, dict[str, list[list[dict[str, Any]]]]]:
    """The contradicted bounds in plain data: ``{key: {method: [per trial: [{state, action, side, episode}, ...]]}}``.

    Args:
        specs, results: as given to and returned by :func:`run_trials`.
        cell: optional map from a state index to a readable name (e.g. ``scenario.cell``).
    """
    out: dict[str, dict[str, list[list[dict[str, Any]]]]] = {}
    for spec, res in zip(specs, results):
        found = res.get(CONTRADICTIONS, np.zeros((0, 4), dtype=np.int64))
        out.setdefault(spec.key, {}).setdefault(spec.method, []).append(contradictions_records(found, cell=cell))
    return out


def stack_results(specs: list[TrialSpec], results: list[dict[str, np.ndarray]]) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Group trial results by seed key and learner: ``{key: {method: {name: array (trials, E)}}}``, in the order of ``specs``."""
    grouped: dict[tuple[str, str], list[dict[str, np.ndarray]]] = {}
    for spec, res in zip(specs, results):
        grouped.setdefault((spec.key, spec.method), []).append(res)
    out: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for (key, method), rs in grouped.items():
        out.setdefault(key, {})[method] = stack_trials(rs)
    return out


def stack_trials(results: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One learner's trials stacked: ``values``, ``policy_values``, ``lengths`` (trials, E), and ``policies``
    (trials, K, S) with ``policy_episodes`` (K,) when every trial kept the same snapshots."""
    out = {k: np.stack([x[k] for x in results]) for k in RESULT_KEYS}
    snaps = [x.get("policies") for x in results]
    if all(p is not None for p in snaps) and len({p.shape for p in snaps}) == 1:
        out["policies"] = np.stack(snaps)
        out["policy_episodes"] = results[0]["policy_episodes"]
    return out
