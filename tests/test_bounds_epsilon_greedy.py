"""Knowing that the demonstrator is epsilon-greedy says no more than its behaviour floor.

An epsilon-greedy demonstrator over ``A`` actions plays its chosen action with probability
``c = 1 - epsilon`` and every other one with ``f = epsilon / (A - 1)`` (the paper's, and
:func:`causalnav.tabular.demonstrator.demonstrator_policy`). Those policies are exactly the vertices
of the floor's polytope ``{pi : pi(a) >= f}``: a context whose policy lies inside the polytope
can be split into sub-contexts with the same potential outcomes that each play a vertex, with
the observed and the interventional laws unchanged. So the sharp bounds under "every context
is epsilon-greedy" are the sharp bounds under the floor ``f``, and ``bounds.behaviour_floor =
epsilon / (A - 1)`` already uses all of it. These tests check that against an LP over
(chosen action, type) pairs that knows nothing of the floor's closed form.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from scipy.optimize import linprog

from causalnav.bounds import reward_bounds, transition_bounds
from causalnav.bounds.causal import resolve_support
from causalnav.tabular.observational import exact_joints


def _epsilon_greedy_lp(joint: np.ndarray, mask: np.ndarray, f: float, outcome_value) -> list[tuple[float, float]]:
    """Per action ``a``, the min and max of ``E[outcome_value(a, Y_a)]`` over epsilon-greedy demonstrators.

    Variables ``w(g, t) >= 0``: the mass of contexts whose chosen action is ``g`` and whose
    potential outcomes are ``t = (y_1, ..., y_A)`` (outcome indices inside ``mask``). Such a
    context plays ``a`` with probability ``c`` if ``a = g`` and ``f`` otherwise, so the data
    pin ``sum_{g, t: t_a = y} w(g, t) pi_g(a) = P(a, y)``.

    Args:
        joint: shape (A, Y), the observed ``P(A = a, Y = y | s)``.
        mask: shape (A, Y), the outcomes allowed under ``do(a)``.
        f: the probability of each action the demonstrator did not choose.
        outcome_value: ``(a, y) -> float``, the functional to bound.
    """
    A = joint.shape[0]
    c = 1.0 - (A - 1) * f
    types = list(itertools.product(*(np.flatnonzero(mask[a]) for a in range(A))))
    columns = [(g, t) for g in range(A) for t in types]
    cells = [(a, y) for a in range(A) for y in np.flatnonzero(mask[a])]
    A_eq = np.zeros((len(cells), len(columns)))
    for j, (g, t) in enumerate(columns):
        for i, (a, y) in enumerate(cells):
            if t[a] == y:
                A_eq[i, j] = c if a == g else f
    b_eq = np.array([joint[a, y] for a, y in cells])
    ends = []
    for a in range(A):
        cost = np.array([outcome_value(a, t[a]) for _, t in columns])
        lo = linprog(cost, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        hi = linprog(-cost, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        assert lo.status == 0 and hi.status == 0, "an epsilon-greedy demonstrator must fit data whose policies obey the floor"
        ends.append((lo.fun, -hi.fun))
    return ends


def _instance(seed: int, A: int, data_floor: float):
    rng = np.random.default_rng(seed)
    model = random_contextual_mdp(rng, S=3, A=A, U=3, R=3, max_succ=3)
    # Interior policies (not epsilon-greedy themselves): the split into vertices is what the LP must find.
    pi = random_confounding_policy(rng, model.n_contexts, model.n_states, A, floor=data_floor)
    return model, exact_joints(model, pi)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("A", [2, 3, 4])
def test_epsilon_greedy_demonstrators_give_exactly_the_floor_bounds(seed, A):
    data_floor = 0.06 if A == 4 else 0.08
    model, data = _instance(1000 * A + seed, A, data_floor)
    for f in (data_floor / 2, data_floor):
        for s in range(model.n_states):
            rj, tj = data.reward_joint[s], data.transition_joint[s]
            mask = resolve_support(rj, "observed")
            lo, hi = reward_bounds(rj, data.reward_values, support="observed", behaviour_floor=f)
            lp = _epsilon_greedy_lp(rj, mask, f, lambda a, y: data.reward_values[y])
            np.testing.assert_allclose([e[0] for e in lp], lo, atol=1e-7)
            np.testing.assert_allclose([e[1] for e in lp], hi, atol=1e-7)

            tmask = resolve_support(tj, "observed")
            p_lo, p_hi = transition_bounds(tj, support="observed", behaviour_floor=f)
            for k in np.flatnonzero(tmask.any(axis=0)):
                lp = _epsilon_greedy_lp(tj, tmask, f, lambda a, y, k=k: float(y == k))
                np.testing.assert_allclose([e[0] for e in lp], p_lo[:, k], atol=1e-7)
                np.testing.assert_allclose([e[1] for e in lp], p_hi[:, k], atol=1e-7)


def test_the_shipped_demonstrator_is_epsilon_greedy_at_the_shipped_floor():
    """The paper configs' floor is their demonstrator's off-choice probability, the floor the test above makes complete."""
    from causalnav.experiments.config import load_run_config
    from causalnav.tabular.demonstrator import demonstrator_policy
    from causalnav.tabular.scenario import build_model

    for name in ("paper-reward-floor", "paper-transition-floor"):
        config = load_run_config(name)
        scenario = build_model(config.scenario)
        pi = demonstrator_policy(scenario, config.demonstrator)  # (U, S, A)
        A = pi.shape[-1]
        f = config.bounds.behaviour_floor
        assert np.allclose(np.sort(pi, axis=-1)[..., : A - 1], f)
        assert np.allclose(pi.max(axis=-1), 1 - (A - 1) * f)
