"""Which part of CBE-UCB-Q costs regret: elimination, the floor at ``Q_lo``, or both (a benchmark, not a test).

CBE-UCB-Q is UCB-Q with two changes: eliminated actions are out of acting, bootstrapping and
the report, and every estimate is held at or above its ``Q_lo``. This switches each on alone,
with one set of UCB-Q values for all (the config's tuned UCB-Q values by default), on the
measured seeds of ``causalnav reproduce``, and prints the mean greedy-policy regret and its
anatomy (:func:`causalnav.experiments.scoring.regret_anatomy`). As a control it also removes,
instead of the eliminated pairs, as many suboptimal pairs drawn at random (the bounds do not
rule those out; the optimal values are unchanged either way): if removing *any* few
suboptimal pairs cost as much, the cost would be the smaller action set, not which pairs go.

Usage::

    python benchmarks/ablate_elimination.py [--config paper-reward] [--trials 30] [--episodes 1500] [--controls 3]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from causalnav.agents.bound_learners import _BoundedUCBQ, eliminated_mask
from causalnav.agents.training import cached_policy_evaluator, train
from causalnav.configio import ConfigError
from causalnav.errors import UserError
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.scoring import format_fixed, policy_is_optimal, regret_anatomy
from causalnav.tabular.model import learner_optimum, policy_value


def variant(*, eliminate: bool = False, floor: bool = False, removed: tuple[tuple[int, int], ...] = ()) -> type:
    """A :class:`_BoundedUCBQ` with elimination and the floor switched as given, and ``removed`` pairs taken out by hand."""

    class Variant(_BoundedUCBQ):
        name = "cbe_ucb_q"  # the registry's seed slot of CBE-UCB-Q: every variant draws the same agent stream

        def __init__(self, **kw) -> None:
            super().__init__(**kw)
            for s, a in removed:
                self.keep[s] = [b for b in self.keep[s] if b != a]

    Variant.eliminate, Variant.floor = eliminate, floor
    return Variant


def train_specs(specs, build, *, model, hyper, start_state: int, evaluate) -> list:
    """Train one agent per trial spec, in this process, and return each training result.

    ``build(**kw)`` makes the agent from the spec's generator and bounds (the keyword
    arguments of a learner's constructor), so a benchmark can run a variant class that the
    registry does not list on the measured seeds of ``causalnav reproduce``.
    """
    results = []
    for sp in specs:
        env = sp.env()
        env_seed, agent_rng = sp.seeds()
        agent = build(n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma, hyper=hyper,
                      reward_range=model.reward_range, rng=agent_rng, q_bounds=(sp.q_lo, sp.q_hi))
        try:
            results.append(train(env, agent, episodes=sp.episodes, max_steps=sp.max_steps, seed=env_seed,
                                 start_state=start_state, gamma=model.gamma, eval_policy_value=evaluate))
        finally:
            env.close()
    return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="paper-reward", help="a run config, run on its tabular model as reproduce does (default paper-reward)")
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--episodes", type=int, default=1500, help="per trial; the UCB family settles within a few hundred here")
    p.add_argument("--controls", type=int, default=3, help="random sets of suboptimal pairs removed as a control")
    p.add_argument("--seed", type=int, default=0, help="seed of the control draws")
    args = p.parse_args(argv)
    if args.trials < 2 or args.episodes < 1 or args.controls < 0:
        p.error("--trials must be at least 2, --episodes at least 1, --controls at least 0")
    try:
        run = prepare([args.config], trials=args.trials, episodes=args.episodes, seed=None)[0]
    except (UserError, ConfigError) as exc:
        p.error(str(exc))
    b, L = run.bounds, run.learning
    model, s0 = b.scenario.model, b.scenario.start_state
    opt = learner_optimum(model)
    hyper = L.hyper_in("ucb_q", L.primary_setting)
    gone = [tuple(int(x) for x in sa) for sa in np.argwhere(eliminated_mask(b.values.Q_lo, b.values.Q_hi))]
    # Control: as many pairs, drawn among the clearly suboptimal ones that elimination keeps.
    gap = opt.V[:, None] - opt.Q
    pool = [(int(s), int(a)) for s, a in np.argwhere(gap > 0.3) if (int(s), int(a)) not in gone]
    rng = np.random.default_rng(args.seed)
    variants = {"UCB-Q": variant(), "elimination only": variant(eliminate=True), "floor only": variant(floor=True),
                "CBE-UCB-Q (both)": variant(eliminate=True, floor=True)}
    for j in range(args.controls if len(pool) >= len(gone) > 0 else 0):
        pick = tuple(pool[i] for i in rng.choice(len(pool), len(gone), replace=False))
        variants[f"control {j + 1}: {len(gone)} random suboptimal pairs removed"] = variant(removed=pick)
    specs = make_specs(run, ["cbe_ucb_q"], trials=args.trials, purpose=0, out=None, hyper_override={"cbe_ucb_q": hyper})
    print(f"{args.config}: UCB-Q's values {hyper.bonus_scale=} {hyper.horizon=}; eliminated pairs (s, a): {gone}")
    print(f"{args.trials} trials x {args.episodes} episodes, the measured seeds\n")
    print("| variant | greedy regret (mean) | before first optimal | after first optimal | first optimal (median episode) "
          "| steps until then (median) | steps per episode, first 10 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    evaluate = cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0])  # greedy policies repeat across episodes
    for label, cls in variants.items():
        results = train_specs(specs, lambda **kw: cls(**kw), model=model, hyper=hyper, start_state=s0, evaluate=evaluate)
        pvs, lengths = [r.policy_values for r in results], [r.lengths for r in results]
        v_star = float(opt.V[s0])
        A = regret_anatomy(np.array(pvs), v_star)
        med = A["first_optimal"]["median"]
        # Regret is counted per episode; how much experience the search took is counted in steps.
        first = [int(np.argmax(o)) if o.any() else len(o) for o in policy_is_optimal(np.array(pvs), v_star)]
        steps = float(np.median([np.sum(n[:f]) for n, f in zip(lengths, first)]))
        early_len = float(np.mean([n[:10] for n in lengths]))
        print(f"| {label} | {format_fixed(A['total'], 1)} | {format_fixed(A['before_first_optimal'], 1)} | "
              f"{format_fixed(A['after_first_optimal'], 1)} | {'never' if med is None else format_fixed(med, 0)} | "
              f"{format_fixed(steps, 0, thousands=True)} | {format_fixed(early_len, 1)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
