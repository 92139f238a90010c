"""The learner's Gymnasium environment over a tabular contextual MDP: the context acts, the learner never sees it.

Registered as ``causalnav/TabularArena-v0`` (the factory in :mod:`causalnav.registration`
builds the model from a config)::

    env = gymnasium.make("causalnav/TabularArena-v0", config="paper-transition")
    env = TabularArenaEnv(model)  # any ContextualMDP

Observations are state indices (``Discrete(S)``), actions 0-based indices (``Discrete(4)``:
0 up, 1 right, 2 down, 3 left = the paper's actions 1-4). The hidden context is drawn
at every reset, and also before every step when ``model.timing == "per_step"``; it is
never in the observation or ``info``. It is available only through
:meth:`TabularArenaEnv.hidden_context`, the ground truth for a context-aware
demonstrator. Every random draw comes from ``self.np_random`` (seeded by
``reset(seed=...)``), so two environments reset with one seed give identical episodes.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import PurePath
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from causalnav.tabular.model import ContextualMDP

_BLOCK = 1024  # uniforms drawn from np_random at a time


def discrete_action(action: Any, n_actions: int) -> int:
    """A ``Discrete(n_actions)`` action as a Python int, or a ValueError that names it.

    Accepts a Python or numpy integer (or a 0-d integer array, as ``space.sample()`` may
    give); a float such as 2.5 is refused rather than truncated to another action.
    """
    scalar = isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer)
    if type(action) is int or isinstance(action, np.integer) or scalar:
        a = int(action)
    else:
        shown = action.tolist() if isinstance(action, (np.ndarray, np.generic)) else action
        raise ValueError(f"action must be an integer in 0..{n_actions - 1}, got {shown!r} ({type(action).__name__})")
    if not 0 <= a < n_actions:
        raise ValueError(f"action must be in 0..{n_actions - 1}, got {a}")
    return a


def not_ready_error(started: bool) -> RuntimeError:
    """The error of a ``step()`` with no episode running: before the first ``reset()``, or after the episode ended.

    Gymnasium leaves a step after ``terminated``/``truncated`` unspecified; an error is kinder than a
    silent step that may pay a goal's reward again.
    """
    if started:
        return RuntimeError("step() called after the episode ended (terminated or truncated): call reset() to start a new episode")
    return RuntimeError("step() called before reset(): call reset() to start an episode")


def context_option(options: dict[str, Any] | None, n_contexts: int) -> int | None:
    """The context a ``reset(options={"context": u})`` fixes for the episode, or None (drawn from the prior as usual).

    For evaluation only (a policy's value under each context, a recording per context): the episode then runs under
    ``u`` at every step, under per-step timing too, which is the per-context MDP. A learner never passes it.

    Raises:
        ValueError: an option other than ``context``, or a context that is not a whole number in ``0..U-1``.
    """
    if not options:
        return None
    unknown = sorted(set(options) - {"context"})
    if unknown:
        raise ValueError(f"reset options are {{'context': u}} (fix the hidden context for the episode); unknown: {unknown}")
    u = options["context"]
    if u is None:
        return None
    if not (type(u) is int or isinstance(u, np.integer)) or not 0 <= int(u) < n_contexts:
        raise ValueError(f"options['context'] must be a whole number in 0..{n_contexts - 1} (the config's contexts), got {u!r}")
    return int(u)


class JsonableSpec:
    """A ``spec`` attribute whose path arguments are stored as strings, so that ``env.spec.to_json()`` works.

    ``gymnasium.make`` stores the caller's keyword arguments in the spec as given, and
    ``EnvSpec.to_json`` cannot write a ``pathlib.Path`` (``config=Path(...)``); as a string the
    path means the same to the factories, and ``gymnasium.make(env.spec)`` still rebuilds the env.
    (A loaded ``RunConfig`` passed as ``config`` stays as it is: it has no JSON form.)
    """

    @property
    def spec(self):
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value) -> None:
        if value is not None and any(isinstance(v, PurePath) for v in value.kwargs.values()):
            value = dataclasses.replace(value, kwargs={k: str(v) if isinstance(v, PurePath) else v for k, v in value.kwargs.items()})
        self.__dict__["_spec"] = value


def _cumulative(probs: np.ndarray) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """Support and cumulative probabilities of a distribution, for inverse-CDF sampling."""
    support = np.flatnonzero(probs > 0)
    cum = np.cumsum(probs[support])
    cum[-1] = 1.0  # guard against round-off: u < 1 always lands on the support
    return tuple(float(c) for c in cum), tuple(int(k) for k in support)


def _one_or_all(outcomes: tuple[tuple[float, float], ...]):
    """A reward law as the hot path reads it: the value itself if there is one, else the (cumulative, value) pairs."""
    return float(outcomes[0][1]) if len(outcomes) == 1 else outcomes


def _sample(cum: tuple[float, ...], support: tuple[int, ...], u: float) -> int:
    for c, k in zip(cum, support):
        if u < c:
            return k
    return support[-1]


def _successor_tables(model, rv: list[float]):
    """The sampling tables of a :class:`~causalnav.tabular.sparse.SparseContextualMDP`, equal to the dense
    model's: successors in increasing state order, repeated successors merged."""
    U, S, A, K = model.probs.shape
    succ = model.succ.tolist()
    probs = model.probs.tolist()
    laws = model.reward_probs
    nxt, rew = [], []
    for u in range(U):
        nu, ru = [], []
        pu = probs[u]
        for s in range(S):
            ns, rs = [], []
            for a in range(A):
                mass: dict[int, float] = {}
                slot: dict[int, int] = {}
                for k, (s2, p) in enumerate(zip(succ[s][a], pu[s][a])):
                    if p > 0:
                        mass[s2] = mass.get(s2, 0.0) + p
                        slot[s2] = k
                order = sorted(mass)
                acc, cum = 0.0, []
                for s2 in order:
                    acc += mass[s2]
                    cum.append(acc)
                cum[-1] = 1.0
                ns.append((tuple(cum), tuple(order)))
                rs.append({s2: tuple((c, rv[j]) for c, j in zip(*_cumulative(laws[u, s, a, slot[s2]]))) for s2 in order})
            nu.append(ns)
            ru.append(rs)
        nxt.append(nu)
        rew.append(ru)
    return nxt, rew


class TabularArenaEnv(JsonableSpec, gym.Env):
    """A :class:`ContextualMDP` as a Gymnasium environment, with the context hidden.

    Args:
        model: the contextual MDP to sample.
        timing: override of the context timing (``"per_episode"`` or ``"per_step"``).
        max_episode_steps: an episode is truncated after this many steps; ``None``: never by the
            environment itself (``gymnasium.make`` builds it so, and Gymnasium's ``TimeLimit``
            truncates at the spec's ``max_episode_steps``).
        render_mode: ``None`` or ``"ansi"`` (a text line with the state, never the context).

    Raises:
        ValueError: a non-positive ``max_episode_steps`` or an unknown ``render_mode``.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        model: ContextualMDP,
        *,
        timing: str | None = None,
        max_episode_steps: int | None = 100,
        render_mode: str | None = None,
    ) -> None:
        from causalnav.tabular.sparse import SparseContextualMDP

        if not isinstance(model, (ContextualMDP, SparseContextualMDP)):
            raise TypeError(f"TabularArenaEnv takes a ContextualMDP, got {type(model).__name__}; "
                            "for a config name use gymnasium.make('causalnav/TabularArena-v0', config=NAME)")
        if timing is not None and timing != model.timing:
            from dataclasses import replace

            model = replace(model, timing=timing)
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be positive (or None: no limit of the environment's own), got {max_episode_steps}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.model = model
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self._limit = sys.maxsize if max_episode_steps is None else self.max_episode_steps  # the hot path compares an int
        self.render_mode = render_mode
        U, S, A = model.n_contexts, model.n_states, model.n_actions
        self.observation_space = spaces.Discrete(S)
        self.action_space = spaces.Discrete(A)
        self._per_step = model.timing == "per_step"
        # Kernels as nested tuples of (cumulative probabilities, outcomes): sampling a step
        # is then a couple of Python comparisons instead of numpy calls.
        rv = model.reward_values.tolist()
        if isinstance(model, ContextualMDP):
            self._next = [[[_cumulative(model.P[u, s, a]) for a in range(A)] for s in range(S)] for u in range(U)]
            self._reward = [
                [[{s2: tuple((c, rv[j]) for c, j in zip(*_cumulative(model.reward_probs[u, s, a, s2])))
                   for s2 in np.flatnonzero(model.P[u, s, a] > 0).tolist()} for a in range(A)] for s in range(S)]
                for u in range(U)
            ]
        else:
            self._next, self._reward = _successor_tables(model, rv)
        # One entry per (u, s, a) for the hot path: (cumulative, successors, rewards), the reward of
        # successor k either a float (one value) or its (cumulative, value) pairs.
        self._table = [[[(cum, sup, tuple(_one_or_all(self._reward[u][s][a][s2]) for s2 in sup))
                         for a, (cum, sup) in enumerate(row)] for s, row in enumerate(self._next[u])] for u in range(U)]
        self._rho = _cumulative(model.rho)
        self._rho_cum = self._rho[0] if len(self._rho[1]) > 1 else None
        self._redraw = self._per_step and self._rho_cum is not None  # a context draw after every step
        self._redraw_now = self._redraw  # this episode's: off when reset fixed the context
        self._start = _cumulative(model.start)
        self._absorbing = model.absorbing.tolist()
        self._n_actions = int(A)
        self._buf: list[float] = []
        self._i = 0
        self._state = 0
        self._context = 0
        self._t = 0
        self._ready = False  # an episode is running
        self._started = False  # reset() was called once

    def _set_np_random(self, value: np.random.Generator) -> None:
        """Gymnasium's public ``np_random`` setter, which also drops the pre-drawn uniforms: they came from the old
        generator, and up to a block of them would otherwise be used before the new one is read."""
        gym.Env.np_random.fset(self, value)
        self._buf, self._i = [], 0

    np_random = property(gym.Env.np_random.fget, _set_np_random, doc=gym.Env.np_random.__doc__)

    def _uniform(self) -> float:
        i = self._i
        if i >= len(self._buf):
            self._buf = self.np_random.random(_BLOCK).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]

    def _draw_context(self) -> int:
        cum, sup = self._rho
        return sup[0] if len(sup) == 1 else _sample(cum, sup, self._uniform())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        """Start an episode: draw the start state and the hidden context. ``info`` is empty.

        ``options={"context": u}`` fixes the hidden context for the whole episode (evaluation: :func:`context_option`).
        """
        fixed = context_option(options, len(self._table))
        super().reset(seed=seed)
        if seed is not None:
            self._buf, self._i = [], 0  # a new seed starts a new stream
        cum, sup = self._start
        self._state = sup[0] if len(sup) == 1 else _sample(cum, sup, self._uniform())
        self._context = self._draw_context() if fixed is None else fixed
        self._redraw_now = self._redraw and fixed is None
        self._t = 0
        self._ready = self._started = True
        return self._state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        """Move under the hidden context. ``terminated`` on entering (or staying in) an absorbing state."""
        if not self._ready:
            raise not_ready_error(self._started)
        # A learner's Python int takes the short way; anything else is checked (and a float refused).
        a = action if type(action) is int and 0 <= action < self._n_actions else discrete_action(action, self._n_actions)
        # The hot path: the draws of _uniform / _sample inlined, in the same order (next state,
        # then reward, then the next context), so a seed gives the same episodes as before.
        cum, sup, rewards = self._table[self._context][self._state][a]
        buf, i = self._buf, self._i
        k = 0
        if len(sup) > 1:
            if i >= len(buf):
                buf = self._buf = self.np_random.random(_BLOCK).tolist()
                i = 0
            x = buf[i]
            i += 1
            last = len(cum) - 1
            while k < last and x >= cum[k]:
                k += 1
        s2 = sup[k]
        r = rewards[k]
        if r.__class__ is not float:
            if i >= len(buf):
                buf = self._buf = self.np_random.random(_BLOCK).tolist()
                i = 0
            x = buf[i]
            i += 1
            pairs = r
            r = pairs[-1][1]
            for c, v in pairs:
                if x < c:
                    r = v
                    break
        self._state = s2
        t = self._t = self._t + 1
        if self._redraw_now:
            rho = self._rho_cum
            if i >= len(buf):
                buf = self._buf = self.np_random.random(_BLOCK).tolist()
                i = 0
            x = buf[i]
            i += 1
            u, last = 0, len(rho) - 1
            while u < last and x >= rho[u]:
                u += 1
            self._context = self._rho[1][u]
        self._i = i
        terminated = self._absorbing[s2]
        truncated = not terminated and t >= self._limit
        if terminated or truncated:
            self._ready = False
        return s2, r, terminated, truncated, {}

    def hidden_context(self) -> int:
        """The context that governs the next step. Ground truth for the context-aware demonstrator only; a learner must not call it."""
        return self._context

    def render(self) -> str | None:
        if self.render_mode == "ansi":
            return f"t={self._t} state={self._state}\n"
        return None
