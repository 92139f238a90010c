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
    title: str = "",
) -> Path:
    """Two panels against episodes: the learner's ``V_hat(s0)`` and its greedy policy's true value.

    Each method is drawn as the mean over trials with the 10-90 % range of the trials
    shaded; ``lines`` are horizontal references (naive value, naive policy return, V*).

    Args:
        path: output PNG.
        curves: method -> ``{"values": (trials, E), "policy_values": (trials, E)}``.
        lines: label -> value at the start state.
        band: ``(V* - band, V* + band)``, drawn lightly in the top panel.
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_v, ax_p) = plt.subplots(2, 1, figsize=(8, 7.5), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    refs = list(lines.values())
    lo_ref, hi_ref = min(refs), max(refs)
    for method, c in curves.items():
        label, colour = METHOD_STYLE.get(method, (method, None))
        for ax, arr in ((ax_v, c["values"]), (ax_p, c["policy_values"])):
            episodes = np.arange(1, arr.shape[1] + 1)
            p10, p90 = np.quantile(arr, [0.1, 0.9], axis=0)
            ax.plot(episodes, arr.mean(0), color=colour, lw=1.6, label=f"{label}, mean")
            ax.fill_between(episodes, p10, p90, color=colour, alpha=0.18, lw=0, label=f"{label}, 10-90 % of trials")
    for ax in (ax_v, ax_p):
        for label, value in lines.items():
            colour, ls = LINE_STYLE.get(label, ("grey", ":"))
            ax.axhline(value, color=colour, ls=ls, lw=1.3, label=f"{label} = {value:.3f}")
        ax.grid(alpha=0.3)
    if band is not None:
        ax_v.axhspan(*band, color="tab:green", alpha=0.08, lw=0, label="band around V*")
    # Optimistic learners start near r_max / (1 - gamma); clip the view so the reference lines stay readable.
    span = max(hi_ref - lo_ref, 1.0)
    ax_v.set_ylim(lo_ref - 1.0 * span, hi_ref + 1.5 * span)
    all_pol = np.concatenate([c["policy_values"].ravel() for c in curves.values()])
    ax_p.set_ylim(min(lo_ref - 0.5, float(np.quantile(all_pol, 0.02)) - 0.3), hi_ref + 0.5)
    ax_v.set_ylabel(r"value estimate $\hat V(s_0)$")
    ax_p.set_ylabel("true value of greedy policy at $s_0$")
    ax_p.set_xlabel("episode")
    ax_v.set_title(title, fontsize=10)
    ax_v.legend(fontsize=7.5, loc="upper right", ncol=2)
    ax_p.legend(fontsize=7.5, loc="lower right", ncol=2)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)  # appear whole or not at all, like every other result file
    return path
