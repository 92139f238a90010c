"""Figures as PNG files: learning curves (the paper's Figs. 4-7, with the regret beside them) and sweep plots; matplotlib is imported here only."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from causalnav.agents import LEARNERS, comparisons
from causalnav.atomicio import atomic_write_bytes
from causalnav.experiments.scoring import cumulative_regret, mean_band, policy_is_optimal, ratio_rows

#: Colours as in the paper: the baseline blue, the causal variant magenta; reference lines black, red, green.
METHOD_STYLE = {
    "q": ("Q-learning", "tab:blue"),
    "cbc_q": ("CBC-Q (Alg. 2)", "m"),
    "ucb_q": ("UCB-Q", "tab:blue"),
    "cb_ucb_q": ("CB-UCB-Q (Alg. 3)", "m"),
}
#: Colours of further learners in one figure, in order (the registry may grow).
EXTRA_COLOURS = ("tab:orange", "tab:green", "tab:brown", "tab:olive", "tab:cyan")
LINE_STYLE = {
    "naive model value": ("k", "--"),
    "naive policy, true return": ("tab:red", "-"),
    "V* (true model)": ("tab:green", "--"),
}
NAIVE_LINES_BESIDE = "q"
"""Comparisons against this baseline draw the naive model's lines, as the paper's Figs. 4 and 6 do."""
#: Log-spaced episode bins of the "greedy policy optimal" panel.
OPTIMAL_BINS = 48


def _log_bins(episodes: int, n_bins: int = OPTIMAL_BINS) -> np.ndarray:
    """Bin edges ``1 = e_0 < e_1 < ... = episodes + 1``, roughly geometric (the first bins hold one episode each)."""
    edges = np.unique(np.round(np.geomspace(1, episodes + 1, n_bins + 1)).astype(int))
    edges[0], edges[-1] = 1, episodes + 1
    return np.unique(edges)


def binned_fraction(flags: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The fraction of true entries of ``flags`` (trials, E) in each episode bin ``[e_i, e_{i+1})`` (1-based episodes), shape (bins,)."""
    return np.array([flags[:, a - 1:b - 1].mean() for a, b in zip(edges[:-1], edges[1:])])


def _styles(methods: list[str]) -> dict[str, tuple[str, str]]:
    out, extra = {}, iter(EXTRA_COLOURS)
    for m in methods:
        out[m] = METHOD_STYLE.get(m) or (m, next(extra, "grey"))
    return out


def plot_comparison(
    path: str | Path,
    curves: dict[str, dict[str, np.ndarray]],
    *,
    v_star: float,
    lines: dict[str, float],
    band: tuple[float, float] | None = None,
    value_bounds: tuple[float, float] | None = None,
    title: str = "",
    dashed: dict[str, tuple[str, dict[str, np.ndarray]]] | None = None,
) -> Path:
    """Four panels against episodes: the paper's two (left) and the regret (right).

    (a) the learner's ``V_hat(s0)`` (log episodes; mean over trials, 10-90 % of trials
    shaded); (b) the fraction of (trial, episode) pairs whose greedy policy is optimal at
    s0, per log-spaced bin of episodes (the paper's per-episode true value flickers between
    optimal and not from one episode to the next, which draws as a solid block); (c) the
    cumulative greedy-policy regret and (d) the cumulative online regret (mean over
    trials, 95 % t band of the mean). Where a mean curve leaves panel (a)'s axes (the
    optimistic start of UCB-Q), the panel says so.

    Args:
        path: output PNG.
        curves: method -> ``{"values", "policy_values", "returns"}``, each (trials, E).
        v_star: ``V*(s0)``, the regret's reference.
        lines: label -> value at the start state, horizontal references in panel (a).
        band: ``(V* - band, V* + band)``, drawn lightly in panel (a).
        value_bounds: the causal bounds ``[V_lo(s0), V_hi(s0)]``, dotted in panel (a).
        title: figure title.
        dashed: further curves drawn dashed in the regret panels only, as
            ``name -> (label, curves)`` (a causal learner with its baseline's hyperparameters).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(14, 8.6), gridspec_kw={"height_ratios": [3, 2]})
    (ax_v, ax_g), (ax_p, ax_o) = axes
    style = _styles(list(curves) + list(dashed or {}))
    E = next(iter(curves.values()))["values"].shape[1]
    episodes = np.arange(1, E + 1)

    # (a) the value estimate, as in the paper.
    refs = list(lines.values()) + (list(value_bounds) if value_bounds else [])
    means = {m: c["values"].mean(0) for m, c in curves.items()}
    for method, c in curves.items():
        label, colour = style[method]
        p10, p90 = np.quantile(c["values"], [0.1, 0.9], axis=0)
        ax_v.plot(episodes, means[method], color=colour, lw=1.6, label=label)
        ax_v.fill_between(episodes, p10, p90, color=colour, alpha=0.18, lw=0)
    for label, value in lines.items():
        colour, ls = LINE_STYLE.get(label, ("grey", ":"))
        ax_v.axhline(value, color=colour, ls=ls, lw=1.3, label=f"{label} = {value:.3f}")
    if band is not None:
        ax_v.axhspan(*band, color="tab:green", alpha=0.10, lw=0, label=f"band V* +/- {(band[1] - band[0]) / 2:g}")
    if value_bounds is not None:
        for v in value_bounds:
            ax_v.axhline(v, color="grey", ls=":", lw=1.2)
        ax_v.plot([], [], color="grey", ls=":", label=f"causal bounds on V*(s0): [{value_bounds[0]:.2f}, {value_bounds[1]:.2f}]")
    # Optimistic learners start near r_max / (1 - gamma): the axes show where the means spend
    # most of the run, and the panel names every curve that leaves them and until when.
    m = np.concatenate(list(means.values()))
    lo = min(min(refs), float(np.quantile(m, 0.02))) - 0.3
    hi = max(max(refs), float(np.quantile(m, 0.9))) + 0.3
    ax_v.set_ylim(lo, hi)
    notes = []
    for method, mc in means.items():
        out = np.flatnonzero((mc > hi) | (mc < lo))
        if out.size:
            where = "above" if mc[out[0]] > hi else "below"
            notes.append(f"{style[method][0]}: mean {where} the axes in episodes {out[0] + 1}-{out[-1] + 1} "
                         f"(starts at {mc[0]:.3g})")
    if notes:
        ax_v.text(0.99, 0.97, "clipped: " + "\n".join(notes), transform=ax_v.transAxes, ha="right", va="top", fontsize=7.5,
                  bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    ax_v.set_ylabel(r"value estimate $\hat V(s_0)$")
    ax_v.set_title(r"(a) $\hat V(s_0)$: mean over trials, 10-90 % of trials shaded", fontsize=9)

    # (b) how often the greedy policy is optimal, per log-spaced bin of episodes.
    edges = _log_bins(E)
    for method, c in curves.items():
        label, colour = style[method]
        ax_p.stairs(binned_fraction(policy_is_optimal(c["policy_values"], v_star), edges), edges, color=colour, lw=1.8,
                    baseline=None, label=label)
    ax_p.set_ylim(-0.03, 1.03)
    ax_p.set_ylabel("greedy policy optimal\n(fraction of trials x episodes)")
    ax_p.set_title("(b) greedy policy optimal at $s_0$ ($V^{\\pi_k}(s_0) \\geq V^* - 10^{-6}|V^*|$), "
                   "per log-spaced bin of episodes", fontsize=9)

    # (c), (d) cumulative regret, mean and 95 % band of the mean.
    n_trials = next(iter(curves.values()))["values"].shape[0]
    for ax, key, name in ((ax_g, "policy_values", "greedy-policy"), (ax_o, "returns", "online")):
        drawn = [(m, c, "-") for m, c in curves.items()] + [(m, c, "--") for m, (_, c) in (dashed or {}).items()]
        for method, c, ls in drawn:
            if c.get(key) is None:
                continue
            label = style[method][0] if ls == "-" else dashed[method][0]
            colour = style[method][1]
            mean, lo95, hi95 = mean_band(cumulative_regret(c[key], v_star))
            ax.plot(episodes, mean, color=colour, lw=1.6, ls=ls, label=label)
            ax.fill_between(episodes, lo95, hi95, color=colour, alpha=0.15 if ls == "-" else 0.08, lw=0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(f"cumulative {name} regret")
    ax_g.set_title(r"(c) greedy-policy regret $\sum_{j \leq k} (V^* - V^{\pi_j}(s_0))$: mean, 95 % t band of the mean"
                   f" ({n_trials} trials)", fontsize=9)
    ax_o.set_title(r"(d) online regret $\sum_{j \leq k} (V^* - G_j)$, $G_j$ the discounted return collected: mean, 95 % t band",
                   fontsize=9)
    for ax in axes.ravel():
        ax.grid(alpha=0.3, which="both")
        ax.set_xscale("log")
        ax.set_xlim(0.9, E * 1.1)
    for ax in (ax_p, ax_o):
        ax.set_xlabel("episode (log scale)")
    fig.suptitle(title, fontsize=11)
    handles, labels = ax_v.get_legend_handles_labels()
    h2, l2 = ax_g.get_legend_handles_labels()
    for h, lab in zip(h2, l2):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8.5, frameon=False)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    _save(fig, path, dpi=100)  # appear whole or not at all, like every other result file
    return path


def _x_positions(values: list) -> tuple[list[float], list[str] | None, bool]:
    """Numeric x values as they are (log scale when they span a factor of 20 or more); anything else by position."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        vs = [float(v) for v in values]
        log = min(vs) > 0 and max(vs) / min(vs) >= 20
        return vs, None, log
    return list(range(len(values))), [str(v) for v in values], False


def _draw_intervals(ax, intervals, *, label: str, colour, offset: float = 0.0) -> None:
    xs, ticks, log = _x_positions([iv.x for iv in intervals])
    if log:
        xs = [x * (1 + offset) for x in xs]
        ax.set_xscale("log")
    else:
        span = (max(xs) - min(xs)) if len(xs) > 1 else 1.0
        xs = [x + offset * span for x in xs]
    means = [iv.mean for iv in intervals]
    err = [[iv.mean - iv.lo for iv in intervals], [iv.hi - iv.mean for iv in intervals]]
    ax.errorbar(xs, means, yerr=err, color=colour, marker="o", ms=4, lw=1.4, capsize=3, label=label)
    if ticks is not None:
        ax.set_xticks(range(len(ticks)), ticks, rotation=30, fontsize=7)


def _save(fig, path: str | Path, *, dpi: int = 110) -> Path:
    """Write the figure as a PNG through :func:`causalnav.atomicio.atomic_write_bytes` (whole or not at all), and close it."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


METRIC_LABELS = {
    "episodes_to_band": "episodes to band\n(never = the budget)",
    "final_abs_error": r"final $|\hat V(s_0) - V^*(s_0)|$",
    "final_policy_value": "final greedy policy's\ntrue value at $s_0$",
    "reached_band": "share of trials\nending in the band",
}


def plot_sweep_metrics(path: str | Path, data: dict, *, axes: list[str], metrics: list[str], title: str) -> Path:
    """A grid of panels: each metric (rows) against each swept parameter (columns), one line per learner.

    Args:
        data: learner -> (axis, metric) -> the :class:`~causalnav.experiments.sweep.Interval` at each
            value of the axis (mean over trials and the other axes' values, with its 95 % interval).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(len(metrics), len(axes), figsize=(4.2 * len(axes) + 0.8, 2.6 * len(metrics) + 1.2), squeeze=False)
    n = len(data)
    for j, (method, panels) in enumerate(data.items()):
        label, colour = METHOD_STYLE.get(method, (method, None))
        for r, metric in enumerate(metrics):
            for c, axis in enumerate(axes):
                ivs = panels.get((axis, metric), [])
                if ivs:
                    _draw_intervals(grid[r][c], ivs, label=label, colour=colour, offset=0.012 * (j - (n - 1) / 2))
    for r, metric in enumerate(metrics):
        grid[r][0].set_ylabel(METRIC_LABELS.get(metric, metric), fontsize=8)
        for c, axis in enumerate(axes):
            grid[r][c].grid(alpha=0.3)
            if r == len(metrics) - 1:
                grid[r][c].set_xlabel(f"{axis} (other parameters pooled)", fontsize=8)
    handles, labels = grid[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=max(1, len(labels)), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    return _save(fig, path)


#: The line of an advantage panel that pools every other parameter; it is drawn with its 95 % interval.
POOLED = "all points"


def plot_sweep_advantage(path: str | Path, panels: dict, *, axes: list[str], metrics: list[str], base: str, causal: str,
                         title: str) -> Path:
    """The causal learner's paired per-trial advantage over its baseline against each swept parameter.

    Args:
        panels: (axis, metric) -> line label -> the intervals along the axis: :data:`POOLED`
            (every other parameter pooled, drawn with its interval) and, with two axes, one
            line per value of the other.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(len(metrics), len(axes), figsize=(4.2 * len(axes) + 0.8, 2.6 * len(metrics) + 1.4), squeeze=False)
    b_label, c_label = METHOD_STYLE.get(base, (base, None))[0], METHOD_STYLE.get(causal, (causal, None))[0]
    for r, metric in enumerate(metrics):
        for c, axis in enumerate(axes):
            ax = grid[r][c]
            lines = dict(panels.get((axis, metric), {}))
            pooled = lines.pop(POOLED, [])
            cmap = plt.get_cmap("viridis")
            for j, (label, ivs) in enumerate(lines.items()):
                # The other parameter's values, thin and without intervals: the pooled line carries the uncertainty.
                if ivs:
                    xs, ticks, log = _x_positions([iv.x for iv in ivs])
                    ax.plot(xs, [iv.mean for iv in ivs], color=cmap(j / max(1, len(lines) - 1) * 0.9), lw=0.9, alpha=0.7,
                            marker=".", label=label)
            if pooled:
                _draw_intervals(ax, pooled, label="all points (95 % interval)", colour="k")
            ax.axhline(0.0, color="grey", lw=0.8, ls="--")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, frameon=False)
            if r == len(metrics) - 1:
                ax.set_xlabel(axis, fontsize=8)
        grid[r][0].set_ylabel(f"advantage in\n{METRIC_LABELS.get(metric, metric)}", fontsize=8)
    fig.suptitle(f"{c_label} vs {b_label}: paired per-trial advantage (> 0: {c_label} better)\n{title}", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return _save(fig, path)


def plot_regret_anatomy(path: str | Path, panels: dict[str, dict[str, dict]], *, early: int, baselines: dict[str, float],
                        title: str = "") -> Path:
    """One panel per scenario: a stacked bar per learner of where its mean greedy-policy regret accrues.

    Args:
        panels: ``{scenario: {learner: regret_anatomy dict}}``.
        early: the number of first episodes in the ``early`` part (for the legend).
        baselines: ``{scenario: a reference regret}`` drawn as a dashed line at a fifth of it
            (the issue's CB-UCB-Q target, against UCB-Q's mean regret).

    The "search, later" part is the regret before the first optimal policy minus the part of
    it inside the first episodes (when the first optimal policy comes within them, the
    remainder of those episodes is relapse, and the bar says so by stacking it on top).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False)
    for ax, (scenario, rows) in zip(axes[0], panels.items()):
        names = list(rows)
        x = np.arange(len(names))
        first = np.array([rows[m]["early"] for m in names])
        search = np.array([max(rows[m]["before_first_optimal"] - rows[m]["early"], 0.0) for m in names])
        rest = np.array([rows[m]["total"] for m in names]) - first - search
        bottom = np.zeros(len(names))
        for h, label, colour in ((first, f"first {early} episodes", "tab:grey"), (search, "search, later", "tab:blue"),
                                 (rest, "relapses after the first optimal policy", "tab:orange")):
            ax.bar(x, h, bottom=bottom, color=colour, label=label, width=0.7)
            bottom = bottom + h
        if scenario in baselines:
            ax.axhline(baselines[scenario] / 5, color="k", ls="--", lw=1, label="1/5 of UCB-Q's regret")
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(scenario, fontsize=9)
        ax.set_ylabel("mean greedy-policy regret")
    axes[0][0].legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_ratio_against(path: str | Path, series: dict[str, list[tuple[float, float, float, float]]], *, target: float,
                       xlabel: str, ylabel: str, marks: dict[str, tuple[float, float]] | None = None,
                       mark_label: str = "") -> Path:
    """A ratio of regrets against a parameter, one line with its 95 % band per scenario, and the target as a dashed line.

    Args:
        series: ``{scenario: [(x, ratio, ci_lo, ci_hi), ...]}``, in increasing ``x``.
        target: the ratio the issue asks for (a horizontal dashed line).
        marks: ``{scenario: (x, ratio)}``, one extra point each (e.g. sharp bounds under a floor).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    for i, (name, pts) in enumerate(series.items()):
        x, y, lo, hi = (np.array(v, dtype=float) for v in zip(*sorted(pts)))
        colour = f"C{i}"
        ax.plot(x, y, "o-", color=colour, label=name)
        ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
        if marks and name in marks:
            ax.plot(*marks[name], "*", color=colour, ms=12)
    if marks and mark_label:  # one legend entry for the marks: the colour already says whose each is
        ax.plot([], [], "*", color="grey", ms=12, label=mark_label)
    ax.axhline(target, color="k", ls="--", lw=1, label=f"target {target:g}")
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


#: Colours of a ratio's reading: the causal learner lower, higher, the same (within rounding), or not resolved
#: (its interval contains 1); keyed by the reading's first word (causalnav.experiments.scoring.reading).
READING_COLOURS = {"lower": "tab:green", "higher": "tab:red", "the": "tab:grey", "not": "tab:grey"}
#: Marker of each hyperparameter setting in a ratio plot (filled: each tuned; open: the baseline's values).
SETTING_MARKERS = {"each tuned": ("o", True), "baseline's values": ("s", False)}


def plot_regret_ratios(path: str | Path, panels: dict[str, list[dict]], *, labels: dict[str, str],
                       targets: dict[str, float] | None = None, xlabel: str = "", title: str = "", x_max: float = 2.0,
                       columns: int = 2) -> Path:
    """One panel per scenario: every comparison's ratio with its paired 95 % interval, a row each (a forest plot).

    Args:
        panels: ``{scenario: rows}``, rows as :func:`causalnav.experiments.scoring.ratio_rows` gives them.
        labels: learner id -> the name drawn.
        targets: ``{legend text: ratio}`` drawn as vertical dashed lines beside the solid line at 1.
        x_max: the right edge of the axis; an interval or ratio past it ends in an arrow at the edge.
        columns: panels per row of the figure.

    A point is coloured by its reading (green: below 1 beyond the interval; red: above; grey:
    the same within rounding, not resolved, or no interval), filled for the learners' own tuned values and open for the
    causal learner with its baseline's; a row without a ratio (a baseline without regret) says so.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_rows = max((len(rows) for rows in panels.values()), default=1)
    ncols = max(1, min(columns, len(panels)))
    nrows = -(-len(panels) // ncols)
    legend_inches, title_inches = 0.75, 0.35 if title else 0.1
    height = (0.7 + 0.36 * n_rows) * nrows + legend_inches + title_inches
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(6.0 * ncols, 7.0), height), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    name = labels.get
    for ax, (scenario, rows) in zip(axes.flat, panels.items()):
        ticks = []
        for i, row in enumerate(rows):
            y = len(rows) - 1 - i
            best = row["kind"] == "best_causal_vs_best_blind"
            if best:  # the winners may differ between settings: each point names its own
                ticks.append("best causal /\nbest blind")
            else:
                ticks.append(f"{name(row['method'], row['method'])} / {name(row['baseline'], row['baseline'])}")
            for j, (setting, c) in enumerate(row["settings"].items()):
                dy = 0.17 * (1 - 2 * j) if len(row["settings"]) > 1 else 0.0
                if c is None:
                    continue
                if c["ratio"] is None:
                    ax.text(0.02 * x_max, y + dy, "no ratio: the baseline has no regret", fontsize=6, va="center", color="tab:grey")
                    continue
                colour = READING_COLOURS[c["reading"].split()[0]]
                marker, filled = SETTING_MARKERS.get(setting, ("o", True))
                r = c["ratio"]
                if c["ci95"] is not None:
                    lo, hi = c["ci95"]
                    ax.plot([min(lo, x_max), min(hi, x_max)], [y + dy] * 2, color=colour, lw=1.6)
                    if hi > x_max:
                        ax.plot(x_max, y + dy, ">", color=colour, ms=5)
                ax.plot(min(r, x_max), y + dy, marker, ms=5, color=colour, mfc=colour if filled else "white", mew=1.3)
                right = min(max(r, c["ci95"][1] if c["ci95"] else r), x_max)
                note = (f"{r:.2f} " if r > x_max else "") + (f"{name(c['method'], c['method'])} / {name(c['baseline'], c['baseline'])}"
                                                             if best else "")
                if note:
                    ax.text(right + 0.015 * x_max if right < 0.7 * x_max else right - 0.015 * x_max, y + dy, note, fontsize=5.5,
                            va="center", ha="left" if right < 0.7 * x_max else "right", color="k",
                            bbox={"fc": "white", "ec": "none", "pad": 0.4, "alpha": 0.85}, zorder=3)
        ax.axvline(1.0, color="k", lw=1)
        for k, (text, t) in enumerate((targets or {}).items()):
            ax.axvline(t, color="k", ls=("--", ":", "-.")[k % 3], lw=1, label=text)
        ax.set_yticks(range(len(rows) - 1, -1, -1), ticks, fontsize=7)
        ax.set_ylim(-0.6, max(len(rows), n_rows) - 0.4)
        ax.set_xlim(-0.03 * x_max, x_max)  # a ratio of 0 (no regret left) stays visible
        ax.set_xlabel(xlabel or "ratio of mean greedy-policy regret (95 % paired interval)", fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_title(scenario, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    legend = [plt.Line2D([], [], marker=m, ls="", color="k", mfc="k" if f else "white", label=s) for s, (m, f) in SETTING_MARKERS.items()]
    legend += [plt.Line2D([], [], marker="o", ls="", color=c, label=t) for t, c in
               (("below 1 beyond the interval", "tab:green"), ("above 1 beyond the interval", "tab:red"), ("not resolved", "tab:grey"))]
    handles, _ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles=legend + handles, fontsize=7, loc="lower center", ncol=4 if ncols > 1 else 3, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, legend_inches / height, 1, 1 - title_inches / height))
    return _save(fig, path)


def plot_comparisons(out: Path, key: str, S: dict[str, Any], curves: dict[str, dict[str, np.ndarray]], *,
                     figure_numbers: dict[tuple[str, str], int], title: str,
                     rerun: dict[str, dict[str, np.ndarray]] | None = None) -> None:
    """One figure per (baseline, causal learner) pair of the registry among the curves (``causalnav reproduce`` and ``causalnav run``).

    Args:
        S: the scenario's summary (``V_star``, ``band``, ``value_bounds``, naive values).
        curves: per method, ``values``, ``policy_values`` and ``returns`` of shape (trials, E).
        figure_numbers: (key, causal learner) -> the paper's figure number, for file names and titles.
        rerun: causal learners rerun with their baseline's values, drawn dashed in the regret panels.
    """
    for base, causal in comparisons(list(curves)):
        fig = figure_numbers.get((key, causal))
        name = f"fig{fig}-{key}-{base}-vs-{causal}.png" if fig else f"{key}-{base}-vs-{causal}.png"
        lines = {"V* (true model)": S["V_star"]}
        if base == NAIVE_LINES_BESIDE:
            lines = {"naive model value": S["naive_value"], "naive policy, true return": S["naive_policy_return"], **lines}
        plot_comparison(
            out / name,
            {m: curves[m] for m in (base, causal) if m in curves},
            v_star=S["V_star"],
            dashed={causal: (f"{METHOD_STYLE.get(causal, (causal,))[0]} with {METHOD_STYLE.get(base, (base,))[0]}'s values",
                             rerun[causal])} if rerun and causal in rerun else None,
            lines=lines,
            band=(S["V_star"] - S["band"], S["V_star"] + S["band"]),
            value_bounds=tuple(S["value_bounds"]),
            title=(f"Fig. {fig}: " if fig else "") + title,
        )


def plot_ratios(out: Path, key: str, S: dict[str, Any], *, title: str) -> Path | None:
    """``regret-ratios-<key>.png``: every comparison of the scenario's summary as a forest plot (``causalnav
    reproduce`` and ``causalnav run``); None when the scenario has no comparison (no causal learner beside its baseline)."""
    rows = ratio_rows(S)
    if not rows:
        return None
    return plot_regret_ratios(out / f"regret-ratios-{key}.png", {title: rows}, labels={m: s.label for m, s in LEARNERS.items()})


def plot_datasize(path: str | Path, rows: list[dict[str, Any]], exact: tuple[float, float], *, title: str,
                  reference: str = "exact") -> Path:
    """Three panels against n (log scale): the start state's interval width (median over repeats) beside the
    exact width; the interval's ends beside the exact ones; and the per-pair coverage (mean over repeats).

    ``causalnav datasize``'s ``datasize.png``.

    Args:
        rows: :func:`causalnav.experiments.datasize.measure`'s rows (``kind``, ``n``, ``width``, ``V_lo``, ``V_hi``,
            ``coverage``, ``delta``, ``floor_contradicted``).
        exact: the exact interval ``(V_lo, V_hi)`` at the start state, or another reference (``reference`` names it:
            the whole of a user's dataset, whose subsets the rows bound; those rows have no coverage, drawn as a note).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(14, 4.2))
    colours = {"plug-in": "tab:orange", "finite-sample": "tab:blue"}
    span = exact[1] - exact[0]
    for kind, c in colours.items():
        # Sizes at which a behaviour floor left some dataset without bounds use the others; none left: no point.
        rs = [r for r in rows if r["kind"] == kind and not r.get("floor_contradicted")]
        if not rs:
            continue
        ns = sorted({r["n"] for r in rs})
        med = lambda key: [float(np.median([r[key] for r in rs if r["n"] == n])) for n in ns]  # noqa: E731
        label = kind if kind == "plug-in" else f"finite-sample, delta = {rs[0]['delta']}"
        ax0.plot(ns, med("width"), "o-", color=c, label=label)
        ax1.plot(ns, med("V_hi"), "o-", color=c, label=f"{label}: V_hi")
        ax1.plot(ns, med("V_lo"), "s--", color=c, label=f"{label}: V_lo")
        ax2.plot(ns, [float(np.mean([r["coverage"] for r in rs if r["n"] == n])) for n in ns], "o-", color=c, label=label)
    ax0.axhline(span, color="k", ls="--", lw=1, label=f"{reference} width {span:.2f}")
    ax0.set(xscale="log", yscale="log", xlabel="records in the dataset", ylabel="V_hi(s0) - V_lo(s0)",
            title="width of the value interval at the start state")
    ax0.legend(fontsize=7)
    for v in exact:
        ax1.axhline(v, color="k", ls="--", lw=1)
    ax1.plot([], [], "k--", label=f"{reference} [{exact[0]:.2f}, {exact[1]:.2f}]")
    ax1.set(xscale="log", xlabel="records in the dataset", ylabel="V*(s0) bounds", title="its ends (y-axis clipped)",
            ylim=(exact[0] - 1.5 * span, exact[1] + 1.5 * span))
    ax1.legend(fontsize=6, loc="upper right")
    ax2.set(xscale="log", ylim=(-0.02, 1.02), xlabel="records in the dataset", ylabel="fraction of (s, a) covering the truth",
            title="coverage of the per-pair intervals")
    ax2.axhline(1.0, color="0.5", lw=0.8)
    if all(np.isnan(r["coverage"]) for r in rows):
        ax2.text(0.5, 0.5, "no ground truth for these records:\ncoverage is not known", ha="center", va="center", transform=ax2.transAxes)
    else:
        ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi=100)


def plot_floor_sensitivity(path: str | Path, points: Sequence[Any], *, marks: dict[str, float] | None = None) -> Path:
    """Top: interval width against f, one line per scenario. Bottom: each scenario's interval with ``V*``.

    Args:
        points: :class:`causalnav.experiments.floor_sensitivity.FloorPoint` rows, any number of scenarios.
        marks: label -> floor, drawn as dotted vertical lines with the width's change there.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(p.scenario for p in points))
    fig = plt.figure(figsize=(3.2 * max(len(names), 3), 7.5), constrained_layout=True)  # wide enough for the title
    grid = fig.add_gridspec(2, len(names), height_ratios=[1.2, 1.0])
    top = fig.add_subplot(grid[0, :])
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    marks = marks or {}
    admitted = [p.floor for p in points if p.feasible]
    f_right = min(0.25, 1.2 * max(admitted or [p.floor for p in points]) + 0.005)
    for i, name in enumerate(names):
        pts = [p for p in points if p.scenario == name and p.feasible]
        ax = fig.add_subplot(grid[1, i])
        ax.set_title(name, fontsize=9)
        if not pts:  # every floor asked for is above what the data admit
            ax.text(0.5, 0.5, "the data admit none\nof these floors", ha="center", va="center", transform=ax.transAxes, fontsize=8)
            ax.set_xlim(0, f_right)
            continue
        f = np.array([p.floor for p in pts])
        width = np.array([p.width for p in pts])
        data = "your records" if pts[0].data == "dataset" else f"{pts[0].data} data"
        label = f"{name} ({data}): {width[0]:.2f} at f = {f[0]:g}"
        for x in marks.values():
            at = np.flatnonzero(np.isclose(f, x))
            if at.size and f[0] == 0.0 and at[0] > 0:
                label += f", {width[at[0]] / width[0] - 1:+.0%} at {x:g}"
        top.plot(f, width, "-o", ms=2.5, color=colours[i % len(colours)], label=label)
        refused = [p.floor for p in points if p.scenario == name and not p.feasible]
        if refused:
            top.plot([f[-1]], [width[-1]], "x", ms=8, color=colours[i % len(colours)])
        ax.fill_between(f, [p.V_lo for p in pts], [p.V_hi for p in pts], color=colours[i % len(colours)], alpha=0.3, label="value interval")
        if len(pts) == 1:  # a band of one floor has no area: mark its ends
            ax.plot([f[0], f[0]], [pts[0].V_lo, pts[0].V_hi], "_-", ms=10, color=colours[i % len(colours)])
        v_star = [p.V_star for p in pts]
        if np.isfinite(v_star).any():  # a user's own records have no known truth
            ax.plot(f, v_star, "k--", lw=1, label="V*(s0)")
        ax.set_xlabel("behaviour floor f")
        ax.set_xlim(0, f_right)
        if i == 0:
            ax.set_ylabel("V*(s0) bounds")
            ax.legend(fontsize=7, loc="lower left")
    for label, x in marks.items():
        if x > f_right:  # off the axes: a label there would push the layout apart
            continue
        top.axvline(x, color="grey", ls=":", lw=1)
        top.text(x, top.get_ylim()[1], label, rotation=90, va="top", ha="right", fontsize=7, color="grey")
    top.set_xlabel("behaviour floor f (every pi(a | s, u) >= f)")
    top.set_ylabel("width of the value interval at s0")
    top.set_xlim(0, f_right)
    top.set_ylim(bottom=0)
    top.set_title("Width of the value interval at the start state against the assumed behaviour floor\n"
                  "(x: the largest floor the data admit; a floor above the demonstrator's true one voids the guarantee)", fontsize=10)
    if admitted:
        top.legend(fontsize=8, loc="lower left")
    return _save(fig, path, dpi=130)


def plot_start_intervals(path: str | Path, rows: list[dict[str, Any]], *, title: str) -> Path:
    """One panel per config: the start state's value interval under each setting of prior knowledge, ``V*(s0)`` a line.

    Args:
        rows: one per config, ``{"config": name, "v_star": float, "intervals": [(label, lo, hi), ...]}``,
            the intervals drawn top to bottom in the given order.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 1, figsize=(7.5, 1.2 + 1.15 * len(rows)), squeeze=False, sharex=True)
    for ax, row in zip(axes[:, 0], rows, strict=True):
        labels = [label for label, _, _ in row["intervals"]]
        for k, (_label, lo, hi) in enumerate(row["intervals"]):
            y = len(labels) - 1 - k
            ax.plot([lo, hi], [y, y], lw=5, solid_capstyle="butt", color="tab:blue", zorder=3)
            ax.plot([lo, hi], [y, y], "D", ms=4, color="tab:blue", zorder=4)  # a point interval stays visible
        ax.axvline(row["v_star"], color="tab:red", lw=0.8, ls="--", zorder=2)
        ax.set_yticks(range(len(labels)), labels[::-1], fontsize=7)
        ax.set_ylim(-0.7, len(labels) - 0.3)
        ax.set_title(f"{row['config']}  (red dashes: V*(s0) = {row['v_star']:.4f})", fontsize=8, loc="left")
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlabel("bounds on V*(s0)", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path)
