"""The one trial runner of every job: a trial spec, its fingerprint, atomic results, resume, and the worker pool.

A trial is one learner trained in one environment for a budget of episodes. The
environment comes from a picklable factory (:class:`TabularEnvFactory` for the
tabular MDP, :class:`SimEnvFactory` for the MuJoCo arena), so the same spec runs in
this process or in a spawned worker. Each finished trial is written atomically with a
fingerprint of everything that determines it; rerunning with the same output folder
skips finished trials and recomputes stale, missing or unreadable ones.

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
from causalnav.tabular.model import ContextualMDP, policy_value

#: Purpose tags in the seed sequences: hyperparameters are screened on seeds the
#: measurement never uses, so the choice is not fitted to the measured trials' noise.
MEASURE, TUNE = 0, 1

#: Bumped when a trial's result could differ for the same inputs; old trial files are then recomputed.
FINGERPRINT_VERSION = 3

#: The arrays a trial returns and writes.
RESULT_KEYS = ("values", "policy_values", "lengths")

#: The bounds a causal learner's own data contradicted: int array (k, 4) of state, action,
#: side (0: below Q_lo, 1: above Q_hi), 1-based episode (causalnav.agents.bound_check).
#: Written and read beside RESULT_KEYS, not stacked (its length differs between trials).
CONTRADICTIONS = "contradictions"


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
                (m.P, m.reward_values, m.reward_probs, m.rho, m.start, m.absorbing))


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
        seed: root seed. purpose: :data:`MEASURE` or :data:`TUNE`.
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

    def fingerprint(self) -> str:
        """A hash of every input of the trial (everything but ``path``)."""
        env_meta, env_arrays = self.env.identity()
        m = self.model
        meta = dict(key=self.key, method=self.method, trial=self.trial, seed=self.seed, purpose=self.purpose,
                    episodes=self.episodes, max_steps=self.max_steps, hyper=dataclasses.asdict(self.hyper),
                    hyper_type=type(self.hyper).__name__, gamma=m.gamma, timing=m.timing, start_state=self.start_state,
                    env=env_meta, q_start=self.q_start is not None, version=FINGERPRINT_VERSION)
        h = hashlib.sha256(json.dumps(meta, sort_keys=True, default=str).encode())
        extra = () if self.q_start is None else (np.asarray(self.q_start),)
        for arr in (m.P, m.reward_values, m.reward_probs, m.rho, m.start, m.absorbing, self.q_lo, self.q_hi, *env_arrays, *extra):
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
                    eval_policy_value=evaluate)
    finally:
        env.close()
    out = {"values": res.values, "policy_values": res.policy_values, "lengths": res.lengths,
           CONTRADICTIONS: contradictions_array(res.contradictions)}
    if spec.path is not None:
        atomic_save_npz(spec.path, fingerprint=np.array(spec.fingerprint()), **out)
    return out


def load_finished(path: str | Path, expected_fingerprint: str) -> dict[str, np.ndarray] | None:
    """A finished trial's arrays, or None if missing, unreadable (truncated, empty, not a zip) or computed from other inputs."""
    try:
        with np.load(path) as z:
            if str(z["fingerprint"]) != expected_fingerprint:
                return None
            return {k: z[k] for k in (*RESULT_KEYS, CONTRADICTIONS)}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None


def run_trials(specs: list[TrialSpec], *, workers: int, desc: str, show_progress: bool = True,
               trial_fn: Callable[[TrialSpec], dict[str, np.ndarray]] = run_trial) -> list[dict[str, np.ndarray]]:
    """Run trials (skipping finished ones) over ``workers`` spawned processes; results in the order of ``specs``.

    Args:
        specs: trial specs; one with a ``path`` whose file holds its fingerprint is reused.
        workers: processes (1: this process).
        desc: the progress bar's label.
        trial_fn: a picklable top-level function running one spec.
    """
    from tqdm import tqdm

    results: list[dict[str, np.ndarray] | None] = [None] * len(specs)
    todo = []
    for i, spec in enumerate(specs):
        done = load_finished(spec.path, spec.fingerprint()) if spec.path else None
        if done is None:
            todo.append(i)
        else:
            results[i] = done
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc=desc, unit="trial", disable=not show_progress,
               file=sys.stderr, dynamic_ncols=True)
    try:
        if workers <= 1 or len(todo) <= 1:
            for i in todo:
                results[i] = trial_fn(specs[i])
                bar.update()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = multiprocessing.get_context("spawn")  # fork is unsafe with threads and absent on some platforms
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
                futures = {pool.submit(trial_fn, specs[i]): i for i in todo}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update()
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
        out.setdefault(key, {})[method] = {k: np.stack([x[k] for x in rs]) for k in RESULT_KEYS}
    return out
