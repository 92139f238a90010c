"""Learning-curve figures (the paper's Figs. 4-7) as PNG files; matplotlib is imported here only."""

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
