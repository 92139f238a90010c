"""Learners that use the causal bounds beyond the paper's clipping: action elimination, optimism from the bounds, shaping by them, and sound combinations.

Every learner here takes ``q_bounds = (Q_lo, Q_hi)`` (shape (S, A) each) and keeps its
baseline's guarantee whenever ``Q_lo <= Q* <= Q_hi``:

- Action elimination (after Even-Dar, Mannor & Mansour, JMLR 2006, with the
  demonstrator's bounds in place of learned ones): ``a`` is out at ``s`` when
  ``Q_hi(s, a) < max_b Q_lo(s, b)``. Then ``Q*(s, a) <= Q_hi(s, a) < Q_lo(s, b) <= V*(s)``:
  ``a`` is strictly suboptimal, so the MDP restricted to the surviving actions has the
  same optimal values and keeps every optimal action. The learner runs on that reduced
  MDP: an eliminated action is never explored, chosen, bootstrapped from or reported.
  All four matter: a learner that only stops *choosing* eliminated actions still reads
  their never-updated entries in ``max_a' Q(s', a')`` and in its greedy policy, and is
  trapped as soon as its estimate of the optimal action falls below them (measured: a
  CB-UCB-Q that eliminated in ``act`` only looped forever in 9 of 10 reward-scenario
  trials; its optimal action at [4, 3] had fallen to -0.39 after two missed goals,
  below its own ``Q_lo`` of 1.94, while the eliminated action's untouched entry held
  1.13 and propped up the self-loops at 0.02). And the lower bounds that eliminate must
  bound the learner's own estimates too: every surviving estimate is held at or above
  its ``Q_lo``. That alone already defuses the trap above (the survivors then dominate
  every eliminated entry), and it keeps a wrong ``Q_lo`` from repelling the learner
  from the data that would refute it (see :class:`CBEQLearning`).
- Optimism from the bounds (:class:`BOUCBQLearning`): UCB-Q started at ``Q_hi``, its
  per-visit bonus never larger than the width ``Q_hi - Q_lo`` (a pair the bounds pin
  down needs no exploration bonus), its estimates held in ``[Q_lo, Q_hi]``.
- A safe report (:class:`SRCBCQLearning`): CBC-Q acts and learns as published, and a second
  table, started at ``Q_lo`` and learnt from the same transitions, gives the reported
  greedy policy: the bounds' max-min policy before any data, never worth less than
  ``V_lo`` at the start, and exploration that does not depend on that start.
- Shaping by the bounds (:class:`SHUCBQLearning`): Q-UCB with the potential-based
  shaping ``F(s, s') = gamma V_hi(s') - V_hi(s)`` of Li, Zhang & Bareinboim (ICML 2025),
  in their "clip with bound" mode.

Each also runs the bound test of :mod:`causalnav.agents.bound_check` (``hyper.bound_check``,
on by default): a bound the learner's own transitions contradict is widened to the
trivial bound, which can bring an eliminated action back.
"""

from __future__ import annotations

import math

import numpy as np

from causalnav.agents.bound_check import ChecksItsBounds
from causalnav.agents.hyper import QLearningHyper, UCBQHyper
from causalnav.agents.learners import (
    CBCQLearning,
    QLearning,
    UCBQLearning,
    _argmax_random_tie,
    _restarted_on_drop,
    greedy_action,
)

_TIE = 1e-9  # an action is eliminated only when its upper bound is below the best lower bound by more than rounding


def surviving_actions(lo: list[float], hi: list[float]) -> list[int]:
    """The actions not eliminated at one state: ``[a : Q_hi(s, a) >= max_b Q_lo(s, b)]``, ascending; never empty.

    Args:
        lo, hi: ``Q_lo(s, .)`` and ``Q_hi(s, .)``, length A.
    """
    best = max(lo)
    return [a for a in range(len(hi)) if hi[a] >= best - _TIE]


def eliminated_mask(q_lo: np.ndarray, q_hi: np.ndarray) -> np.ndarray:
    """Shape (S, A) bool: True where ``Q_hi(s, a) < max_b Q_lo(s, b)`` (the pairs an eliminating learner never takes)."""
    q_lo, q_hi = np.asarray(q_lo, dtype=float), np.asarray(q_hi, dtype=float)
    return q_hi < q_lo.max(axis=1, keepdims=True) - _TIE


class CBEQLearning(ChecksItsBounds, QLearning):
    """Q-learning with causal action elimination (CBE-Q).

    Epsilon-greedy over the surviving actions ``A(s) = {a : Q_hi(s, a) >= max_b Q_lo(s, b)}``,
    the Q-learning step with the bootstrap over them, and each surviving estimate held at
    or above its own lower bound::

        Q(s, a) <- max(Q_lo(s, a), (1 - alpha_n) Q(s, a) + alpha_n (r + gamma * max_{a' in A(s')} Q(s', a')))

    The floor is elimination's premise held by the learner's own estimates: ``a`` is out
    because ``Q_hi(s, a) < Q_lo(s, b) <= Q*(s, b)``, so the learner must not value ``b``
    below ``Q_lo(s, b)`` either. Without it, a wrong ``Q_lo`` that eliminates the optimal
    action repels the learner: the state's estimate sinks, the state is no longer
    visited, and the data that would refute the bound never come (measured in the
    paper's reward scenario: trapped in both trials tried; with the floor the lure holds
    until the bound test refutes it). A floor on the state's value instead of on each
    pair is not enough: it props up self-loops above the noisy estimate of the action
    that realises ``V_lo`` (measured: a UCB learner bumping into a wall for ever).

    Guarantee: Q-learning on the reduced MDP, which has the optimal values and actions of
    the full one when the bounds contain ``Q*``; the projection onto ``[Q_lo, inf)``, a set
    that contains ``Q*``, moves no estimate away from it; every surviving pair is still
    explored infinitely often, so the greedy policy converges to an optimal one
    (Watkins & Dayan 1992).

    Args:
        q_bounds: ``(Q_lo, Q_hi)``, each shape (S, A).
        reward_range: ``(r_min, r_max)``; the bound test needs it (None: no test).
    """

    name = "cbe_q"
    cap = False
    """Also cap every update at ``Q_hi`` (CBC-Q's clipping, both sides)."""

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: QLearningHyper, rng: np.random.Generator,
                 q_bounds: tuple[np.ndarray, np.ndarray], reward_range: tuple[float, float] | None = None) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, rng=rng)
        lo, hi = self._adopt_bounds(q_bounds, n_states=n_states, n_actions=n_actions, hyper=hyper, gamma=gamma,
                                    reward_range=reward_range)
        self.Q = np.clip(np.array(self.Q), lo, hi if self.cap else None).tolist()
        self.keep: list[list[int]] = [surviving_actions(self.lo[s], self.hi[s]) for s in range(n_states)]

    def _best(self, s: int) -> float:
        row, keep = self.Q[s], self.keep[s]
        return max(row) if len(keep) == self.n_actions else max([row[b] for b in keep])

    def act(self, s: int) -> int:
        """Epsilon-greedy over the surviving actions at ``s`` (``hyper.probe``: sometimes any action)."""
        if (probed := self._probed_action()) is not None:
            return probed
        nxt = self._u.next
        keep = self.keep[s]
        if nxt() < self._eps:
            return keep[int(nxt() * len(keep))]
        row = self.Q[s]
        if len(keep) == self.n_actions:
            return _argmax_random_tie(row, nxt())
        return keep[_argmax_random_tie([row[b] for b in keep], nxt())]

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        n = self.N[s][a] + 1
        self.N[s][a] = n
        alpha = n ** -self._omega
        row = self.Q[s]
        w = 0.0 if terminated else self._best(s2)
        q = row[a] + alpha * ((r if terminated else r + self.gamma * w) - row[a])
        lo, hi = self.lo[s][a], self.hi[s][a]
        if self.cap and q > hi:
            q = hi
        row[a] = lo if q < lo else q
        if self._monitor is not None and self._monitor.observe(s, a, r, s2, w, terminated):
            row[a] = self._monitor.restart(row[a])
            for x in self._monitor.changed:  # a widened bound may bring actions back
                self.keep[x] = surviving_actions(self.lo[x], self.hi[x])

    def value(self, s: int) -> float:
        """``V_hat(s) = max_{a in A(s)} Q(s, a)``."""
        return self._best(s)

    def greedy_policy(self) -> np.ndarray:
        """Greedy actions among the survivors, shape (S,), ties (:data:`TIE_TOLERANCE`) to the lowest index."""
        return np.array([keep[greedy_action([row[b] for b in keep])] for row, keep in zip(self.Q, self.keep)], dtype=np.int64)


class CBCEQLearning(CBEQLearning):
    """CBC-Q with causal action elimination: CBE-Q whose updates are also capped at ``Q_hi`` (CBC-Q's projection onto the box).

    The projection onto a box that contains ``Q*`` moves no estimate away from ``Q*``; on
    the reduced MDP the surviving estimates then lie in ``[Q_lo, Q_hi]``.
    """

    name = "cbce_q"
    cap = True


class _BoundedUCBQ(ChecksItsBounds, UCBQLearning):
    """UCB-Q (paper form by default, see :class:`UCBQLearning`) with the uses of the bounds its subclasses switch on.

    The step, with ``A(s)`` the surviving actions (all of them unless ``eliminate``)::

        b = b_k                       (min(b_k, Q_hi(s, a) - Q_lo(s, a)) if width_bonus)
        q = (1 - alpha_k) Q(s, a) + alpha_k (r + b + gamma * max_{a' in A(s')} Q_hat(s', a'))
        q <- min(q, Q_hi(s, a))       if cap
        q <- max(q, Q_lo(s, a))       if floor
        Q(s, a) <- q;  Q_hat(s, a) <- q  (or min(Q_hat, q) with hyper.running_minimum)

    Acting is greedy on ``Q_hat`` over ``A(s)``. An action brought back by a widened bound
    that was never tried restarts at the learner's optimistic start value.
    """

    eliminate = False
    cap = False
    floor = False
    width_bonus = False
    start_at_q_hi = False
    """Start at ``Q_hi`` (else at ``r_max / (1 - gamma)``, capped at ``Q_hi`` if ``cap``)."""

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: UCBQHyper, reward_range: tuple[float, float],
                 rng: np.random.Generator, q_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, reward_range=reward_range, rng=rng)
        self._adopt_bounds(q_bounds, n_states=n_states, n_actions=n_actions, hyper=hyper, gamma=gamma, reward_range=reward_range)
        self._q0 = float(reward_range[1]) / (1.0 - gamma)
        everything = list(range(n_actions))
        self.keep: list[list[int]] = [surviving_actions(self.lo[s], self.hi[s]) if self.eliminate else everything
                                      for s in range(n_states)]
        self.Q = [[self._start(s, a) for a in range(n_actions)] for s in range(n_states)]
        self.Q_hat = [list(row) for row in self.Q]

    def _start(self, s: int, a: int) -> float:
        q = self.hi[s][a] if self.start_at_q_hi else (min(self._q0, self.hi[s][a]) if self.cap else self._q0)
        return max(q, self.lo[s][a]) if self.floor else q

    def _best(self, s: int) -> float:
        row, keep = self.Q_hat[s], self.keep[s]
        return max(row) if len(keep) == self.n_actions else max([row[b] for b in keep])

    def act(self, s: int) -> int:
        """Greedy on ``Q_hat`` over the surviving actions at ``s`` (``hyper.probe``: sometimes any action)."""
        if (probed := self._probed_action()) is not None:
            return probed
        nxt = self._u.next
        row, keep = self.Q_hat[s], self.keep[s]
        if len(keep) == self.n_actions:
            return _argmax_random_tie(row, nxt())
        return keep[_argmax_random_tie([row[b] for b in keep], nxt())]

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        k = self.N[s][a] + 1
        self.N[s][a] = k
        H = self.horizon
        alpha = (H + 1.0) / (H + k)
        w = 0.0 if terminated else self._best(s2)
        b = self.bonus(k)
        lo, hi = self.lo[s][a], self.hi[s][a]
        if self.width_bonus and b > hi - lo:
            b = hi - lo
        q = (1.0 - alpha) * self.Q[s][a] + alpha * (r + b + self.gamma * w)
        if self.cap and q > hi:
            q = hi
        if self.floor and q < lo:
            q = lo
        self.Q[s][a] = q
        row = self.Q_hat[s]
        if q < row[a] or not self._running_minimum:
            row[a] = q
        if self._monitor is not None and self._monitor.observe(s, a, r, s2, w, terminated):
            if _restarted_on_drop(self):
                return
            self.Q[s][a] = row[a] = self._monitor.restart(row[a])
            for x in self._monitor.changed:
                self._widened(x)

    def restart_as_baseline(self) -> None:
        """UCB-Q afresh on the dropped (trivial) bounds: every action back, every estimate at its start, every count 0."""
        super().restart_as_baseline()
        self.keep = [list(range(self.n_actions)) for _ in range(self.n_states)]
        self.Q = [[self._start(s, a) for a in range(self.n_actions)] for s in range(self.n_states)]
        self.Q_hat = [list(row) for row in self.Q]

    def _widened(self, s: int) -> None:
        if not self.eliminate:
            return
        before = set(self.keep[s])
        self.keep[s] = surviving_actions(self.lo[s], self.hi[s])
        for a in self.keep[s]:
            if a not in before and self.N[s][a] == 0:
                self.Q[s][a] = self.Q_hat[s][a] = self._start(s, a)  # untried: as optimistic as any untried action

    def value(self, s: int) -> float:
        """``V_hat(s) = max_{a in A(s)} Q_hat(s, a)``."""
        return self._best(s)

    def greedy_policy(self) -> np.ndarray:
        """Greedy actions on ``Q_hat`` among the survivors, shape (S,), ties (:data:`TIE_TOLERANCE`) to the lowest index."""
        return np.array([keep[greedy_action([row[b] for b in keep])] for row, keep in zip(self.Q_hat, self.keep)],
                        dtype=np.int64)


class CBEUCBQLearning(_BoundedUCBQ):
    """UCB-Q with causal action elimination (CBE-UCB-Q): UCB-Q on the MDP reduced to the surviving actions.

    Greedy on ``Q_hat`` over ``A(s) = {a : Q_hi(s, a) >= max_b Q_lo(s, b)}``, bootstrapping
    from ``max_{a' in A(s')} Q_hat(s', a')``, every estimate held at or above its ``Q_lo``
    (elimination's premise held by the learner's own estimates, see :class:`CBEQLearning`);
    nothing else changes (start at ``r_max / (1 - gamma)``, Dong et al.'s bonus).
    Guarantee: UCB-Q's, on the reduced MDP, whose optimal values and actions are those of
    the full one when the bounds contain ``Q*``; a floor below ``Q*`` cannot undo optimism.
    """

    name = "cbe_ucb_q"
    eliminate = True
    floor = True


class BOUCBQLearning(_BoundedUCBQ):
    """UCB-Q whose optimism comes from the bounds (BO-UCB-Q).

    ``Q_hat`` starts at ``Q_hi`` instead of ``r_max / (1 - gamma)``; the bonus at a visit is
    ``min(b_k, Q_hi(s, a) - Q_lo(s, a))``; every update is projected onto ``[Q_lo, Q_hi]``.
    When the bounds contain ``Q*`` the start is optimistic, the projection moves an
    estimate only towards ``Q*`` (it cannot push an estimate that is above ``Q*`` below it,
    nor one below ``Q_lo`` further from it), and a pair whose bounds coincide is left at
    its known value instead of being explored.
    """

    name = "bo_ucb_q"
    cap = True
    floor = True
    width_bonus = True
    start_at_q_hi = True


class CBECBUCBQLearning(_BoundedUCBQ):
    """CB-UCB-Q with causal action elimination, made sound.

    CB-UCB-Q (start at ``min(r_max / (1 - gamma), Q_hi)``, estimates capped at ``Q_hi``)
    run on the MDP reduced to the surviving actions: eliminated actions are out of the
    behaviour, of the bootstrap ``max``, of ``V_hat`` and of the greedy policy, and every
    estimate is also held at or above its ``Q_lo``, so that ``max_{a in A(s)} Q_hat(s, a)
    >= V_lo(s)``, the value the elimination rule compares against: CBE-UCB-Q with CB-UCB-Q's cap.
    The naive combination (eliminating only in ``act``) is trapped; see the module docstring.
    """

    name = "cbe_cb_ucb_q"
    eliminate = True
    cap = True
    floor = True


class SHUCBQLearning(ChecksItsBounds, UCBQLearning):
    """Q-UCB with potential-based reward shaping by ``V_hi`` (SH-UCB-Q), after Li, Zhang & Bareinboim (ICML 2025).

    Their Q-UCB (CausalAILab/Causal-RL, ``reward_shaping/q_ucb.py``) learns on the shaped
    reward ``r + Phi(s') - Phi(s)`` with ``Phi = V_hi`` (the causal upper value bound) from a
    zero table, and in their "clip with bound" mode bounds the bootstrap value by the
    upper bound and scales the bonus by the largest potential instead of the horizon.
    This is the discounted version on :class:`UCBQLearning`'s step (Ng, Harada & Russell
    1999 shaping)::

        Phi(s)     = V_hi(s) = max_a Q_hi(s, a)      (fixed at the start; Phi(terminal) = 0)
        F          = gamma * Phi(s') - Phi(s)        (-Phi(s) on a terminal step)
        V'(s')     = min(max_a Q'(s', a), V_hi(s') - Phi(s'))    (0 if s' is terminal)
        Q'(s, a) <- (1 - alpha_k) Q'(s, a) + alpha_k (r + F + b'_k + gamma * V'(s'))
        b'_k       = c * spread * sqrt(H * iota(k) / k),  spread = max(0, max_s V_hi) - min(0, min_s V_lo)

    from ``Q' = 0``. Shaped optimal values are ``Q*(s, a) - V_hi(s)``, which lie in
    ``[Q_lo(s, a) - V_hi(s), 0]`` when the bounds contain ``Q*``, so the zero start is
    optimistic. ``spread`` is the range of values the bounds allow (terminal states
    count 0), in the role that the a-priori range ``(r_max - r_min) / (1 - gamma)``
    plays in UCB-Q's bonus, as Li et al. put the largest potential where Q-UCB has the horizon. Shaping leaves the optimal
    policies unchanged for any potential, and with ``Q' = Q - Phi`` this learner is
    UCB-Q started at ``Q(s, a) = V_hi(s)`` with its bootstrap value capped at ``V_hi``
    (Wiewiora 2003): optimism at the level of the state's bound rather than the pair's.
    ``V_hat``, ``q_table`` and the bound test are in unshaped terms (``Q' + Phi``).

    Args:
        q_bounds: ``(Q_lo, Q_hi)``, each shape (S, A).
    """

    name = "sh_ucb_q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: UCBQHyper, reward_range: tuple[float, float],
                 rng: np.random.Generator, q_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, reward_range=reward_range, rng=rng)
        lo, hi = self._adopt_bounds(q_bounds, n_states=n_states, n_actions=n_actions, hyper=hyper, gamma=gamma,
                                    reward_range=reward_range)
        self.phi: list[float] = hi.max(axis=1).tolist()
        # Li et al. scale the bonus by the largest potential in place of the horizon: the
        # values' range that the bounds imply, where UCB-Q uses the a-priori span / (1 - gamma).
        spread = max(0.0, float(hi.max(axis=1).max())) - min(0.0, float(lo.max(axis=1).min()))
        self._bonus_coef = hyper.bonus_scale * spread * math.sqrt(self.horizon)
        self.Q = [[0.0] * n_actions for _ in range(n_states)]
        self.Q_hat = [[0.0] * n_actions for _ in range(n_states)]
        # The cap's V_hi: the monitor's, which a widened bound raises; the potential stays fixed.
        self._vhi: list[float] = self._monitor.vhi if self._monitor is not None else list(self.phi)

    def act(self, s: int) -> int:
        """Greedy on the shaped ``Q_hat`` (the same actions as on ``Q_hat + Phi``)."""
        if (probed := self._probed_action()) is not None:
            return probed
        return super().act(s)

    def _shaped_value(self, s: int) -> float:
        m = max(self.Q_hat[s])
        cap = self._vhi[s] - self.phi[s]
        return cap if m > cap else m

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        k = self.N[s][a] + 1
        self.N[s][a] = k
        H = self.horizon
        alpha = (H + 1.0) / (H + k)
        phi = self.phi
        if terminated:
            v2 = 0.0
            shaped = r - phi[s]
        else:
            v2 = self._shaped_value(s2)
            shaped = r + self.gamma * phi[s2] - phi[s]
        q = (1.0 - alpha) * self.Q[s][a] + alpha * (shaped + self.bonus(k) + self.gamma * v2)
        self.Q[s][a] = q
        row = self.Q_hat[s]
        if q < row[a] or not self._running_minimum:
            row[a] = q
        if self._monitor is not None and self._monitor.observe(s, a, r, s2, 0.0 if terminated else v2 + phi[s2], terminated):
            if _restarted_on_drop(self):
                return
            self.Q[s][a] = row[a] = self._monitor.restart(row[a] + phi[s]) - phi[s]

    def restart_as_baseline(self) -> None:
        """UCB-Q afresh, in shaped terms: ``Q' = r_max / (1 - gamma) - Phi(s)``, counts 0, UCB-Q's bonus.

        The potential stays (shaping by any potential leaves the optimal policies alone, and
        from ``Q' = Q_0 - Phi`` the shaped learner is UCB-Q from ``Q_0``, Wiewiora 2003); the
        bonus returns to UCB-Q's scale, since the bounds that set ``spread`` are refuted.
        """
        super().restart_as_baseline()
        self._bonus_coef = self.hyper.bonus_scale * self.span * math.sqrt(self.horizon) / (1.0 - self.gamma)
        self.Q = [[self._q0 - p] * self.n_actions for p in self.phi]
        self.Q_hat = [list(row) for row in self.Q]

    def value(self, s: int) -> float:
        """``V_hat(s) = min(max_a Q'(s, a), V_hi(s) - Phi(s)) + Phi(s)``, in unshaped terms."""
        return self._shaped_value(s) + self.phi[s]

    def q_table(self) -> np.ndarray:
        """``Q' + Phi``, the unshaped estimate, shape (S, A)."""
        return np.array(self.Q_hat) + np.array(self.phi)[:, None]


class SRCBCQLearning(CBCQLearning):
    """CBC-Q with a safe report (SR-CBC-Q): act on CBC-Q's table, report from a second one started at ``Q_lo``.

    CBC-Q started at ``Q_lo`` reports the bounds' max-min policy ``argmax_a Q_lo`` at once
    (:func:`causalnav.bounds.max_min_policy`, worth at least ``V_lo``), but it also *acts*
    from that pessimistic table, and where the max-min policy is not optimal a small epsilon
    rarely follows the path that would show it (measured in ``runs/sweep-wind-data.toml``:
    CBC-Q started at ``Q_lo`` with epsilon 0.02 ended optimal in 0-55 % of the trials at 10 of
    its 30 points). This learner separates the two uses: the behaviour is CBC-Q's (its table
    ``Q``, started at the projection of ``q_init``, epsilon-greedy), and every transition also
    updates a report table ``L`` by the same projected Q-learning step, bootstrapping from
    ``L`` itself::

        L(s, a) <- clip((1 - alpha_n) L(s, a) + alpha_n (r + gamma * max_a' L(s', a')), Q_lo(s, a), Q_hi(s, a)),  L = Q_lo at the start

    ``value``, ``q_table`` and ``greedy_policy`` read ``L``. Guarantee: Q-learning converges
    from any start for any behaviour that visits every pair infinitely often (off-policy;
    Watkins & Dayan 1992), which epsilon-greedy does, and the projection onto a box that
    contains ``Q*`` moves no estimate away from it; so ``L`` converges to ``Q*`` and the
    reported policy to an optimal one, as CBC-Q's own table does. The bound test watches the
    behaviour table's targets, as in CBC-Q; a widened bound is read by both tables' clips.
    """

    name = "sr_cbc_q"

    def __init__(self, *, n_states: int, n_actions: int, gamma: float, hyper: QLearningHyper, rng: np.random.Generator,
                 q_bounds: tuple[np.ndarray, np.ndarray], reward_range: tuple[float, float] | None = None) -> None:
        super().__init__(n_states=n_states, n_actions=n_actions, gamma=gamma, hyper=hyper, rng=rng, q_bounds=q_bounds,
                         reward_range=reward_range)
        self.L: list[list[float]] = [list(row) for row in self.lo]

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        alpha = (self.N[s][a] + 1) ** -self._omega  # the visit CBC-Q's step below counts
        row = self.L[s]
        q = row[a] + alpha * ((r if terminated else r + self.gamma * max(self.L[s2])) - row[a])
        lo, hi = self.lo[s][a], self.hi[s][a]
        row[a] = lo if q < lo else (hi if q > hi else q)
        super().update(s, a, r, s2, terminated)

    def value(self, s: int) -> float:
        """``max_a L(s, a)``, the report table's value."""
        return max(self.L[s])

    def q_table(self) -> np.ndarray:
        """The report table ``L``, shape (S, A)."""
        return np.array(self.L)

    def greedy_policy(self) -> np.ndarray:
        """Greedy actions on the report table ``L``, shape (S,), ties (:data:`TIE_TOLERANCE`) to the lowest index."""
        return np.array([greedy_action(row) for row in self.L], dtype=np.int64)
