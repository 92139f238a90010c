"""Learners given wrong bounds: the demonstrator's data drawn under another context prior (a benchmark, not a test).

The bounds are computed exactly as ``causalnav reproduce`` does, from a config whose
``scenario.context_prior`` is replaced (default: swapped, [0.8, 0.2] for the paper's
[0.2, 0.8]); the learners then face the true scenario. Per causal learner and setting of
the bound test (off; on, widening the contradicted pair; on, dropping every bound at the
first contradiction; on with a 5% probe), over seeded trials on the measured seeds:
greedy-policy regret (mean), trials ending with an optimal greedy policy, and the
contradictions found (count, first episode).

Run: ``python benchmarks/bench_wrong_bounds.py [CONFIG] [--prior 0.8,0.2] [--trials 3] [--episodes 10000]``
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from causalnav.agents import LEARNERS, cached_policy_evaluator, make_agent, train
from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.reproduce import make_specs, prepare
from causalnav.experiments.trials import MEASURE
from causalnav.tabular.model import policy_value

SETTINGS = {
    "off": dict(bound_check=False),
    "pair": dict(bound_check=True, bound_check_scope="pair"),
    "all": dict(bound_check=True, bound_check_scope="all"),
    "pair+probe": dict(bound_check=True, bound_check_scope="pair", probe=0.05),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", nargs="?", default="paper-reward")
    p.add_argument("--prior", default="0.8,0.2", help="the context prior of the demonstrator's data")
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--episodes", type=int, default=10_000)
    args = p.parse_args()
    (run,) = prepare([args.config], trials=args.trials, episodes=args.episodes, seed=None)
    cfg = run.config
    prior = tuple(float(x) for x in args.prior.split(","))
    wrong = compute_bounds(dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, context_prior=prior))).values
    b = run.bounds
    model, s0, Q, v_star = b.scenario.model, b.scenario.start_state, b.optimum.Q, float(b.optimum.V[b.scenario.start_state])
    excluded = (wrong.Q_lo > Q + 1e-9) | (wrong.Q_hi < Q - 1e-9)
    print(f"{args.config}, demonstrator's data under prior {list(prior)}: the bounds exclude Q* at {int(excluded.sum())} "
          f"of {excluded.size} pairs ({int((wrong.Q_lo > Q + 1e-9).sum())} lower bounds too high); "
          f"V*(s0) = {v_star:.4f}; {args.trials} trials x {args.episodes} episodes")
    print("| learner | " + " | ".join(f"{k}: regret, final optimal, contradictions (first episode)" for k in SETTINGS) + " |")
    print("| --- |" + " --- |" * len(SETTINGS))
    for method in (m for m, spec in LEARNERS.items() if spec.needs_bounds):
        cells = []
        for changes in SETTINGS.values():
            regrets, optimal, found, first = [], 0, 0, []
            for spec in make_specs(run, [method], trials=args.trials, purpose=MEASURE, out=None):
                env_seed, rng = spec.seeds()
                agent = make_agent(method, n_states=model.n_states, n_actions=model.n_actions, gamma=model.gamma,
                                   hyper=dataclasses.replace(spec.hyper, **changes), q_bounds=(wrong.Q_lo, wrong.Q_hi),
                                   reward_range=model.reward_range, rng=rng)
                res = train(spec.env(), agent, episodes=args.episodes, max_steps=spec.max_steps, seed=env_seed, start_state=s0,
                            eval_policy_value=cached_policy_evaluator(lambda pi: policy_value(model, pi)[s0]))
                regrets.append(float((v_star - res.policy_values).sum()))
                optimal += abs(res.policy_values[-1] - v_star) < 1e-6
                found += len(res.contradictions)
                first += [res.contradictions[0].episode] if res.contradictions else []
            cells.append(f"{np.mean(regrets):,.0f}, {optimal}/{args.trials}, {found}"
                         + (f" ({min(first)})" if first else ""))
        print(f"| {method} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
