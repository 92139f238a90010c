"""Fair tuning: the grid screen finds a known interior optimum by extending edges, flags edge winners, and the configs carry per-learner values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from causalnav.agents import QLearningHyper, UCBQHyper, learner
from causalnav.configio import ConfigError
from causalnav.experiments.config import GridConfig, LearningConfig, load_run_config
from causalnav.experiments.tuning import FAMILY_AXES, confirm, confirm_pick, extend_axis, finalists, grid_builders, screen

EPS, LR, Q_INIT = FAMILY_AXES["q"]
BONUS, H = FAMILY_AXES["ucb"]


def _synthetic(score_of):
    """An ``evaluate`` for :func:`screen` whose score is a known function of the hyperparameters, counting calls."""
    calls = []

    def evaluate(batch):
        out = {}
        for m, items in batch.items():
            calls.append((m, len(items)))
            out[m] = [{"score": float(score_of(m, h)), "score_stderr": 0.01, "greedy_regret": {"median": 0.0}} for _, h in items]
        return out

    return evaluate, calls


def _ucb_score(m, h):
    # A bowl in log(bonus) and log(H), lowest at bonus 1e-5, H = 10: below the shipped grid's smallest bonus.
    return (math.log10(h.bonus_scale) + 5.0) ** 2 + (math.log10(h.horizon) - 1.0) ** 2


def test_screen_extends_an_edge_until_the_known_optimum_is_interior():
    learning = LearningConfig(methods=("ucb_q", "cb_ucb_q"),
                              grid=GridConfig(ucb_bonus_scale=(0.0003, 0.001, 0.003), ucb_horizon=(2.0, 5.0, 10.0, 20.0)))
    evaluate, calls = _synthetic(_ucb_score)
    report = screen(evaluate, grid_builders(learning, learning.methods), max_extensions=4, log=lambda _: None)
    for m in ("ucb_q", "cb_ucb_q"):
        R = report[m]
        assert R["winner_values"]["bonus_scale"] == pytest.approx(1e-5, rel=0.2)
        assert R["winner_values"]["horizon"] == 10.0
        assert not R["winner_on_edge"] and R["edges"] == {}
        assert min(R["axes"]["bonus_scale"]) < R["winner_values"]["bonus_scale"]  # extended past the optimum
        assert R["extensions"]["bonus_scale"] >= 2 and R["extensions"]["horizon"] == 0
        scores = [p["score"] for p in R["points"]]
        assert scores == sorted(scores) and R["winner_score"] == scores[0]
        # Every point of the final grid was scored once.
        assert len(R["points"]) == len(R["axes"]["bonus_scale"]) * len(R["axes"]["horizon"])
    # Both learners ran on the same grid with the same budget, in lockstep rounds.
    assert [n for m, n in calls if m == "ucb_q"] == [n for m, n in calls if m == "cb_ucb_q"]


def test_screen_flags_an_edge_winner():
    learning = LearningConfig(methods=("ucb_q",), grid=GridConfig(ucb_bonus_scale=(0.0003, 0.001, 0.003), ucb_horizon=(5.0, 10.0, 20.0)))
    evaluate, _ = _synthetic(_ucb_score)
    R = screen(evaluate, grid_builders(learning, learning.methods), max_extensions=0, log=lambda _: None)["ucb_q"]
    assert R["winner_values"] == {"bonus_scale": 0.0003, "horizon": 10.0}
    assert R["winner_on_edge"] and R["edges"] == {"bonus_scale": "low"}
    assert R["extensions_exhausted"] == ["bonus_scale"] and R["at_admissible_bound"] == []


def test_an_edge_at_the_admissible_bound_is_flagged_as_such():
    # Score falls with lr_exponent: the optimum is omega = 1, the bound of (0.5, 1].
    learning = LearningConfig(methods=("q",), grid=GridConfig(q_epsilon=(0.05, 0.1, 0.2), q_lr_exponent=(0.7, 0.8, 0.9, 1.0)))
    evaluate, _ = _synthetic(lambda m, h: -h.lr_exponent + (math.log10(h.epsilon) + 1.0) ** 2)
    R = screen(evaluate, grid_builders(learning, learning.methods), max_extensions=3, log=lambda _: None)["q"]
    assert R["winner_values"] == {"epsilon": 0.1, "lr_exponent": 1.0}
    assert R["winner_on_edge"] and R["at_admissible_bound"] == ["lr_exponent"]
    assert R["extensions"]["lr_exponent"] == 0


def test_extend_axis_rules():
    assert extend_axis(BONUS, [0.0003, 0.001], "low") == pytest.approx(9e-5)  # geometric on a log axis
    assert extend_axis(H, [10.0, 20.0], "high") == 40.0
    assert extend_axis(LR, [0.6, 0.7], "low") == 0.55  # 0.5 is excluded: halfway to the open bound
    assert extend_axis(LR, [0.5125, 0.525], "low") is None  # within 2.5 % of the range from the open bound: at the bound
    assert extend_axis(LR, [0.9, 1.0], "high") is None  # 1 is the closed bound
    assert extend_axis(EPS, [0.5, 0.8], "high") == 1.0  # past the closed bound: the bound itself
    assert extend_axis(BONUS, [0.0, 1e-5], "low") is None  # 0, no bonus, is the end of the axis
    assert extend_axis(H, [2.0, 5.0], "low") == 1.0
    assert extend_axis(H, [5.0], "low") is None  # a one-value axis is fixed, not tuned


def test_grid_values_outside_the_admissible_range_are_refused():
    learning = LearningConfig(methods=("q",), grid=GridConfig(q_epsilon=(0.0, 0.1)))
    with pytest.raises(ValueError, match="q_epsilon"):
        grid_builders(learning, learning.methods)


def test_tuned_tables_fall_back_to_the_family_and_feed_the_baseline_setting():
    L = LearningConfig(q=QLearningHyper(epsilon=0.05, lr_exponent=0.7, q_init=1.0), ucb=UCBQHyper(bonus_scale=0.0003, horizon=10.0),
                       tuned={"cbc_q": {"epsilon": 0.2}, "cb_ucb_q": {"bonus_scale": 0.001}})
    assert L.hyper_for("cbc_q") == QLearningHyper(epsilon=0.2, lr_exponent=0.7, q_init=1.0)
    assert L.hyper_for("q") == L.q and L.baseline_hyper_for("cbc_q") == L.q
    assert L.hyper_for("cb_ucb_q") == UCBQHyper(bonus_scale=0.001, horizon=10.0)
    assert L.baseline_hyper_for("cb_ucb_q") == L.ucb
    assert L.rerun_with_baseline_values() == ("cbc_q", "cb_ucb_q")
    assert L.hyper_in("cbc_q", "baseline") == L.q and L.primary_setting == "each_tuned"
    same = LearningConfig(tuned={"cbc_q": {"epsilon": 0.1}})  # the default family value: nothing to rerun
    assert same.rerun_with_baseline_values() == ()
    assert LearningConfig(hyper="baseline", tuned={"cbc_q": {"epsilon": 0.2}}).primary_setting == "baseline"
    assert LearningConfig(hyper="each_tuned", tuned={"cbc_q": {"epsilon": 0.2}}).rerun_with_baseline_values() == ()


def test_a_bad_tuned_table_names_the_learner_and_key(tmp_path):
    for body, named in (("[learning.tuned.cbc_q]\nbonus_scale = 0.1\n", "tuned.cbc_q: unknown key 'bonus_scale'"),
                        ("[learning.tuned.nope]\nepsilon = 0.1\n", "tuned.nope: unknown learner"),
                        ("[learning.tuned.cbc_q]\nepsilon = 2.0\n", "epsilon must lie in")):
        p = tmp_path / "bad.toml"
        p.write_text('extends = "paper-reward"\n' + body)
        with pytest.raises(ConfigError, match=named):
            load_run_config(p)


def test_the_shipped_paper_configs_carry_both_settings():
    for name in ("paper-reward", "paper-transition"):
        L = load_run_config(name).learning
        assert L.hyper == "both"
        for m in L.methods:  # every learner resolves in both settings, to its own type and its baseline's values
            spec = learner(m)
            own, base = L.hyper_for(m), L.baseline_hyper_for(m)
            assert isinstance(own, spec.hyper_type) and isinstance(base, spec.hyper_type)
            assert base == L.hyper_for(spec.baseline or m)
            if spec.baseline is None:
                assert own == base


def test_tuning_trials_are_on_seeds_disjoint_from_the_measured():
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.seeds import MEASURE, TUNE

    (run,) = prepare(["paper-reward"], trials=3, episodes=5, seed=None)
    measured = {s.seeds()[0] for s in make_specs(run, ["q"], trials=3, purpose=MEASURE, out=None)}
    tuning = {s.seeds()[0] for s in make_specs(run, ["q"], trials=3, purpose=TUNE, out=None)}
    assert measured.isdisjoint(tuning) and len(tuning) == 3


def test_reproduce_tune_writes_every_point_and_the_winners(tmp_path):
    from causalnav.experiments.reproduce import tune

    cfg = tmp_path / "tiny.toml"
    cfg.write_text('extends = "paper-transition"\n[learning]\nmethods = ["q", "cbc_q"]\nepisodes = 30\n'
                   "[learning.grid]\nq_epsilon = [0.1, 0.2]\nq_lr_exponent = [0.8]\nq_q_init = []\ntrials = 2\nmax_extensions = 1\n")
    report = tune([str(cfg)], out=tmp_path / "t", episodes=None, seed=None, workers=1, show_progress=False, log=lambda _: None)
    entry = report["transition"]
    assert entry["episodes"] == 30 and entry["trials"] == 2
    for m in ("q", "cbc_q"):
        R = entry["methods"][m]
        assert R["winner"]["lr_exponent"] == 0.8 and "lr_exponent" not in R["edges"]  # a fixed axis has no edge
        assert {tuple(sorted(p["values"].items())) for p in R["points"]} >= {(("epsilon", 0.1), ("lr_exponent", 0.8)),
                                                                               (("epsilon", 0.2), ("lr_exponent", 0.8))}
        assert all(np.isfinite(p["score"]) and p["score"] >= -1e-9 for p in R["points"])  # -1e-14: round-off of an optimal policy
    toml = (tmp_path / "t" / "tuning-transition.toml").read_text()
    assert "[learning.q]" in toml and "[learning.tuned.cbc_q]" in toml
    # The winners' tables load as a config.
    cfg2 = tmp_path / "tuned.toml"
    cfg2.write_text(f'extends = "{cfg}"\n' + toml)
    L = load_run_config(cfg2).learning
    assert L.hyper_for("cbc_q").epsilon == entry["methods"]["cbc_q"]["winner"]["epsilon"]
    # Resumable: a second call reads the finished tuning trials back and gives the same report.
    again = tune([str(cfg)], out=tmp_path / "t", episodes=None, seed=None, workers=1, show_progress=False, log=lambda _: None)
    assert again == report


def test_the_start_axis_is_bounded_by_the_a_priori_value_range_and_untuned_when_empty():
    # A bowl whose optimum, q_init = -20, lies past the most pessimistic start the rewards allow (-10):
    # the screen must stop at that closed bound and say so, not extend into starts that mean nothing.
    learning = LearningConfig(methods=("q", "cbc_q"), q=QLearningHyper(q_init=3.0),
                              grid=GridConfig(q_epsilon=(0.1,), q_lr_exponent=(0.8,), q_q_init=(-10.0, 0.0, 10.0)))
    evaluate, _ = _synthetic(lambda m, h: (h.q_init + 20.0) ** 2)
    grids = grid_builders(learning, learning.methods, value_range=(-10.0, 100.0))
    R = screen(evaluate, grids, max_extensions=3, log=lambda _: None)
    for m in ("q", "cbc_q"):
        assert R[m]["winner_values"]["q_init"] == -10.0
        assert R[m]["at_admissible_bound"] == ["q_init"] and R[m]["extensions"]["q_init"] == 0
    # Optimistic optimum: the high edge extends by the axis's step, and never past r_max / (1 - gamma).
    evaluate, _ = _synthetic(lambda m, h: (h.q_init - 25.0) ** 2)
    R = screen(evaluate, grid_builders(learning, ("q",), value_range=(-10.0, 100.0)), max_extensions=5, log=lambda _: None)["q"]
    assert R["winner_values"]["q_init"] in (20.0, 30.0) and not R["winner_on_edge"]
    assert extend_axis(grids["q"][0][2], [90.0, 95.0], "high") == 100.0
    # A start outside the range is refused with the range in the message.
    bad = LearningConfig(methods=("q",), grid=GridConfig(q_q_init=(-50.0, 0.0)))
    with pytest.raises(ValueError, match=r"grid.q_q_init: -50.0 is outside the admissible range of q_init, \[-10, 100\]"):
        grid_builders(bad, bad.methods, value_range=(-10.0, 100.0))
    # Empty (the default): no q_init axis, and every point keeps the learner's own start.
    plain = LearningConfig(methods=("q",), q=QLearningHyper(q_init=3.0), grid=GridConfig(q_epsilon=(0.1, 0.2), q_lr_exponent=(0.8,)))
    axes, vals, build = grid_builders(plain, plain.methods, value_range=(-10.0, 100.0))["q"]
    assert [a.name for a in axes] == ["epsilon", "lr_exponent"]
    assert build({"epsilon": 0.2, "lr_exponent": 0.8}).q_init == 3.0
    with pytest.raises(ValueError, match="q_q_init lists a value twice"):
        GridConfig(q_q_init=(0.0, 0.0))


def test_the_shipped_grids_tune_the_start_within_the_value_range():
    for name in ("paper-reward", "paper-transition", "mujoco-wind", "mujoco-lighting"):
        G = load_run_config(name).learning.grid
        assert min(G.q_q_init) == -10.0 and 0.0 in G.q_q_init  # the most pessimistic start and the paper's


def test_a_grid_value_outside_its_range_is_a_one_line_config_error(tmp_path):
    # The start axis's range is known only once the scenario's rewards are: the check runs at tuning time,
    # and must end as the CLI's one-line error (exit 2), not a traceback, before any trial runs.
    from causalnav.cli import main

    cfg = tmp_path / "bad.toml"
    cfg.write_text('extends = "paper-reward"\n[learning]\nmethods = ["q"]\n[learning.grid]\nq_q_init = [-50.0, 0.0]\ntrials = 2\n')
    with pytest.raises(ConfigError, match=r"^reward: learning.grid.q_q_init: -50.0 is outside the admissible range of q_init, \[-10, 100\]$"):
        from causalnav.experiments.reproduce import tune

        tune([str(cfg)], out=tmp_path / "t", episodes=None, seed=None, workers=1, show_progress=False, log=lambda _: None)
    assert not (tmp_path / "t" / "tune-trials").exists()
    assert main(["reproduce", str(cfg), "--tune", "--workers", "1", "--no-progress", "--out", str(tmp_path / "t2")]) == 2


def _scored(values, score, share):
    return {"values": values, "score": score, "final_policy_optimal": share}


def test_confirm_pick_keeps_a_winner_that_ends_optimal_often_enough_and_else_takes_the_least_regret_that_does():
    a, b, c = _scored({"h": 160}, 440.0, 0.945), _scored({"h": 80}, 448.0, 0.995), _scored({"h": 40}, 530.0, 1.0)
    # The screening's winner (first) fails the share: the least regret among those that meet it.
    assert confirm_pick([a, b, c], 0.95) == {"point": b, "feasible": True}
    # A winner that meets it stands, even beside a finalist of smaller mean: the stage tests, it does not re-rank.
    assert confirm_pick([b, _scored({"h": 100}, 430.0, 1.0)], 0.95) == {"point": b, "feasible": True}
    # Exactly the share is enough, for the winner and for a replacement.
    at = _scored({"h": 60}, 450.0, 0.95)
    assert confirm_pick([at, c], 0.95) == {"point": at, "feasible": True}
    assert confirm_pick([a, at, c], 0.95) == {"point": at, "feasible": True}
    assert confirm_pick([at, _scored({"h": 70}, 400.0, 1.0)], 0.95)["point"] is at
    assert confirm_pick([a, b, c], 0.0)["point"] is a
    # None feasible: the largest share, then the least regret; and said so.
    d = _scored({"h": 20}, 500.0, 0.9)
    assert confirm_pick([a, d], 0.99) == {"point": a, "feasible": False}
    assert confirm_pick([_scored({"h": 1}, 9.0, 0.9), d], 0.99)["point"]["values"] == {"h": 1}
    with pytest.raises(ValueError, match="^confirm_pick needs at least one finalist$"):
        confirm_pick([], 0.95)


def test_finalists_are_the_winner_and_the_points_within_the_standard_errors():
    report = {"winner_values": {"h": 160}, "winner_score": 100.0, "winner_score_stderr": 5.0,
              "points": [{"values": {"h": 160}, "score": 100.0}, {"values": {"h": 80}, "score": 109.9},
                         {"values": {"h": 40}, "score": 110.1}]}
    assert finalists(report, 2.0) == [{"h": 160}, {"h": 80}]
    # A point exactly two standard errors above the winner is a finalist.
    edge = {**report, "points": [*report["points"], {"values": {"h": 20}, "score": 110.0}]}
    assert finalists(edge, 2.0) == [{"h": 160}, {"h": 80}, {"h": 20}]
    assert finalists(report, 0.0) == [{"h": 160}]
    assert finalists({**report, "winner_score_stderr": None}, 2.0) == [{"h": 160}]


def _stalling(trials_seen, other_share=1.0, stalls=lambda h: h.horizon == 160.0):
    """An ``evaluate`` where H 160 scores best on few trials but stalls in 6 of 100 on many; the others end optimal in
    ``other_share`` of them. Standard errors are 5 on the screening's trials and 2 on the confirmation's."""
    def evaluate(batch, trials=12, desc=""):
        trials_seen.append(trials)
        out = {}
        for m, items in batch.items():
            rows = []
            for _, h in items:
                many = trials > 12
                share = (0.94 if stalls(h) else other_share) if many else 1.0
                rows.append({"score": 440.0 if h.horizon == 160.0 else 445.0 + abs(math.log2(h.horizon / 80.0)) * 60.0,
                             "score_stderr": 2.0 if many else 5.0, "greedy_regret": {"median": 0.0},
                             "final_policy_optimal": share})
            out[m] = rows
        return out
    return evaluate


def test_the_confirmation_stage_moves_a_winner_that_stalls_on_more_trials_and_keeps_one_that_does_not():
    G = GridConfig(ucb_bonus_scale=(0.0, 1e-5), ucb_horizon=(40.0, 80.0, 160.0), trials=12, confirm_trials=100)
    learning = LearningConfig(methods=("ucb_q",), grid=G)
    grids = grid_builders(learning, learning.methods)
    seen: list[int] = []
    evaluate = _stalling(seen)
    report = screen(evaluate, grids, max_extensions=0, log=lambda _: None)
    S = dict(report["ucb_q"])
    assert S["winner_values"]["horizon"] == 160.0
    assert S["at_admissible_bound"] == ["bonus_scale"] and S["extensions_exhausted"] == ["horizon"]
    lines: list[str] = []
    confirm(report, evaluate, grids, G, log=lines.append)
    R = report["ucb_q"]
    assert seen[-1] == 100  # the finalists ran on the confirmation trials
    assert R["winner_values"]["horizon"] == 80.0 and R["winner"]["horizon"] == 80.0
    assert R["winner_score"] == 445.0 and R["winner_score_stderr"] == 2.0  # the confirmation's, not the screening's
    assert R["screening_winner_values"]["horizon"] == 160.0 and R["screening_winner_score"] == 440.0
    C = R["confirmation"]
    assert C["winner_moved"] and C["winner_meets_share"] and not C["screening_winner_meets_share"]
    assert (C["trials"], C["min_final_optimal"], C["within_se"]) == (100, 0.95, 2.0)
    # The scores ignore the bonus: both bonus values of H 160 and 80 are finalists, 40 is beyond 2 se.
    assert sorted(f["values"]["horizon"] for f in C["finalists"]) == [80.0, 80.0, 160.0, 160.0]
    assert C["finalists"][0]["values"] == S["winner_values"]
    assert C["finalists"][0]["final_policy_optimal_ci95"][0] < 0.94 < C["finalists"][0]["final_policy_optimal_ci95"][1]
    # The confirmed winner's edges are its own: bonus 0 (the first of the tie) at the axis's admissible bound, and
    # H 80 interior, where the screening's winner had run out of extensions at H 160.
    assert R["winner_values"]["bonus_scale"] == 0.0
    assert R["edges"] == {"bonus_scale": "low"} and R["winner_on_edge"] is True
    assert R["at_admissible_bound"] == ["bonus_scale"] and R["extensions_exhausted"] == []
    assert lines == ["  ucb_q: screening winner {'bonus_scale': 0.0, 'horizon': 160.0}: 94.0% end optimal; 4 finalists; "
                     "{'bonus_scale': 0.0, 'horizon': 80.0} chosen, 100.0%, mean greedy-policy regret 445.0"]
    # A winner exactly at the share stands, and its finalists are not run.
    G2 = GridConfig(ucb_bonus_scale=(0.0,), ucb_horizon=(40.0, 80.0, 120.0), trials=12, confirm_trials=100)
    grids2 = grid_builders(LearningConfig(methods=("ucb_q",), grid=G2), ("ucb_q",))
    report2 = screen(_stalling([], other_share=0.95), grids2, max_extensions=0, log=lambda _: None)
    lines = []
    confirm(report2, _stalling([], other_share=0.95), grids2, G2, log=lines.append)
    C2 = report2["ucb_q"]["confirmation"]
    assert report2["ucb_q"]["winner_values"]["horizon"] == 80.0 and not C2["winner_moved"]
    assert C2["screening_winner_meets_share"] and C2["winner_meets_share"] and len(C2["finalists"]) == 1
    assert lines == ["  ucb_q: screening winner {'bonus_scale': 0.0, 'horizon': 80.0}: 95.0% of 100 trials end optimal: stands"]
    # No finalist meets a share of 1: the largest share wins, and the log says that none meets it.
    G3 = GridConfig(ucb_bonus_scale=(0.0,), ucb_horizon=(40.0, 80.0, 160.0), trials=12, confirm_trials=100,
                    confirm_min_final_optimal=1.0)
    grids3 = grid_builders(LearningConfig(methods=("ucb_q",), grid=G3), ("ucb_q",))
    report3 = screen(_stalling([], other_share=0.99), grids3, max_extensions=0, log=lambda _: None)
    lines = []
    confirm(report3, _stalling([], other_share=0.99), grids3, G3, log=lines.append)
    R3 = report3["ucb_q"]
    assert R3["winner_values"]["horizon"] == 80.0 and not R3["confirmation"]["winner_meets_share"]
    assert report3["ucb_q"]["edges"] == {} and R3["winner_on_edge"] is False  # H 160 was the screening's high edge
    # Only bonus 0 stalls at H 160: the tie at bonus 1e-5 replaces it, off the bonus axis's admissible bound.
    G4 = GridConfig(ucb_bonus_scale=(0.0, 1e-5, 3e-5), ucb_horizon=(80.0, 160.0, 320.0), trials=12, confirm_trials=100)
    grids4 = grid_builders(LearningConfig(methods=("ucb_q",), grid=G4), ("ucb_q",))
    ev4 = _stalling([], stalls=lambda h: h.horizon == 160.0 and h.bonus_scale == 0.0)
    report4 = screen(ev4, grids4, max_extensions=0, log=lambda _: None)
    assert report4["ucb_q"]["at_admissible_bound"] == ["bonus_scale"]
    confirm(report4, ev4, grids4, G4, log=lambda _: None)
    R4 = report4["ucb_q"]
    assert R4["winner_values"] == {"bonus_scale": 1e-5, "horizon": 160.0}
    assert R4["edges"] == {} and R4["at_admissible_bound"] == [] and R4["extensions_exhausted"] == []
    assert lines == ["  ucb_q: screening winner {'bonus_scale': 0.0, 'horizon': 160.0}: 94.0% end optimal; 2 finalists; "
                     "{'bonus_scale': 0.0, 'horizon': 80.0} chosen, 99.0%, mean greedy-policy regret 445.0 (NO FINALIST MEETS THE SHARE)"]


@pytest.mark.parametrize("bad, match", [({"confirm_trials": 12}, "more than grid.trials"),
                                        ({"confirm_trials": 10**6}, "at most"),
                                        ({"confirm_min_final_optimal": 1.5}, r"\[0, 1\]"),
                                        ({"confirm_within_se": -1.0}, ">= 0")])
def test_a_bad_confirmation_setting_is_refused_with_its_name(bad, match):
    with pytest.raises(ValueError, match=match):
        GridConfig(trials=12, **bad)


def test_reproduce_tune_with_confirmation_reuses_the_screening_trials_and_records_the_stage(tmp_path):
    from causalnav.experiments.reproduce import tune

    cfg = tmp_path / "tiny.toml"
    cfg.write_text('extends = "paper-transition"\n[learning]\nmethods = ["ucb_q"]\nepisodes = 30\n'
                   "[learning.grid]\nucb_bonus_scale = [0.0, 1e-5]\nucb_horizon = [10.0]\ntrials = 2\nmax_extensions = 0\n"
                   "confirm_trials = 4\nconfirm_within_se = 1000.0\n")
    report = tune([str(cfg)], out=tmp_path / "t", episodes=None, seed=None, workers=1, show_progress=False, log=lambda _: None)
    R = report["transition"]["methods"]["ucb_q"]
    assert report["transition"]["confirm_trials"] == 4
    C = R["confirmation"]
    assert C["trials"] == 4
    assert R["winner_values"] in [f["values"] for f in C["finalists"]]
    files = sorted((tmp_path / "t" / "tune-trials").rglob("trial-*.npz"))
    # Every scored finalist's 4 trials, the screening's 2 among them (not run twice); a point not needed keeps its 2.
    assert len(files) == 4 * len(C["finalists"]) + 2 * (2 - len(C["finalists"]))
    assert C["screening_winner_meets_share"] == (C["finalists"][0]["final_policy_optimal"] >= C["min_final_optimal"])
    assert len(C["finalists"]) == (1 if C["screening_winner_meets_share"] else 2)
    # The winner is the feasible finalist of least regret on the 4 trials.
    best = confirm_pick(C["finalists"], C["min_final_optimal"])["point"]
    assert R["winner_values"] == best["values"] and R["winner_score"] == best["score"]
