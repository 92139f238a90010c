"""Finite-sample bounds hold with probability >= 1 - delta over many seeded datasets from a known model."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import random_confounding_policy, random_contextual_mdp
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav.bounds import model_intervals, reward_bounds, transition_bounds
from causalnav.bounds.causal import chernoff_lower
from causalnav.tabular.observational import empirical_joints, exact_joints


def _sample_dataset(model, pi, n_per_state, rng):
    """Independent (state, context) draws: n records per state, the context from the prior."""
    S, A = model.n_states, model.n_actions
    s = np.repeat(np.arange(S), n_per_state)
    u = rng.choice(model.n_contexts, size=s.size, p=model.rho)
    cum_pi = pi[u, s].cumsum(-1)
    a = (rng.random((s.size, 1)) > cum_pi).sum(-1)
    cum_p = model.P[u, s, a].cumsum(-1)
    s2 = (rng.random((s.size, 1)) > cum_p).sum(-1)
    cum_r = model.reward_probs[u, s, a, s2].cumsum(-1)
    r = model.reward_values[(rng.random((s.size, 1)) > cum_r).sum(-1)]
    return empirical_joints(s, a, s2, r, n_states=S, n_actions=A, reward_values=model.reward_values)


def test_coverage_of_all_bounds_at_all_states_is_at_least_one_minus_delta():
    model_rng = np.random.default_rng(7)
    model = random_contextual_mdp(model_rng, S=4, A=3, U=2, R=3)
    pi = random_confounding_policy(model_rng, 2, 4, 3)
    P_bar, r_bar = model.marginal()
    delta, trials = 0.1, 200
    covered = 0
    plug_in_covered = 0
    for t in range(trials):
        data = _sample_dataset(model, pi, 150, np.random.default_rng([7, t]))
        for d, counter in ((delta, "finite"), (None, "plug-in")):
            iv = model_intervals(data, support="global", delta=d)
            ok = (
                np.all(iv.r_lo <= r_bar + 1e-12) and np.all(r_bar <= iv.r_hi + 1e-12)
                and np.all(iv.p_lo <= P_bar + 1e-12) and np.all(P_bar <= iv.p_hi + 1e-12)
            )
            if counter == "finite":
                covered += ok
            else:
                plug_in_covered += ok
    # Under confounding the truth sits well inside Manski's interval, so this check alone would not notice a
    # missing union bound; tests/test_bounds_levels.py holds each endpoint's level and a coverage test that does.
    assert covered / trials >= 1 - delta
    # The finite-sample widening is what buys the coverage: plug-in bounds alone fail on
    # some of these datasets (181 of 200 held when measured), so the check can fail.
    assert plug_in_covered < covered


def test_finite_sample_bounds_shrink_to_the_exact_ones():
    rng = np.random.default_rng(3)
    model = random_contextual_mdp(rng, S=3, A=2, U=2, R=3)
    pi = random_confounding_policy(rng, 2, 3, 2)
    exact = exact_joints(model, pi)
    lo_x, hi_x = reward_bounds(exact.reward_joint[0], exact.reward_values)
    widths = []
    for n in (100, 1000, 10000):
        data = _sample_dataset(model, pi, n, np.random.default_rng(n))
        lo, hi = reward_bounds(data.reward_joint[0], data.reward_values, n=int(data.counts[0]), delta=0.05)
        widths.append(float((hi - lo).sum()))
    assert widths[0] > widths[1] > widths[2]
    assert widths[2] - float((hi_x - lo_x).sum()) < 0.2 * (widths[0] - float((hi_x - lo_x).sum()))


def test_no_samples_give_the_vacuous_bounds():
    values = np.array([-1.0, 0.0, 10.0])
    lo, hi = reward_bounds(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), values, n=0, delta=0.1)
    np.testing.assert_allclose(lo, [-1, -1])
    np.testing.assert_allclose(hi, [10, 10])
    plo, phi = transition_bounds(np.array([[0.5, 0.5], [0.0, 0.0]]), n=0, delta=0.1)
    np.testing.assert_allclose(plo, 0)
    np.testing.assert_allclose(phi, 1)


def test_delta_without_n_is_refused_with_the_reason():
    with pytest.raises(ValueError, match=r"^finite-sample bounds need the sample count n together with delta$"):
        reward_bounds(np.array([[0.5, 0.5]]), np.array([0.0, 1.0]), delta=0.1)


@given(mean=st.floats(0.0, 1.0), n=st.integers(1, 100_000), level=st.floats(1e-9, 0.5))
@settings(max_examples=300, deadline=None)
def test_chernoff_lower_bound_lies_between_hoeffdings_and_the_mean(mean, n, level):
    """Pinsker's inequality, kl(p || q) >= 2 (p - q)^2, puts Chernoff's bound at or above Hoeffding's; it never passes the mean."""
    lower = float(chernoff_lower(np.array(mean), n, level))
    hoeffding = mean - np.sqrt(np.log(1 / level) / (2 * n))
    assert hoeffding - 1e-12 <= lower <= mean + 1e-15
    assert lower >= 0.0


@pytest.mark.parametrize("p", [0.01, 0.1, 0.5])
def test_chernoff_lower_bound_fails_at_most_level_of_the_time(p):
    """Over many seeded samples of a Bernoulli variable (the worst case of a [0, 1] variable for the bound), the bound
    exceeds the true mean in at most ``level`` of them (measured: 0.6-0.8 %, at level 5 %). A bound on a quarter of its
    KL budget fails beyond ``level`` (measured: 10-11 %), so the test would see the budget's log or count mistaken."""
    rng = np.random.default_rng([5, int(p * 1000)])
    n, level, trials = 400, 0.05, 20_000
    means = rng.binomial(n, p, size=trials) / n
    tolerance = 3 * np.sqrt(level * (1 - level) / trials)
    assert np.mean(chernoff_lower(means, n, level) > p) <= level + tolerance
    assert np.mean(chernoff_lower(means, n, level ** 0.25) > p) > level + tolerance  # log(1 / level^(1/4)): a quarter


def test_chernoff_reward_bounds_are_inside_hoeffdings_and_much_tighter_for_a_rare_action():
    """A goal entered by a rarely taken action: the endpoints' means sit near 0, where Chernoff's bound is far
    tighter than Hoeffding's radius; the common action's interval is no wider either."""
    values = np.array([-1.0, 10.0])
    joint = np.array([[0.5, 0.35], [0.1, 0.05]])  # P(A = a, r): action 1 taken 15 % of the time
    n, delta = 2000, 0.01
    c_lo, c_hi = reward_bounds(joint, values, n=n, delta=delta)
    h_lo, h_hi = reward_bounds(joint, values, n=n, delta=delta, concentration="hoeffding")
    x_lo, x_hi = reward_bounds(joint, values)
    assert np.all(h_lo <= c_lo + 1e-12) and np.all(c_hi <= h_hi + 1e-12)
    assert np.all(c_lo <= x_lo) and np.all(x_hi <= c_hi)  # still wider than the exact (plug-in) interval
    # Slack beyond the exact interval at the rare action: Chernoff's is under two thirds of Hoeffding's.
    slack_c = (x_lo[1] - c_lo[1]) + (c_hi[1] - x_hi[1])
    slack_h = (x_lo[1] - h_lo[1]) + (h_hi[1] - x_hi[1])
    assert slack_c < 2 / 3 * slack_h


@pytest.mark.parametrize("delta", [None, 0.1])
def test_an_unknown_concentration_is_refused_with_the_choices(delta):
    from causalnav.bounds.batched import reward_bounds_all

    message = r"concentration must be one of \('chernoff', 'hoeffding'\), got 'bernstein'"
    n = None if delta is None else 10
    with pytest.raises(ValueError, match=message):
        reward_bounds(np.array([[0.5, 0.5]]), np.array([0.0, 1.0]), n=n, delta=delta, concentration="bernstein")
    with pytest.raises(ValueError, match=message):
        reward_bounds_all(np.array([[[0.5, 0.5]]]), np.array([0.0, 1.0]), n=n, delta=delta, concentration="bernstein")


def test_the_bounds_command_takes_the_concentration_and_reports_hoeffdings_interval(tmp_path, capsys):
    """`causalnav bounds --delta` on a user's records: the default (exact binomial / Chernoff) interval lies inside
    the Hoeffding one it reports beside it, and `--reward-concentration hoeffding` gives that interval itself."""
    import json

    from causalnav.cli import main

    data = tmp_path / "d.csv"
    assert main(["collect", "paper-reward", "--out", str(data), "--episodes", "300", "--mode", "independent"]) == 0
    tight, loose = tmp_path / "c.json", tmp_path / "h.json"
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--out", str(tight)]) == 0
    said = capsys.readouterr().out
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "0.05", "--reward-concentration", "hoeffding",
                 "--out", str(loose)]) == 0
    first_line = capsys.readouterr().out.splitlines()[0]
    c, h = json.loads(tight.read_text()), json.loads(loose.read_text())
    (lo, hi), (lo_h, hi_h) = c["value_bounds"], h["value_bounds"]
    assert c["value_bounds_hoeffding"] == pytest.approx([lo_h, hi_h], abs=1e-12)
    assert lo_h <= lo <= hi <= hi_h and (hi - lo) < (hi_h - lo_h) - 1e-3  # strictly narrower on these records
    assert "value_bounds_hoeffding" not in h
    assert "with Hoeffding's radius on the rewards the same data give" in said and "narrow it by" in said
    assert "Hoeffding's radius on the rewards" in first_line
    # Hoeffding and Chernoff agree where nothing is finite-sample: the plug-in bounds carry no comparison.
    plug_in = tmp_path / "p.json"
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "none", "--out", str(plug_in)]) == 0
    assert "value_bounds_hoeffding" not in json.loads(plug_in.read_text())
    assert "plug-in bounds (no delta)" in capsys.readouterr().out
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--delta", "none", "--reward-concentration", "hoeffding"]) == 0
    assert "--reward-concentration changes nothing here: the bounds are plug-in (add --delta)" in capsys.readouterr().err


def test_the_bounds_report_replaces_an_earlier_report_but_never_the_dataset_or_another_file(tmp_path, capsys):
    """`causalnav bounds --out`: pointed at the dataset it reads, or at a file that is not one of its reports, it refuses
    in one line and both files stay as they were; an earlier report is replaced."""
    from causalnav.cli import main

    data = tmp_path / "d.csv"
    assert main(["collect", "paper-reward", "--out", str(data), "--episodes", "20", "--mode", "independent"]) == 0
    records = data.read_bytes()
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--out", str(data)]) == 2
    assert "is the dataset this command reads" in capsys.readouterr().err
    assert data.read_bytes() == records
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": 1}')
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--out", str(notes)]) == 2
    assert "is not a report of this command" in capsys.readouterr().err
    assert notes.read_text() == '{"mine": 1}'
    report = tmp_path / "b.json"
    report.write_text('{"value_bounds": [0, 0]}')
    assert main(["bounds", "paper-reward", "--dataset", str(data), "--out", str(report)]) == 0
    assert json.loads(report.read_text())["value_bounds"] != [0, 0]
