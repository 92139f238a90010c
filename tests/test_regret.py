"""Regret as online RL measures it: the definitions, the returns the training loop records, the paired bootstrap, the summary."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests_support import assert_readable_plot, renames_into

from causalnav.agents import QLearningHyper, make_agent, train
from causalnav.experiments.plots import _log_bins, binned_fraction, plot_ratio_against, plot_regret_anatomy, plot_regret_ratios
from causalnav.experiments.scoring import (
    MIN_TRIALS_FOR_READING,
    comparisons_table,
    cumulative_regret,
    episodes_to_optimal_policy,
    mean_band,
    paired_bootstrap_ratio,
    policy_is_optimal,
    quartiles,
    ratio_rows,
    reading,
    regret_anatomy,
    trial_totals,
)

# ---------------------------------------------------------------------------- definitions


def test_regret_definitions_on_hand_made_curves():
    v_star = -2.0
    policy_values = np.array([[-5.0, -3.0, -2.0, -2.0], [-2.0, -2.0, -2.0, -2.0]])
    returns = np.array([[-6.0, -1.0, -2.5, -2.0], [-2.0, -3.0, -1.0, -2.0]])
    np.testing.assert_allclose(cumulative_regret(policy_values, v_star), [[3, 4, 4, 4], [0, 0, 0, 0]])
    np.testing.assert_allclose(cumulative_regret(returns, v_star), [[4, 3, 3.5, 3.5], [0, 1, 0, 0]])
    t = trial_totals({"policy_values": policy_values, "returns": returns}, v_star)
    np.testing.assert_allclose(t["greedy_regret"], [4, 0])
    np.testing.assert_allclose(t["online_regret"], [3.5, 0])  # online regret may dip: a lucky episode beats V*
    assert "online_regret" not in trial_totals({"policy_values": policy_values}, v_star)


def test_regret_anatomy_splits_the_total_at_the_first_optimal_episode():
    v = -2.0
    # trial 0: search for two episodes (3 + 1), optimal, then a relapse (0.5); trial 1: optimal throughout;
    # trial 2: never optimal (1 per episode).
    pv = np.array([[-5.0, -3.0, -2.0, -2.5, -2.0], [v] * 5, [-3.0] * 5])
    A = regret_anatomy(pv, v, early=2)
    np.testing.assert_allclose([A["total"], A["early"], A["before_first_optimal"], A["after_first_optimal"]],
                               [(4.5 + 0 + 5) / 3, (4 + 0 + 2) / 3, (4 + 0 + 5) / 3, 0.5 / 3])
    assert A["before_first_optimal"] + A["after_first_optimal"] == pytest.approx(A["total"])
    assert A["first_optimal"]["median"] == 3 and A["first_optimal"]["q25"] == 2 and A["first_optimal"]["mean"] is None
    assert A["trials_after_first_optimal"] == 1
    assert regret_anatomy(pv, v, early=50)["early"] == pytest.approx(A["total"])  # early clipped to the episodes run
    with pytest.raises(ValueError, match="shape"):
        regret_anatomy(pv[0], v)


def test_regret_anatomy_plot_writes_a_png(tmp_path, monkeypatch):
    v = -2.0
    pv = np.array([[-5.0, -3.0, -2.0, -2.5, -2.0], [v] * 5])
    panels = {"a": {"q": regret_anatomy(pv, v, early=2), "ucb_q": regret_anatomy(pv - 1.0, v, early=2)}}
    renamed = renames_into(monkeypatch)
    path = plot_regret_anatomy(tmp_path / "anatomy.png", panels, early=2, baselines={"a": 10.0})
    assert_readable_plot(path)
    assert renamed == [path] and not list(tmp_path.glob(".*tmp*"))  # written whole, then renamed into place


def test_ratio_against_plot_writes_a_png(tmp_path, monkeypatch):
    series = {"a": [(1.0, 0.5, 0.4, 0.6), (0.0, 0.1, 0.05, 0.2)], "b": [(0.0, 0.3, 0.2, 0.4), (1.0, 0.6, 0.5, 0.7)]}
    renamed = renames_into(monkeypatch)
    path = plot_ratio_against(tmp_path / "ratio.png", series, target=0.2, xlabel="x", ylabel="y", marks={"a": (0.9, 0.45)},
                              mark_label="floor")
    assert_readable_plot(path)
    assert renamed == [path] and not list(tmp_path.glob(".*tmp*"))  # written whole, then renamed into place


def test_episodes_to_optimal_policy_is_the_start_of_the_final_optimal_run():
    v = -2.0
    assert episodes_to_optimal_policy(np.array([v, v, v]), v) == 1
    assert episodes_to_optimal_policy(np.array([v - 1, v, v - 0.5, v, v]), v) == 4
    assert episodes_to_optimal_policy(np.array([v, v, v - 0.1]), v) is None
    # The tolerance is relative (1e-6 |V*|): round-off is optimal, a real gap is not.
    assert policy_is_optimal(np.array([v - 1e-9, v - 1e-7 * abs(v), v - 1e-5 * abs(v)]), v).tolist() == [True, True, False]
    assert policy_is_optimal(np.array([v + 0.3]), v).all()  # above V* (a latent-MDP effect) is not "suboptimal"


@pytest.mark.parametrize("n", [1, 12, 50])
def test_share_interval_covers_every_true_share_at_least_95_percent(n):
    """The defining property of an exact interval: for every true share p, the trials' counts k whose
    interval contains p have binomial probability >= 95 %, summed exactly (no simulation)."""
    from scipy.stats import binom

    from causalnav.experiments.scoring import share_interval

    intervals = np.array([share_interval(k, n) for k in range(n + 1)])
    assert np.all(intervals[:, 0] <= np.arange(n + 1) / n) and np.all(np.arange(n + 1) / n <= intervals[:, 1])
    assert intervals[0, 0] == 0.0 and intervals[n, 1] == 1.0
    for p in np.linspace(0.0, 1.0, 401):
        inside = (intervals[:, 0] <= p) & (p <= intervals[:, 1])
        assert binom.pmf(np.arange(n + 1), n, p)[inside].sum() >= 0.95 - 1e-12, p


def test_share_interval_refuses_impossible_counts():
    from causalnav.experiments.scoring import share_interval

    for k, n in ((3, 2), (-1, 5), (0, 0)):
        with pytest.raises(ValueError, match="successes"):
            share_interval(k, n)


def test_quartiles_with_never():
    assert quartiles([1, 2, 3, 4, 5]) == {"median": 3.0, "q25": 2.0, "q75": 4.0, "mean": 3.0}
    q = quartiles([1, 2, None])
    assert q["mean"] is None and q["median"] == 2.0 and q["q75"] is None


def test_mean_band_is_the_t_interval_of_the_mean():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 1.0, size=(8, 5))
    mean, lo, hi = mean_band(x)
    from scipy.stats import t

    half = t.ppf(0.975, 7) * x.std(0, ddof=1) / np.sqrt(8)
    np.testing.assert_allclose(mean, x.mean(0))
    np.testing.assert_allclose(hi - mean, half)
    np.testing.assert_allclose(mean - lo, half)


def test_binned_fraction_covers_every_episode_once():
    edges = _log_bins(1000, 30)
    assert edges[0] == 1 and edges[-1] == 1001 and np.all(np.diff(edges) >= 1)
    flags = np.zeros((3, 1000), dtype=bool)
    flags[:, 500:] = True
    f = binned_fraction(flags, edges)
    widths = np.diff(edges)
    assert np.isclose(np.sum(f * widths) / 1000, 0.5)  # bin fractions weighted by width give the overall fraction
    assert f[0] == 0.0 and f[-1] == 1.0


# ---------------------------------------------------------------------------- the training loop records G_k


class _Chain:
    """A scripted Discrete environment: from state 0, action 1 moves right, action 0 stays; state 3 is terminal.

    Rewards are drawn from the environment's own generator, so the stream matters.
    """

    def __init__(self):
        self.rng = None
        self.s = 0
        self.t = 0

    def reset(self, *, seed=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.s, self.t = 0, 0
        return 0, {}

    def step(self, a):
        self.s = min(self.s + int(a), 3)
        self.t += 1
        r = float(self.rng.normal(-1.0, 1.0)) if self.s < 3 else 5.0
        return self.s, r, self.s == 3, False, {}

    def close(self):
        pass


class _Recording(_Chain):
    def __init__(self):
        super().__init__()
        self.rewards: list[list[float]] = []

    def reset(self, *, seed=None):
        self.rewards.append([])
        return super().reset(seed=seed)

    def step(self, a):
        out = super().step(a)
        self.rewards[-1].append(out[1])
        return out


def _reference_train(env, agent, *, episodes, max_steps, seed, start_state, eval_policy_value):
    """The training loop as it was before it recorded returns (issue 9), kept here as the reference."""
    values, lengths, pols = np.empty(episodes), np.empty(episodes, dtype=np.int64), np.empty(episodes)
    obs, _ = env.reset(seed=int(seed))
    for ep in range(episodes):
        if ep:
            obs, _ = env.reset()
        s, t = int(obs), 0
        while t < max_steps:
            a = agent.act(s)
            obs, r, terminated, truncated, _ = env.step(a)
            agent.update(s, a, float(r), int(obs), bool(terminated))
            s, t = int(obs), t + 1
            if terminated or truncated:
                break
        lengths[ep] = t
        values[ep] = agent.value(start_state)
        pols[ep] = eval_policy_value(agent.greedy_policy())
    return values, pols, lengths


def _agent(seed):
    return make_agent("q", n_states=4, n_actions=2, gamma=0.9, hyper=QLearningHyper(epsilon=0.3), reward_range=(-4.0, 5.0),
                      rng=np.random.default_rng(seed))


def test_recording_the_returns_leaves_the_curves_unchanged():
    evaluate = lambda pi: float(pi[0])  # noqa: E731  (any deterministic function of the greedy policy)
    ref = _reference_train(_Chain(), _agent(7), episodes=60, max_steps=12, seed=3, start_state=0, eval_policy_value=evaluate)
    res = train(_Chain(), _agent(7), episodes=60, max_steps=12, seed=3, start_state=0, eval_policy_value=evaluate)
    np.testing.assert_array_equal(res.values, ref[0])
    np.testing.assert_array_equal(res.policy_values, ref[1])
    np.testing.assert_array_equal(res.lengths, ref[2])


def test_train_records_the_discounted_return_collected():
    env = _Recording()
    res = train(env, _agent(1), episodes=40, max_steps=12, seed=5, start_state=0)
    assert res.returns.shape == (40,)
    expected = [sum(0.9 ** t * r for t, r in enumerate(rs)) for rs in env.rewards]
    np.testing.assert_allclose(res.returns, expected, rtol=1e-12)
    # An explicit gamma overrides the agent's.
    env2 = _Recording()
    res2 = train(env2, _agent(1), episodes=40, max_steps=12, seed=5, start_state=0, gamma=0.5)
    np.testing.assert_allclose(res2.returns, [sum(0.5 ** t * r for t, r in enumerate(rs)) for rs in env2.rewards], rtol=1e-12)
    np.testing.assert_array_equal(res2.values, res.values)  # the discount of the bookkeeping does not touch learning


def test_train_without_a_discount_is_an_error():
    class NoGamma:
        name = "x"

        def act(self, s):
            return 1

        def update(self, *a):
            pass

        def value(self, s):
            return 0.0

        def greedy_policy(self):
            return np.zeros(4, dtype=int)

        def q_table(self):
            return np.zeros((4, 2))

    with pytest.raises(ValueError, match="gamma"):
        train(_Chain(), NoGamma(), episodes=2, max_steps=3, seed=0, start_state=0)
    env = _Recording()
    res = train(env, NoGamma(), episodes=2, max_steps=3, seed=0, start_state=0, gamma=1.0)
    np.testing.assert_allclose(res.returns, [sum(rs) for rs in env.rewards])  # gamma = 1: the plain sum


# ---------------------------------------------------------------------------- the paired bootstrap


def test_bootstrap_interval_is_seeded_and_contains_the_ratio():
    rng = np.random.default_rng(11)
    den = rng.lognormal(5.0, 0.6, size=10)
    num = 0.5 * den * rng.lognormal(0.0, 0.1, size=10)
    r1, ci1 = paired_bootstrap_ratio(num, den, rng=np.random.default_rng(42))
    r2, ci2 = paired_bootstrap_ratio(num, den, rng=np.random.default_rng(42))
    _, ci3 = paired_bootstrap_ratio(num, den, rng=np.random.default_rng(43))
    assert r1 == pytest.approx(num.mean() / den.mean())
    assert ci1 == ci2 and ci1 != ci3  # the seed fixes the interval, and it matters
    assert ci1[0] < r1 < ci1[1]
    rm, cim = paired_bootstrap_ratio(num, den, rng=np.random.default_rng(42), statistic="median")
    assert rm == pytest.approx(np.median(num) / np.median(den)) and cim[0] <= rm <= cim[1]


def test_the_bootstrap_is_paired():
    """Trial i of both learners shares its environment: resampling the pairs together sees the shared noise cancel."""
    rng = np.random.default_rng(5)
    den = rng.lognormal(5.0, 0.8, size=12)  # large trial-to-trial spread, shared by both learners
    num = 0.6 * den * rng.lognormal(0.0, 0.05, size=12)
    _, (lo, hi) = paired_bootstrap_ratio(num, den, rng=np.random.default_rng(0))
    # Unpaired: resample each sample on its own.
    g = np.random.default_rng(0)
    r = np.array([num[g.integers(0, 12, 12)].mean() / den[g.integers(0, 12, 12)].mean() for _ in range(4000)])
    ulo, uhi = np.quantile(r, [0.025, 0.975])
    assert hi - lo < 0.3 * (uhi - ulo)
    assert lo < 0.6 < hi


def test_bootstrap_edge_cases_and_readings():
    assert paired_bootstrap_ratio(np.array([1.0]), np.array([2.0]), rng=np.random.default_rng(0)) == (0.5, None)
    assert paired_bootstrap_ratio(np.array([1.0, 2.0]), np.array([0.0, 0.0]), rng=np.random.default_rng(0)) == (None, None)
    with pytest.raises(ValueError, match="paired"):
        paired_bootstrap_ratio(np.ones(3), np.ones(4), rng=np.random.default_rng(0))
    assert reading((0.2, 0.8)).startswith("lower")
    assert reading((1.1, 1.8)).startswith("higher")
    assert reading((0.7, 1.3)).startswith("not resolved")
    assert reading(None).startswith("not resolved")
    # Two learners that acted alike: their regret sums differ by rounding only (measured on mujoco-maze-20).
    assert reading((0.9999999999999993, 0.9999999999999996)).startswith("the same")
    assert reading((1.0, 1.0)).startswith("the same")
    assert reading((0.9999999999999993, 1.2)).startswith("not resolved")
    assert reading((0.99, 0.999999)).startswith("lower")
    # Below MIN_TRIALS_FOR_READING an interval gives no verdict: with 2 trials it is the two ratios' range.
    _, ci = paired_bootstrap_ratio(np.array([0.8, 0.9]), np.array([1.0, 1.0]), rng=np.random.default_rng(0))
    assert ci[1] < 1.0 and reading(ci).startswith("lower")
    assert reading(ci, trials=2).startswith(f"not resolved (2 trials: below {MIN_TRIALS_FOR_READING}")
    assert reading((0.2, 0.8), trials=MIN_TRIALS_FOR_READING).startswith("lower")
    assert reading((1.0, 1.0), trials=2).startswith("the same")  # equal at every trial needs no interval


def test_comparisons_table_pairs_and_best_rows():
    v_star = 0.0
    rng = np.random.default_rng(2)
    E = 30

    def curves(scale):
        pv = -np.abs(rng.normal(0, scale, size=(6, E)))
        return {"values": pv, "policy_values": pv, "returns": pv - rng.random((6, E))}

    c = {"q": curves(1.0), "cbc_q": curves(0.5), "ucb_q": curves(3.0), "cb_ucb_q": curves(0.4)}
    rows = comparisons_table(c, v_star, pairs=[("q", "cbc_q"), ("ucb_q", "cb_ucb_q")], causal=["cbc_q", "cb_ucb_q"],
                             blind=["q", "ucb_q"], seed=0, key="k")
    pairs = [(r["method"], r["baseline"], r["metric"], r["ratio_of"]) for r in rows if r["kind"] == "causal_vs_baseline"]
    assert pairs == [("cbc_q", "q", "greedy_regret", "mean"), ("cbc_q", "q", "greedy_regret", "median"), ("cbc_q", "q", "online_regret", "mean"),
                     ("cb_ucb_q", "ucb_q", "greedy_regret", "mean"), ("cb_ucb_q", "ucb_q", "greedy_regret", "median"),
                     ("cb_ucb_q", "ucb_q", "online_regret", "mean")]
    best_mean, best_median = [r for r in rows if r["kind"] == "best_causal_vs_best_blind"]
    greedy = {m: trial_totals(x, v_star)["greedy_regret"] for m, x in c.items()}
    totals = {m: g.mean() for m, g in greedy.items()}
    for best in (best_mean, best_median):
        assert best["method"] == min(("cbc_q", "cb_ucb_q"), key=totals.get)
        assert best["baseline"] == min(("q", "ucb_q"), key=totals.get)
    assert best_mean["ratio_of"] == "mean" and best_median["ratio_of"] == "median"
    assert best_mean["ratio"] == pytest.approx(totals[best_mean["method"]] / totals[best_mean["baseline"]])
    assert best_median["ratio"] == pytest.approx(np.median(greedy[best_median["method"]]) / np.median(greedy[best_median["baseline"]]))
    for r in rows:
        assert set(r) == {"kind", "method", "baseline", "metric", "ratio", "ratio_of", "ci95", "reading"}
        if r["ratio_of"] == "median":
            assert r["metric"] == "greedy_regret"


# ---------------------------------------------------------------------------- the summary of a tiny run


def test_summary_has_the_regret_keys_on_a_tiny_run(tmp_path):
    from causalnav.experiments.reproduce import reproduce

    out = tmp_path / "run"
    summary = reproduce(["paper-transition"], out=out, trials=3, episodes=60, workers=1, show_progress=False, log=lambda _: None)
    S = summary["scenarios"]["transition"]
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary))
    for m, M in S["methods"].items():
        assert set(M["regret"]) == {"online", "greedy"}
        for Q in (M["regret"]["online"], M["regret"]["greedy"], M["episodes_to_optimal_policy"]):
            assert set(Q) == {"median", "q25", "q75", "mean"}
        g = M["regret"]["greedy"]
        # Per-step contexts: no context-blind policy beats V* (up to the round-off of two solvers: an optimal
        # greedy policy from the first episode, as CBC-Q started at Q_lo has here, sums -1e-14-sized terms).
        assert -1e-9 <= g["q25"] <= g["median"] <= g["q75"]
        assert 0.0 <= M["final_policy_optimal"] <= 1.0
        lo, hi = M["final_policy_optimal_ci95"]
        assert lo <= M["final_policy_optimal"] <= hi
        # The totals are those of the trial files.
        pv = np.stack([np.load(out / "trials" / "transition" / m / f"trial-{k:03d}.npz")["policy_values"] for k in range(3)])
        G = np.stack([np.load(out / "trials" / "transition" / m / f"trial-{k:03d}.npz")["returns"] for k in range(3)])
        assert g["mean"] == pytest.approx(np.sum(S["V_star"] - pv, axis=1).mean())
        assert M["regret"]["online"]["mean"] == pytest.approx(np.sum(S["V_star"] - G, axis=1).mean())
        A = M["greedy_regret_anatomy"]  # the same trials, split: search before the first optimal policy, relapses after
        assert A["total"] == pytest.approx(g["mean"])
        assert A["before_first_optimal"] + A["after_first_optimal"] == pytest.approx(g["mean"])
    kinds = [(c["kind"], c["method"], c["baseline"], c["metric"]) for c in S["comparisons"]]
    assert ("causal_vs_baseline", "cbc_q", "q", "greedy_regret") in kinds
    assert ("causal_vs_baseline", "cb_ucb_q", "ucb_q", "online_regret") in kinds
    assert sum(k[0] == "best_causal_vs_best_blind" for k in kinds) == 2  # ratio of means and of medians
    for c in S["comparisons"]:
        if c["ci95"] is not None:
            assert c["ci95"][0] <= c["ratio"] <= c["ci95"][1]
    assert S["hyper_setting"] == "each_tuned" and set(S["hyper"]) == set(S["methods"])
    assert "with_baseline_hyper" in S
    # curves.csv carries the cumulative regret; its last row per method is the mean total.
    import csv

    with (out / "curves.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["method"] == "q"]
    assert float(rows[-1]["greedy_regret_cum_mean"]) == pytest.approx(S["methods"]["q"]["regret"]["greedy"]["mean"], rel=1e-5)
    assert float(rows[-1]["greedy_regret_cum_lo95"]) <= float(rows[-1]["greedy_regret_cum_mean"]) <= float(rows[-1]["greedy_regret_cum_hi95"])


def test_round_off_regrets_print_as_zero_not_minus_zero():
    # An optimal greedy policy from the first episode has a regret of about -1e-14 (two solvers' round-off);
    # the printed tables must say 0, and a real negative value must keep its sign.
    from causalnav.experiments.scoring import format_comparisons, format_methods

    Q = {"median": -1e-14, "q25": -2e-14, "q75": 0.0, "mean": -1e-14}
    M = {"episodes_to_band": {"q25": 3.0, "median": 4.0, "q75": 5.0}, "mean_curve_episodes_to_band": 4.0,
         "final_abs_error": 0.0, "final_policy_value": -1.5, "regret": {"greedy": Q, "online": {**Q, "mean": -3.0}},
         "episodes_to_optimal_policy": {"median": 1, "q25": 1, "q75": 1, "mean": 1.0}, "final_policy_optimal": 1.0}
    text = "\n".join(format_methods({"cbc_q": M}))
    assert "-0" not in text.replace("-1.5", "") and "0 [0, 0] 0" in text and "-3" in text
    row = {"ci95": [-1e-15, 0.036], "ratio": -0.0, "kind": "causal_vs_baseline", "method": "cbc_q", "baseline": "q",
           "metric": "greedy_regret", "ratio_of": "mean", "reading": "lower"}
    assert "= 0.000, ci95 [0.000, 0.036]" in format_comparisons([row])[0]


def _curves(rng, regrets_per_episode: dict[str, float], v_star: float, trials: int = 6, episodes: int = 20):
    """Curves whose greedy policy loses about ``regrets_per_episode[m]`` per episode (noisy), and returns a little more."""
    out = {}
    for m, loss in regrets_per_episode.items():
        pv = v_star - loss * rng.uniform(0.5, 1.5, size=(trials, episodes))
        out[m] = {"policy_values": pv, "returns": pv - 0.1}
    return out


def test_ratio_rows_read_each_setting_and_the_best_against_best_from_the_summary():
    rng = np.random.default_rng(7)
    v = -1.0
    own = _curves(rng, {"q": 1.0, "cbc_q": 0.2, "ucb_q": 2.0, "cb_ucb_q": 3.0}, v, trials=MIN_TRIALS_FOR_READING)
    # the causal learners with their baseline's values
    theirs = {**own, **_curves(rng, {"cbc_q": 0.5, "cb_ucb_q": 1.0}, v, trials=MIN_TRIALS_FOR_READING)}
    pairs = [("q", "cbc_q"), ("ucb_q", "cb_ucb_q")]
    table = lambda c: comparisons_table(c, v, pairs=pairs, causal=["cbc_q", "cb_ucb_q"], blind=["q", "ucb_q"], seed=0, key="k")
    S = {"comparisons": table(own), "with_baseline_hyper": {"methods": {"cbc_q": {}, "cb_ucb_q": {}},
                                                           "same_values_as_each_tuned": [], "comparisons": table(theirs)}}
    rows = ratio_rows(S)
    assert [(r["kind"], r["method"], r["baseline"]) for r in rows] == [
        ("causal_vs_baseline", "cbc_q", "q"), ("causal_vs_baseline", "cb_ucb_q", "ucb_q"),
        ("best_causal_vs_best_blind", "cbc_q", "q")]
    for row in rows[:2]:
        for setting, curves in (("each tuned", own), ("baseline's values", theirs)):
            c = row["settings"][setting]
            assert (c["method"], c["baseline"], c["metric"], c["ratio_of"]) == (row["method"], row["baseline"], "greedy_regret", "mean")
            num, den = (np.sum(v - curves[m]["policy_values"], axis=1).mean() for m in (row["method"], row["baseline"]))
            assert c["ratio"] == pytest.approx(num / den)
    assert rows[1]["settings"]["each tuned"]["reading"].startswith("higher")  # 3.0 against 2.0 per episode
    assert rows[1]["settings"]["baseline's values"]["reading"].startswith("lower")
    med = ratio_rows(S, ratio_of="median")
    assert all(c["ratio_of"] == "median" for r in med for c in r["settings"].values())
    online = ratio_rows(S, metric="online_regret")
    assert [r["kind"] for r in online] == ["causal_vs_baseline"] * 2  # best against best is on greedy-policy regret only
    # No baseline's-values block (or one whose learners all kept their own values): one setting.
    S["with_baseline_hyper"]["same_values_as_each_tuned"] = ["cbc_q", "cb_ucb_q"]
    assert all(list(r["settings"]) == ["each tuned"] for r in ratio_rows(S))
    assert ratio_rows({"comparisons": []}) == [] and ratio_rows({}) == []
    # A summary written before comparisons named their statistic (ratios of means then) and before the block
    # listed who kept their values: read as means, and both settings.
    old = {"comparisons": [{k: v for k, v in c.items() if k != "ratio_of"} for c in table(own) if c["ratio_of"] == "mean"],
           "with_baseline_hyper": {"methods": {"cbc_q": {}}, "comparisons": table(theirs)}}
    rows = ratio_rows(old)
    assert len(rows) == 3 and all(list(r["settings"]) == ["each tuned", "baseline's values"] for r in rows)
    assert all(r["settings"]["each tuned"] is not None for r in rows)
    assert all(r["settings"]["each tuned"] is None for r in ratio_rows(old, ratio_of="median"))


def test_the_best_against_best_row_keeps_each_settings_winners_in_one_row():
    rng = np.random.default_rng(8)
    v = -1.0
    own = _curves(rng, {"q": 1.0, "cbc_q": 0.2, "ucb_q": 2.0, "cb_ucb_q": 0.5}, v)
    theirs = {**own, **_curves(rng, {"cbc_q": 0.9, "cb_ucb_q": 0.3}, v)}  # with their baseline's values CB-UCB-Q is best
    pairs = [("q", "cbc_q"), ("ucb_q", "cb_ucb_q")]
    table = lambda c: comparisons_table(c, v, pairs=pairs, causal=["cbc_q", "cb_ucb_q"], blind=["q", "ucb_q"], seed=0, key="k")
    S = {"comparisons": table(own), "with_baseline_hyper": {"methods": {"cbc_q": {}, "cb_ucb_q": {}},
                                                           "same_values_as_each_tuned": [], "comparisons": table(theirs)}}
    best = [r for r in ratio_rows(S) if r["kind"] == "best_causal_vs_best_blind"]
    assert len(best) == 1
    assert best[0]["settings"]["each tuned"]["method"] == "cbc_q"
    assert best[0]["settings"]["baseline's values"]["method"] == "cb_ucb_q"
    assert (best[0]["method"], best[0]["baseline"]) == ("cbc_q", "q")  # the row is named after the first setting's winners


def test_regret_ratio_plot_writes_a_png_with_missing_and_clipped_ratios(tmp_path, monkeypatch):
    row = lambda ratio, ci, reading: {"kind": "causal_vs_baseline", "method": "cb_ucb_q", "baseline": "ucb_q", "metric": "greedy_regret",
                                      "ratio": ratio, "ratio_of": "mean", "ci95": ci, "reading": reading}
    rows = [{"kind": "causal_vs_baseline", "method": "cb_ucb_q", "baseline": "ucb_q",
             "settings": {"each tuned": row(0.5, [0.4, 0.6], "lower (ci95 below 1)"),
                          "baseline's values": row(1.9, [0.8, 4.1], "not resolved (ci95 contains 1)")}},
            {"kind": "causal_vs_baseline", "method": "cbc_q", "baseline": "q",
             "settings": {"each tuned": row(None, None, "not resolved (no interval)"), "baseline's values": None}},
            {"kind": "best_causal_vs_best_blind", "method": "cbc_q", "baseline": "q",
             "settings": {"each tuned": row(3.0, None, "not resolved (no interval)"),
                          "baseline's values": row(1.0, [1.0, 1.0], reading((1.0, 1.0)))}}]  # every reading scoring gives
    renamed = renames_into(monkeypatch)
    path = plot_regret_ratios(tmp_path / "ratios.png", {"a": rows, "b": rows[:1]}, labels={"cb_ucb_q": "CB-UCB-Q"},
                              targets={"1/5": 0.2}, title="t")
    assert_readable_plot(path)
    assert renamed == [path] and not list(tmp_path.glob(".*tmp*"))  # written whole, then renamed into place
