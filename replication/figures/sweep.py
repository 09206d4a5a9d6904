"""Figures of the scenario sweep (:mod:`replication.analysis.sweep`): the sweep table in, a Figure
out (``None`` when the table holds nothing to plot).

| function             | shows                                                                  |
|----------------------|------------------------------------------------------------------------|
| ``sweep_rate_vs_time`` | Eq. (8) average secrecy rate against the flight time T, one line per |
|                      | policy (as Zhang et al., TWC 2019, plot it), learners: mean and range  |
|                      | over seeds                                                             |
| ``sweep_gap_closed`` | fraction of the straight-line -> online-optimum gap closed, one panel  |
|                      | per factor, for the learners (mean and range over seeds)              |
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

NAMES = {"straight_line": "straight line", "fly_hover_fly": "fly-hover-fly",
         "open_loop_optimum": "open-loop optimum", "online_optimum": "online optimum",
         "clairvoyant_optimum": "clairvoyant bound", "paper_learner": "paper's learner",
         "paper_learner_rescaled": "paper's learner, reward rescaled (D46)", "solver": "SOLVER",
         "no_shield": "NO_SHIELD"}
#: a learner "lands" at a level when its mean P(9b) is at least this (D47)
LANDS = 0.99
MARKERS = {"straight_line": "s", "fly_hover_fly": "D", "open_loop_optimum": "^",
           "online_optimum": "o", "clairvoyant_optimum": "v"}


def _stats(rows: pd.DataFrame, value: str) -> pd.DataFrame:
    return rows.groupby("level")[value].agg(["mean", "min", "max"]).sort_index()


def sweep_rate_vs_time(table: pd.DataFrame, factor: str = "flight_time"):
    """Average secrecy rate [bit/s/Hz] vs the levels of ``factor`` (default: the flight time),
    one line per policy; a learner's markers are its mean over seeds, the band its range."""
    t = table[table["factor"] == factor]
    if t.empty:
        return None
    fig, ax = plt.subplots(figsize=(8.6, 4.4), layout="constrained")
    flagged = False
    for i, policy in enumerate(dict.fromkeys(t["policy"])):
        st = _stats(t[t["policy"] == policy], "avg_secrecy_rate")
        name = NAMES.get(policy, policy)
        marker = MARKERS.get(policy, "o")
        line, = ax.plot(st.index, st["mean"], marker=marker, ms=5, lw=1.5, label=name,
                        ls="--" if policy == "clairvoyant_optimum" else "-")
        if (st["max"] > st["min"]).any():
            ax.fill_between(st.index, st["min"], st["max"], color=line.get_color(), alpha=0.2,
                            lw=0)
        land = t[t["policy"] == policy].groupby("level")["landing_probability"].mean()
        bad = land[land < LANDS].index
        if len(bad):  # a rate earned without landing violates (9b)
            ax.plot(bad, st.loc[bad, "mean"], ls="none", marker="x", ms=9, color="k", zorder=5)
            flagged = True
    if flagged:
        ax.plot([], [], ls="none", marker="x", ms=9, color="k",
                label=f"lands with probability < {LANDS:g} (violates (9b))")
    ax.set_xlabel(t["factor_label"].iloc[0])
    ax.set_ylabel("average secrecy rate, Eq. (8) [bit/s/Hz]")
    ax.set_title("Exact E[Eq. (8)] (clairvoyant: sampled mean); learners: mean over seeds, "
                 "band the range (min-max) over seeds", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def sweep_gap_closed(table: pd.DataFrame,
                     policies=("paper_learner", "paper_learner_rescaled", "solver", "no_shield")):
    """Gap closed = (rate − straight line) / (online optimum − straight line) per factor level,
    one panel per factor; 0 is the straight line, 1 the online optimum. A learner's markers
    are its mean over seeds, the bars its range; the base scenario's level is marked."""
    factors = list(dict.fromkeys(table["factor"]))
    if not factors:
        return None
    cols = min(3, len(factors))
    rows = int(np.ceil(len(factors) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False,
                             layout="constrained", sharey=True)
    flagged = False
    for ax, factor in zip(axes.flat, factors):
        t = table[table["factor"] == factor]
        for policy in policies:
            rows_p = t[t["policy"] == policy]
            if rows_p.empty:
                continue
            st = _stats(rows_p, "gap_closed")
            ax.errorbar(st.index, st["mean"], yerr=[st["mean"] - st["min"],
                                                     st["max"] - st["mean"]],
                        marker="o", ms=5, capsize=3, lw=1.5, label=NAMES.get(policy, policy))
            land = rows_p.groupby("level")["landing_probability"].mean()
            bad = land[land < LANDS].index
            if len(bad):  # its gap is earned without landing: violates (9b)
                ax.plot(bad, st.loc[bad, "mean"], ls="none", marker="x", ms=9, color="k",
                        zorder=5)
                flagged = True
        ax.axhline(0, color="0.4", lw=0.8)
        ax.axhline(1, color="0.4", lw=0.8, ls="--")
        for x in t.loc[t["base"], "level"].unique():
            ax.axvline(x, color="0.7", lw=0.8, ls=":")
        ax.set_xlabel(t["factor_label"].iloc[0])
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("gap closed (0: straight line, 1: online opt.)", fontsize=8)
    for ax in list(axes.flat)[len(factors):]:
        ax.set_visible(False)
    if flagged:
        axes.flat[0].plot([], [], ls="none", marker="x", ms=9, color="k",
                          label=f"P(9b) < {LANDS:g}: violates (9b)")
    axes.flat[0].legend(fontsize=8)
    n_seeds = int(table.groupby(["factor", "level", "policy"])["seed"].nunique().max())
    fig.suptitle(f"Gap closed per factor: markers the mean over {n_seeds} seeds (exact scores), "
                 "bars the range over seeds; dotted: the Sec. IV level", fontsize=10)
    return fig
