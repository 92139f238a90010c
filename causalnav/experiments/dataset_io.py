"""Demonstrator datasets for ``causalnav collect`` and ``causalnav bounds``: CSV or Minari, collected in the tabular model or the simulator, read back against a run config.

What a config declares about its world, and every dataset is checked against
(:func:`declarations`): the reward alphabet; the terminal states (goals and
``scenario.terminal``); the transition support (one arena move, or ``bounds.support_radius``
moves where the config says so).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from causalnav.experiments import seeds
from causalnav.experiments.config import RunConfig
from causalnav.tabular.dataset import DatasetError, load_dataset, write_dataset
from causalnav.tabular.demonstrator import Transitions, collect_with_contexts, demonstrator_policy
from causalnav.tabular.scenario import Scenario
from causalnav.tabular.support import support_mask


@dataclass(frozen=True)
class Declarations:
    """What the config says the data may contain.

    Attributes:
        reward_values: the reward alphabet, shape (R,).
        terminal: the config's terminal states (goals, ``scenario.terminal``), shape (S,).
        support_radius: arena moves one record may cover, per state, shape (S,).
        support: the declared transition support, shape (S, S).
        cell_size: metres per cell, for continuous positions (``mujoco.cell_size``, else 1).
    """

    reward_values: np.ndarray
    terminal: np.ndarray
    support_radius: np.ndarray
    support: np.ndarray
    cell_size: float

    def loader_kwargs(self) -> dict[str, Any]:
        return {"reward_values": self.reward_values, "terminal": self.terminal, "support": self.support, "support_radius": self.support_radius}


def declarations(config: RunConfig, scenario: Scenario) -> Declarations:
    radius = config.support_radii(scenario.arena)
    return Declarations(
        reward_values=scenario.model.reward_values,
        terminal=scenario.model.absorbing.copy(),
        support_radius=radius,
        support=support_mask(scenario.arena, radius),
        cell_size=config.mujoco.cell_size if config.mujoco is not None else 1.0,
    )


@dataclass(frozen=True)
class LoadedRecords:
    """A dataset read against a config.

    Attributes:
        records: context-free records.
        contexts: the hidden context per record (Minari ``infos``, only when asked), else ``None``.
        source: ``"csv"`` or ``"minari"``. name: what the user gave.
    """

    records: Transitions
    contexts: np.ndarray | None
    source: Literal["csv", "minari"]
    name: str


def load_records(spec: str, config: RunConfig, scenario: Scenario, *, with_context: bool = False,
                 ignore_columns: Sequence[str] = (), cell_size: float | None = None) -> LoadedRecords:
    """A CSV file (plain or gzipped), a Minari dataset folder, or a local Minari dataset id, validated against the config.

    Args:
        ignore_columns: (CSV) columns left unread, such as a log's timestamp.
        cell_size: metres per cell to lift positions with: for a Minari dataset of positions in place of the config's
            ``mujoco.cell_size``; for a CSV, given only if its x, y, next_x, next_y are positions in metres (else cells).

    Raises:
        DatasetError: naming the file and line (or episode and step) and what to do.
    """
    d = declarations(config, scenario)
    if cell_size is not None:
        d = replace(d, cell_size=float(cell_size))
    p = Path(spec)
    if p.is_file():
        if with_context:
            raise DatasetError(f"{spec}: a CSV file has no context column (by design); --compare-context needs a Minari dataset written by `causalnav collect --format minari`")
        # A CSV holds cells unless the user gives the metres per cell: then its x, y, next_x, next_y are positions.
        recs = load_dataset(p, scenario.arena, ignore_columns=ignore_columns, cell_size=cell_size, **d.loader_kwargs())
        return LoadedRecords(recs, None, "csv", spec)
    if ignore_columns:
        raise DatasetError(f"{spec}: --ignore-columns applies to a CSV file (a Minari dataset has no columns)")
    from causalnav.sim.minari_io import minari_data_dir, read_minari

    if minari_data_dir(spec) is None:
        if p.is_dir():
            raise DatasetError(f"{spec} is a folder but not a Minari dataset (no data/metadata.json in it); give a CSV file or a Minari dataset")
        raise DatasetError(f"dataset {spec} does not exist: give a CSV file, a Minari dataset folder, or a local Minari dataset id")
    got = read_minari(spec, scenario.arena, cell_size=d.cell_size, with_context=with_context, cell_size_given=cell_size is not None,
                      **d.loader_kwargs())
    return LoadedRecords(got.records, got.contexts, "minari", spec)


@dataclass(frozen=True)
class Collection:
    """Demonstrator data and what a Minari dataset of it needs.

    Attributes:
        records, contexts: the context-free records and (apart) their hidden contexts, shape (N,).
        start_obs, end_obs: the observation before and after each record: state indices
            (tabular), or ``[x, y, vx, vy]`` (simulator), shape (N,) or (N, 4).
        source: ``"tabular"`` or ``"mujoco"``.
    """

    records: Transitions
    contexts: np.ndarray
    start_obs: np.ndarray
    end_obs: np.ndarray
    source: Literal["tabular", "mujoco"]


def collect_demonstrator(config: RunConfig, scenario: Scenario, *, source: Literal["tabular", "mujoco"], episodes: int,
                         episode_length: int, mode: str, seed: int) -> Collection:
    """The config's demonstrator in the tabular model, or in the MuJoCo simulator (macro-steps through ``mujoco.rollout``).

    In both, the demonstrator's policy is the config's, on the tabular model (its rules, and
    per-context value iteration on the scenario's model elsewhere); ``causalnav run`` plans
    on the Monte Carlo lifted model instead.
    """
    policy = demonstrator_policy(scenario, config.demonstrator)
    rng = np.random.default_rng([seed, seeds.COLLECT])
    if source == "tabular":
        recs, ctx = collect_with_contexts(scenario, policy, episodes=episodes, episode_length=episode_length, rng=rng, mode=mode)
        return Collection(recs, ctx, recs.state, recs.next_state, "tabular")
    from causalnav.configio import ConfigError

    if config.mujoco is None:
        raise ConfigError(f"{config.scenario.name}: --source mujoco needs a [mujoco] table (see runs/mujoco-wind.toml)")
    from causalnav.sim.collect import collect_demonstrations
    from causalnav.sim.macro import BatchStepper
    from causalnav.sim.physics import Physics
    from causalnav.sim.task import ArenaTask

    task = ArenaTask.build(config.scenario, config.mujoco)
    physics = Physics.build(task.arena, config.mujoco, goals=task.goals_by_name(), wind_cells=list(task.wind_of))
    got = collect_demonstrations(task, BatchStepper(physics), policy, episodes=episodes, episode_length=episode_length, mode=mode, rng=rng)
    v = config.mujoco.max_speed
    start = np.concatenate([got.start, np.clip(got.start_velocity, -v, v)], axis=1)
    end = np.concatenate([got.end, np.clip(got.end_velocity, -v, v)], axis=1)
    return Collection(got.records, got.contexts, start, end, "mujoco")


def write_collection(out: Path, col: Collection, config: RunConfig, scenario: Scenario, *, fmt: Literal["csv", "minari"], dataset_id: str) -> Path:
    """Write a collection as CSV (records only) or as a Minari dataset (the hidden context only in ``infos``)."""
    if fmt == "csv":
        return write_dataset(out, col.records, scenario.arena)
    from causalnav.sim.minari_io import CONTEXT_NOTE, cell_observation_space, episodes_from_records, position_observation_space, write_minari

    arena = scenario.arena
    if col.source == "tabular":
        space, what = cell_observation_space(arena), "the cell's state index (Discrete(S), cells sorted by (y, x), bottom row first)"
        extra: dict[str, Any] = {"causalnav_observation": "state_index"}
    else:
        M = config.mujoco
        space, what = position_observation_space(arena, M.cell_size, M.max_speed), "the PointArena-v1 observation [x, y, vx, vy] (m, m/s) after each macro-step"
        extra = {"causalnav_observation": "position", "causalnav_cell_size": M.cell_size}
    extra.update({"causalnav_config": config.scenario.name, "causalnav_source": col.source, "causalnav_reward_alphabet": scenario.model.reward_values.tolist(),
                  "causalnav_context_timing": scenario.model.timing})
    description = (
        f"The context-aware demonstrator of causalnav config {config.scenario.name!r} ({col.source} model). Observations: {what}; "
        f"actions: the macro-action, 0 up, 1 right, 2 down, 3 left. {CONTEXT_NOTE}"
    )
    return write_minari(out, episodes_from_records(col.records, col.contexts, start_obs=col.start_obs, end_obs=col.end_obs),
                        dataset_id=dataset_id, observation_space=space, description=description, extra_metadata=extra)


def context_check(records: Transitions, contexts: np.ndarray, scenario: Scenario, intervals) -> dict[str, Any]:
    """The bounds against the hidden contexts the dataset recorded (ground truth, for evaluation).

    From context-labelled records, the plug-in ``sum_u rho(u) P_hat(. | s, a, u)`` and
    ``sum_u rho(u) E_hat[r | s, a, u]`` estimate the interventional quantities; a pair is
    checked where every context has a record at ``(s, a)``. Also the data's context mix
    beside the prior (with per-episode contexts and trajectories they differ).

    Returns:
        ``{"context_frequencies", "prior", "pairs_checked", "pairs_inside", "outside": [[x, y, action], ...]}``.
    """
    m = scenario.model
    U, S, A = m.n_contexts, m.n_states, m.n_actions
    if contexts.size and (contexts.min() < 0 or contexts.max() >= U):
        raise DatasetError(f"infos['context'] holds {int(contexts.max())}, but the config has {U} contexts (0..{U - 1})")
    n = np.zeros((U, S, A))
    np.add.at(n, (contexts, records.state, records.action), 1.0)
    trans = np.zeros((U, S, A, S))
    np.add.at(trans, (contexts, records.state, records.action, records.next_state), 1.0)
    rew = np.zeros((U, S, A))
    np.add.at(rew, (contexts, records.state, records.action), records.reward)
    seen = (n > 0).all(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        P_u = trans / n[..., None]
        r_u = rew / n
    P_est = np.einsum("u,usat->sat", m.rho, np.nan_to_num(P_u))
    r_est = np.einsum("u,usa->sa", m.rho, np.nan_to_num(r_u))
    tol = 1e-9
    inside = ((intervals.r_lo - tol <= r_est) & (r_est <= intervals.r_hi + tol)
              & ((intervals.p_lo - tol <= P_est) & (P_est <= intervals.p_hi + tol)).all(-1))
    live = seen & ~m.absorbing[:, None]
    out = np.argwhere(live & ~inside)
    freq = np.bincount(contexts, minlength=U) / max(len(contexts), 1)
    return {
        "context_frequencies": freq.tolist(),
        "prior": m.rho.tolist(),
        "pairs_checked": int(live.sum()),
        "pairs_inside": int((live & inside).sum()),
        "outside": [[*map(int, scenario.arena.cell_of(s)), int(a) + 1] for s, a in out],
    }


def plausibility_warnings(config: RunConfig, scenario: Scenario, recs: Transitions) -> list[str]:
    """What loads cleanly but makes the bounds silently about something else, one sentence each.

    Trajectories under a per-episode context (the bounds' assumption fails), action labels that do not fit the moves,
    moves the config's model never makes (not for configs with a simulator, whose moves the tabular model only
    approximates) and rewards it never pays on a transition (:mod:`causalnav.tabular.dataset_checks`). Shared by
    ``causalnav bounds`` and ``causalnav datasize --dataset``.
    """
    from causalnav.tabular.arena import ACTION_NAMES
    from causalnav.tabular.dataset_checks import action_direction_mismatches, is_trajectory_data, model_mismatches

    m = scenario.model
    arena = scenario.arena
    found: list[str] = []
    if m.timing == "per_episode" and is_trajectory_data(recs, m.absorbing):
        found.append("the records are trajectories (episodes of several records, or consecutive records that chain) and the config "
                     "draws the context once per episode "
                     "(scenario.context_timing = \"per_episode\"): the bounds assume that the context at a record is independent of "
                     "the state it was drawn at (a context redrawn every step, or independent (state, context) samples); along "
                     "trajectories the demonstrator's visits depend on the context, so these bounds can exclude the truth. Collect "
                     "independent samples (causalnav collect --mode independent), or, if your context is redrawn every step, "
                     "say so in the config (context_timing = \"per_step\")")
    misfits = action_direction_mismatches(recs, arena)
    if misfits:
        each = "; ".join(f"action {d.action} ({ACTION_NAMES[d.action]}) went {ACTION_NAMES[d.likely]} in {100 * d.likely_share:.0f} % "
                         f"of its {d.moved} records that moved ({ACTION_NAMES[d.action]}: {100 * d.own_share:.0f} %)" for d in misfits)
        found.append(f"the action labels do not fit the moves: {each}. The file's actions may be numbered otherwise than 1 up, "
                     "2 right, 3 down, 4 left, or its y axis flipped (y grows upwards: the map's bottom row is y = 0); every row "
                     "of such an action bounds another action")
    mm = model_mismatches(recs, m)

    def move(i: int) -> str:
        return (f"{list(arena.cell_of(int(recs.state[i])))} {ACTION_NAMES[int(recs.action[i]) + 1]} -> "
                f"{list(arena.cell_of(int(recs.next_state[i])))}")

    # With a [mujoco] table the data may come from the simulator, whose moves the tabular model only approximates
    # (a storm gust carries the robot two cells); its payouts are the model's, so the reward check stays.
    if mm.impossible_moves and config.mujoco is None:
        found.append(f"{mm.impossible_moves} record(s) make a move the config's model never makes (first: "
                     f"{move(mm.first_impossible)}); the data may come from another arena or config. The bounds use the "
                     "data, not the model's probabilities, but the printed true return is the config model's")
    if mm.unpaid_rewards:
        i = mm.first_unpaid
        found.append(f"{mm.unpaid_rewards} record(s) have a reward the config's model never pays on their transition (first: "
                     f"{move(i)} with reward {float(recs.reward[i])}, where the model pays {list(mm.paid_there)}); check "
                     "the reward convention against the config's step_reward and goal payouts")
    return found


def records_digest(recs: Transitions) -> str:
    """A SHA-256 of the records' arrays, so that a resumed run knows its dataset file changed."""
    import hashlib

    h = hashlib.sha256()
    for a in (recs.state, recs.action, recs.next_state, recs.reward):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
