"""Would knowing that the hidden context takes two values, with a known prior, tighten ``Q_hi``? (a benchmark, not a test)

The shipped bounds allow any number of hidden contexts. A user may know more: the wind is on
or off, and it is on 80 % of the time. At one state the observed joint is then

    P(a, y) = rho_0 pi_0(a) P_0(y | a) + rho_1 pi_1(a) P_1(y | a),

with ``rho`` known, ``pi_u`` in the floor's polytope (every action at least ``f``; ``f = 0``
allowed) and ``P_u(. | a)`` any laws, and the target is ``E[v(Y_a)] = sum_u rho_u E_u[v(Y) | a]``
(``v`` a reward value, or the indicator of one next state). For one action ``a`` only
``t = pi_0(a)`` and the split of the observed measure ``P(a, .)`` into the two contexts' shares
(masses ``rho_0 t`` and ``p_a - rho_0 t``) matter; the other actions only limit the range of
``t``. Given ``t`` the best split is a knapsack: the context that plays ``a`` less often (the
larger weight ``1 / pi_u(a)``) gets the top (or, for the lower end, the bottom) of the measure.
This script scans ``t`` on a grid of its feasible range, so every endpoint it reports is
attained by a two-context model that reproduces the data: the sharp two-context interval of
each pair contains the reported one. Interval value iteration over those pair intervals gives
the start state's interval.

What it shows (exact data of the paper scenarios, as ``causalnav reproduce`` bounds them):
the upper end ``max_a Q_hi(s0, a)`` is the shipped one to the last digit, with and without the
floor, so it is exact, and an optimistic learner (CB-UCB-Q) gains nothing from the knowledge.
Only the lower end moves, and only without the floor. The worst case for an upper bound is
already a two-context one: the context that rarely takes ``a`` collects the high payouts. The
pair intervals are bounded one at a time (each is sharp for its pair). For the upper end at the
start that loses nothing: ``V_hi(s0)`` takes one action's extreme per state on its path, and
those extremes fit one model (per-step contexts make the states' models independent; in the
reward scenario the path's one uncertain pair is the goal entry, and every other state is
reproduced by the context-free policy ``P(a | s)`` and payout). The lower end, a max-min, could be
tighter on the joint set; this does not measure it.

Usage::

    python benchmarks/two_contexts.py [--configs paper-reward paper-transition paper-reward-floor paper-transition-floor]
                                      [--grid 4001]
"""

from __future__ import annotations

import argparse

import numpy as np

from causalnav.bounds.value import interval_value_iteration
from causalnav.experiments.bounds_stage import compute_bounds
from causalnav.experiments.config import load_run_config


def share_sums(values: np.ndarray, mass: np.ndarray, shares: np.ndarray, *, top: bool) -> np.ndarray:
    """``sum v`` over the top (``top``) or bottom ``shares[i]`` of the measure ``(values, mass)``, shape like ``shares``."""
    order = np.argsort(-values if top else values, kind="stable")
    v, q = values[order], mass[order]
    before = np.cumsum(q) - q  # mass above (or below) each atom
    taken = np.clip(shares[:, None] - before[None, :], 0.0, q[None, :])
    return taken @ v


def two_context_ends(joint: np.ndarray, a: int, values: np.ndarray, rho0: float, floor: float, grid: int) -> tuple[float, float]:
    """``(lo, hi)`` of ``E[v(Y_a)]`` over two-context models with prior ``(rho0, 1 - rho0)`` and floor ``floor``.

    Args:
        joint: shape (A, Y), the observed ``P(a, y)`` at one state.
        values: shape (Y,), ``v(y)``.
    Returns:
        The smallest and largest target over the grid of feasible ``t = pi_0(a)``: attained values.
    """
    A = joint.shape[0]
    p = joint.sum(1)
    rho1 = 1.0 - rho0
    ceiling = 1.0 - (A - 1) * floor

    def own_range(b: int) -> tuple[float, float]:  # pi_0(b) such that pi_0(b) and pi_1(b) both lie in [floor, ceiling]
        return max(floor, (p[b] - rho1 * ceiling) / rho0), min(ceiling, (p[b] - rho1 * floor) / rho0)

    t_lo, t_hi = own_range(a)
    rest = [own_range(b) for b in range(A) if b != a]
    t_lo, t_hi = max(t_lo, 1.0 - sum(h for _, h in rest)), min(t_hi, 1.0 - sum(lo for lo, _ in rest))
    if t_lo > t_hi + 1e-12:
        raise ValueError(f"no two-context model with prior {rho0} and floor {floor} fits these data (action {a})")
    t = np.linspace(t_lo, min(t_hi, p[a] / rho0), grid)
    t = t[t > 0]
    w0 = rho0 * t
    w1 = np.maximum(p[a] - w0, 0.0)
    pi1 = w1 / rho1
    c0 = 1.0 / t
    c1 = np.divide(1.0, pi1, out=np.zeros_like(pi1), where=pi1 > 0)
    mass = joint[a]
    total = float(mass @ values)
    # The context with the larger weight 1 / pi_u(a) takes the top (bottom) of the measure.
    first = c0 >= c1
    heavy_share = np.where(first, w0, w1)
    ends = []
    for top in (False, True):
        heavy = share_sums(values, mass, heavy_share, top=top)
        light = total - heavy
        ends.append(np.where(first, heavy * c0 + light * c1, light * c0 + heavy * c1))
    return float(ends[0].min()), float(ends[1].max())


def start_interval(name: str, grid: int) -> dict:
    """The start state's shipped interval and the two-context one, for config ``name`` (exact or sampled plug-in data)."""
    cfg = load_run_config(name)
    if cfg.bounds.delta is not None:
        raise SystemExit(f"{name}: finite-sample bounds (bounds.delta) are not covered; use a config with exact or plug-in data")
    result = compute_bounds(cfg)
    m, data, iv = result.scenario.model, result.data, result.intervals
    rho0, f = float(m.rho[0]), cfg.bounds.behaviour_floor
    if m.rho.size != 2:
        raise SystemExit(f"{name}: its model has {m.rho.size} contexts, this study needs two")
    r_lo, r_hi, p_lo, p_hi = iv.r_lo.copy(), iv.r_hi.copy(), iv.p_lo.copy(), iv.p_hi.copy()
    S, A = m.n_states, m.n_actions
    # The truth the two-context intervals must hold: the config's model has two contexts with this prior.
    true_r = np.einsum("u,usaj,j->sa", m.rho, m.reward_distribution(), data.reward_values)
    true_p = np.einsum("u,usak->sak", m.rho, m.P)
    for s in range(S):
        if m.absorbing[s] or data.reward_joint[s].sum() == 0:
            continue
        T = data.transition_joint[s]
        for a in range(A):
            lo, hi = two_context_ends(data.reward_joint[s], a, data.reward_values, rho0, f, grid)
            r_lo[s, a], r_hi[s, a] = max(lo, r_lo[s, a]), min(hi, r_hi[s, a])
            for k in np.flatnonzero(T.sum(0) > 0):
                lo, hi = two_context_ends(T, a, np.eye(S)[k], rho0, f, grid)
                p_lo[s, a, k], p_hi[s, a, k] = max(lo, p_lo[s, a, k]), min(hi, p_hi[s, a, k])
    live = ~m.absorbing
    assert np.all(r_lo[live] <= true_r[live] + 1e-9) and np.all(true_r[live] <= r_hi[live] + 1e-9), f"{name}: a reward interval misses the truth"
    assert np.all(p_lo[live] <= true_p[live] + 1e-9) and np.all(true_p[live] <= p_hi[live] + 1e-9), f"{name}: a transition interval misses the truth"
    two = interval_value_iteration(r_lo, r_hi, p_lo, p_hi, m.gamma)
    s0 = result.scenario.start_state
    v_star = float(result.optimum.V[s0])
    return {"config": name, "rho": m.rho.tolist(), "floor": f, "V*": v_star,
            "shipped": (float(result.values.V_lo[s0]), float(result.values.V_hi[s0])),
            "two": (float(two.V_lo[s0]), float(two.V_hi[s0])),
            "gap_shipped": float(result.values.Q_hi[s0].max()) - v_star, "gap_two": float(two.Q_hi[s0].max()) - v_star}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", default=["paper-reward", "paper-transition", "paper-reward-floor", "paper-transition-floor"])
    p.add_argument("--grid", type=int, default=4001, help="points on each pair's range of pi_0(a)")
    args = p.parse_args()
    print("| config | prior | floor | `V*(s0)` | shipped | two contexts, prior known | `max_a Q_hi(s0, a) - V*`: shipped, two contexts |")
    print("| --- | --- | ---: | ---: | --- | --- | --- |")
    for name in args.configs:
        r = start_interval(name, args.grid)
        (a, b), (c, d) = r["shipped"], r["two"]
        print(f"| {name} | {r['rho']} | {r['floor']} | {r['V*']:.4f} | [{a:.4f}, {b:.4f}] | [{c:.4f}, {d:.4f}] | "
              f"{r['gap_shipped']:.4f}, {r['gap_two']:.4f} |")


if __name__ == "__main__":
    main()
