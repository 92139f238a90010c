"""Where CB-UCB-Q's greedy-policy regret goes: its behaviour, or the policy it reports (a benchmark, not a test).

Greedy-policy regret charges, after every episode, the gap between ``V*`` and the value of
the policy the learner reports. CB-UCB-Q reports the greedy policy of its optimistic table,
which in the first episodes points at pairs it has not tried and loops (README, "Where a
learner's regret goes"). This script keeps CB-UCB-Q's behaviour exactly and changes only
the report: a second table ``L``, started at ``Q_lo`` and learnt off-policy from the same
transitions (SR-CBC-Q's report, :class:`causalnav.agents.bound_learners.SRCBCQLearning`)::

    L(s, a) <- clip((1 - n^-omega) L(s, a) + n^-omega (r + gamma max_a' L(s', a')), Q_lo(s, a), Q_hi(s, a))

Its first report is the bounds' max-min policy. Every learner keeps its own tuned values
(the config's), the trials are the measured seeds of ``causalnav reproduce``, and ratios to
UCB-Q are of means with paired bootstrap 95 % intervals.

A diagnostic, not a learner: off-policy learning needs a behaviour that keeps visiting
every pair, and a bonus-free UCB learner does not, so the report can stall (the
"final optimal" column says how often).

Usage::

    python benchmarks/report_from_below.py [--configs paper-reward paper-transition mujoco-wind mujoco-lighting]
                                           [--trials 10] [--episodes 1500] [--omega 0.6]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from ablate_elimination import train_specs  # benchmarks/: this script's folder is on sys.path

from causalnav.agents.learners import CBUCBQLearning
from causalnav.agents.registry import make_agent
from causalnav.agents.training import cached_policy_evaluator
from causalnav.bounds import max_min_policy
from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import format_fixed, paired_bootstrap_ratio, policy_is_optimal
from causalnav.tabular.model import learner_optimum, policy_value


class ReportFromBelow(CBUCBQLearning):
    """CB-UCB-Q acting and learning as published; ``greedy_policy`` and ``value`` read a table started at ``Q_lo``."""

    def __init__(self, *, omega: float, **kw) -> None:
        super().__init__(**kw)
        lo, hi = kw["q_bounds"]
        self._lo, self._hi = np.asarray(lo).tolist(), np.asarray(hi).tolist()
        self.L = [list(row) for row in self._lo]
        self._visits = [[0] * len(row) for row in self._lo]
        self._omega = omega

    def update(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        self._visits[s][a] += 1
        step = self._visits[s][a] ** -self._omega
        row = self.L[s]
        target = r if terminated else r + self.gamma * max(self.L[s2])
        row[a] = min(max(row[a] + step * (target - row[a]), self._lo[s][a]), self._hi[s][a])
        super().update(s, a, r, s2, terminated)

    def value(self, s: int) -> float:
        return max(self.L[s])

    def greedy_policy(self) -> np.ndarray:
        return np.array([row.index(max(row)) for row in self.L], dtype=np.int64)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--configs", nargs="+", default=["paper-reward", "paper-transition", "mujoco-wind", "mujoco-lighting"],
                   help="run configs, each on its tabular model as reproduce does (a MuJoCo config: its tabular stand-in)")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--episodes", type=int, default=1500, help="per trial; the UCB family settles within a few hundred here")
    p.add_argument("--omega", type=float, default=0.6, help="step-size exponent of the report table, in (0.5, 1]")
    args = p.parse_args(argv)
    if args.trials < 2 or args.episodes < 1 or not 0.5 < args.omega <= 1.0:
        p.error("--trials must be at least 2, --episodes at least 1, --omega in (0.5, 1]")
    try:
        runs = prepare(args.configs, trials=args.trials, episodes=args.episodes, seed=None)
    except (UserError, ConfigError) as exc:
        p.error(str(exc))
    print(f"{args.trials} trials x {args.episodes} episodes, the measured seeds; report step n^-{args.omega}\n")
    print("| config | max-min policy optimal | UCB-Q | CB-UCB-Q | CB-UCB-Q / UCB-Q | CB-UCB-Q, report from below | "
          "its ratio to UCB-Q | its first 10 episodes | final optimal (UCB-Q / CB-UCB-Q / from below) |")
    print("| --- | --- | ---: | ---: | --- | ---: | --- | ---: | --- |")
    for name, run in zip(args.configs, runs):
        b, L = run.bounds, run.learning
        model, s0 = b.scenario.model, b.scenario.start_state
        v_star = float(learner_optimum(model).V[s0])
        evaluate = cached_policy_evaluator(lambda pi, model=model, s0=s0: policy_value(model, pi)[s0])
        regret, early, final = {}, {}, {}
        for label in ("ucb_q", "cb_ucb_q", "below"):
            method = "cb_ucb_q" if label == "below" else label
            hyper = L.hyper_in(method, L.primary_setting)
            build = (lambda **kw: ReportFromBelow(omega=args.omega, **kw)) if label == "below" else (
                lambda method=method, **kw: make_agent(method, **kw))
            specs = make_specs(run, [method], trials=args.trials, purpose=0, out=None)
            pvs = [r.policy_values for r in train_specs(specs, build, model=model, hyper=hyper, start_state=s0, evaluate=evaluate)]
            gaps = v_star - np.array(pvs)
            regret[label], early[label] = gaps.sum(axis=1), gaps[:, :10].sum(axis=1)
            final[label] = float(policy_is_optimal(np.array(pvs), v_star)[:, -1].mean())
        maxmin_ok = abs(float(policy_value(model, max_min_policy(b.values.Q_lo))[s0]) - v_star) < 1e-6

        def ratio(label: str) -> str:
            r, ci = paired_bootstrap_ratio(regret[label], regret["ucb_q"], rng=np.random.default_rng([0, len(label)]))
            two = lambda x: f"{x:.2f}".replace("-0.00", "0.00")  # noqa: E731  (a regret total can fall a rounding below 0)
            return "n/a" if r is None else two(r) + ("" if ci is None else f" [{two(ci[0])}, {two(ci[1])}]")

        print(f"| {name} | {'yes' if maxmin_ok else 'no'} | {format_fixed(regret['ucb_q'].mean(), 1)} | "
              f"{format_fixed(regret['cb_ucb_q'].mean(), 1)} | {ratio('cb_ucb_q')} | {format_fixed(regret['below'].mean(), 1)} | "
              f"{ratio('below')} | {format_fixed(early['below'].mean(), 1)} | "
              f"{final['ucb_q']:.0%} / {final['cb_ucb_q']:.0%} / {final['below']:.0%} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
