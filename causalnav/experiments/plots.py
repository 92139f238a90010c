"""Figures as PNG files: learning curves (the paper's Figs. 4-7) and sweep plots; matplotlib is imported here only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Colours as in the paper: the baseline blue, the causal variant magenta; reference lines black, red, green.
METHOD_STYLE = {
    "q": ("Q-learning", "tab:blue"),
    "cbc_q": ("CBC-Q (Alg. 2)", "m"),
    "ucb_q": ("UCB-Q", "tab:blue"),
    "cb_ucb_q": ("CB-UCB-Q (Alg. 3)", "m"),
}
LINE_STYLE = {
    "naive model value": ("k", "--"),
    "naive policy, true return": ("tab:red", "-"),
    "V* (true model)": ("tab:green", "--"),
}


def plot_comparison(
    path: str | Path,
    curves: dict[str, dict[str, np.ndarray]],
    *,
    lines: dict[str, float],
    band: tuple[float, float] | None = None,
    value_bounds: tuple[float, float] | None = None,
    title: str = "",
) -> Path:
    """Two panels against episodes (log scale): the learner's ``V_hat(s0)`` and its greedy policy's true value.

    Each method is drawn as the mean over trials with the 10-90 % range of the trials
    shaded; ``lines`` are horizontal references (naive value, naive policy return, V*).

    Args:
        path: output PNG.
        curves: method -> ``{"values": (trials, E), "policy_values": (trials, E)}``.
        lines: label -> value at the start state.
        band: ``(V* - band, V* + band)``, drawn lightly in the top panel.
        value_bounds: the causal bounds ``[V_lo(s0), V_hi(s0)]``, drawn as dotted lines in the top panel.
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_v, ax_p) = plt.subplots(2, 1, figsize=(8.5, 8), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    refs = list(lines.values()) + (list(value_bounds) if value_bounds else [])
    means = []
    for method, c in curves.items():
        label, colour = METHOD_STYLE.get(method, (method, None))
        for ax, arr, tag in ((ax_v, c["values"], ""), (ax_p, c["policy_values"], "_")):
            episodes = np.arange(1, arr.shape[1] + 1)
            p10, p90 = np.quantile(arr, [0.1, 0.9], axis=0)
            ax.plot(episodes, arr.mean(0), color=colour, lw=1.6, label=f"{tag}{label}: mean over trials")
            ax.fill_between(episodes, p10, p90, color=colour, alpha=0.18, lw=0, label=f"{tag}{label}: 10-90 % of trials")
        means.append(c["values"].mean(0))
    for ax, tag in ((ax_v, ""), (ax_p, "_")):
        for label, value in lines.items():
            colour, ls = LINE_STYLE.get(label, ("grey", ":"))
            ax.axhline(value, color=colour, ls=ls, lw=1.3, label=f"{tag}{label} = {value:.3f}")
        ax.grid(alpha=0.3, which="both")
        ax.set_xscale("log")
    if band is not None:
        ax_v.axhspan(*band, color="tab:green", alpha=0.10, lw=0, label=f"band V* +/- {(band[1] - band[0]) / 2:g}")
    if value_bounds is not None:
        for v in value_bounds:
            ax_v.axhline(v, color="grey", ls=":", lw=1.2)
        ax_v.plot([], [], color="grey", ls=":", label=f"causal bounds on V*(s0): [{value_bounds[0]:.2f}, {value_bounds[1]:.2f}]")
    # Optimistic learners start near r_max / (1 - gamma): show where the means spend most
    # of the run, not their first episodes, so the reference lines stay readable.
    m = np.concatenate(means)
    lo = min(min(refs), float(np.quantile(m, 0.02))) - 0.3
    hi = max(max(refs), float(np.quantile(m, 0.9))) + 0.3
    ax_v.set_ylim(lo, hi)
    all_pol = np.concatenate([c["policy_values"].ravel() for c in curves.values()])
    ax_p.set_ylim(min(min(lines.values()) - 0.5, float(np.quantile(all_pol, 0.02)) - 0.3), max(lines.values()) + 0.5)
    ax_v.set_ylabel(r"value estimate $\hat V(s_0)$")
    ax_p.set_ylabel("true value of the greedy policy at $s_0$")
    ax_p.set_xlabel("episode (log scale)")
    ax_v.set_title(title, fontsize=10)
    handles, labels = ax_v.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)  # appear whole or not at all, like every other result file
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


def _save(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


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
