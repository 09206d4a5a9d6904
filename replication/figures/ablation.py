"""Figures of the ablation (ours): the exact greedy rate against the training budget."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pandas as pd

from replication.analysis.metrics import bootstrap_band

_COLORS = ("tab:red", "tab:orange", "tab:blue", "tab:purple", "tab:brown")
#: a budget's point is marked when its mean exact P(9b) is below this
LANDS = 0.99


def sample_efficiency(curve: pd.DataFrame, refs: dict, labels: dict | None = None):
    """Exact E[Eq. (8)] of the greedy policy vs training episodes (log axis), mean over seeds
    with a 95 % bootstrap band over seeds, one line per learner; horizontal references: the
    exact online optimum and straight line, and the clairvoyant bound (sampled). Points whose
    mean exact P(9b) is below :data:`LANDS` are marked (they violate (9b)).

    ``curve``: columns row, episodes, seed, exact_avg_secrecy_rate (and
    exact_landing_probability); ``refs``: straight_line,
    online_optimum, clairvoyant_optimum."""
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    flagged = False
    for color, (row, g) in zip(_COLORS, curve.groupby("row", sort=False)):
        m = g.pivot(index="seed", columns="episodes", values="exact_avg_secrecy_rate")
        mean, lo, hi = bootstrap_band(m.to_numpy())
        xs = m.columns.to_numpy()
        name = (labels or {}).get(row, row)
        ax.plot(xs, mean, marker="o", ms=3.5, color=color, lw=1.4,
                label=f"{name} ({len(m)} seed{'' if len(m) == 1 else 's'})")
        ax.fill_between(xs, lo, hi, color=color, alpha=0.2, lw=0)
        if "exact_landing_probability" in g:
            land = g.groupby("episodes")["exact_landing_probability"].mean().reindex(xs)
            bad = (land < LANDS).to_numpy()
            if bad.any():  # a rate earned without landing violates (9b): a cross in the
                # learner's colour, so that crosses on overlapping points stay attributable
                ax.plot(xs[bad], mean[bad], ls="none", marker="X", ms=9, color=color,
                        markeredgecolor="k", markeredgewidth=0.6, zorder=5)
                flagged = True
    styles = {"clairvoyant_optimum": ("clairvoyant bound (knows the eave path; sampled)", ":"),
              "online_optimum": ("online optimum of (9), exact", "--"),
              "straight_line": ("straight line, exact", "-.")}
    for key, (text, ls) in styles.items():
        ax.axhline(refs[key], color="k", ls=ls, lw=1.0, label=text)
    if flagged:
        ax.plot([], [], ls="none", marker="X", ms=9, color="w", markeredgecolor="k",
                markeredgewidth=0.6, label=f"cross (in the learner's colour): mean P(9b) < "
                f"{LANDS:g}, violates (9b)")
    ax.set_xscale("log")
    ax.set_xlabel("training episodes (each budget its own run; ξ per Eq. (19) over the budget)")
    ax.set_ylabel("exact E[Eq. (8)] of the greedy policy [bit/s/Hz]")
    ax.set_title("Sample efficiency; bands: 95 % bootstrap over seeds", fontsize=10)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
