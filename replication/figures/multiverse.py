"""Specification curve of one claim (D39): its statistic under every declared reading, sorted,
each marker coloured by that reading's verdict, the statistic's verdict bands shaded and the
primary reading ringed."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from replication.figures.common import save

COLOURS = {"reproduced": "tab:green", "partly": "tab:orange", "not reproduced": "tab:red",
           "unresolved": "tab:grey"}


def _colour(verdict: str) -> str:
    return COLOURS["unresolved" if verdict.startswith("unresolved") else verdict]


def spec_curve(rows: pd.DataFrame, bands: list[tuple[float, float, str]], title: str,
               ylabel: str, out_dir: str | Path, name: str,
               dims: list[str] | None = None) -> list[Path]:
    """rows: one per reading with statistic, verdict, primary (as
    :mod:`replication.report.readings`); bands: (low, high, verdict) of the statistic; dims:
    the reading dimensions, whose values label the readings when there are at most 30."""
    r = rows.assign(plotted=rows["statistic"].fillna(0.0)).sort_values(
        "plotted", kind="stable").reset_index(drop=True)
    x = np.arange(len(r))
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    y = r["plotted"].to_numpy(float)
    edges = [e for b in bands for e in b[:2] if np.isfinite(e)]
    lo, hi = min(y.min(), *edges), max(y.max(), *edges)
    pad = 0.05 * ((hi - lo) or abs(hi) or 1.0)
    lo, hi = lo - pad, hi + pad
    for b_lo, b_hi, verdict in bands:
        top, bottom = min(b_hi, hi), max(b_lo, lo)
        if top > bottom:
            ax.axhspan(bottom, top, color=_colour(verdict), alpha=0.12, lw=0)
    # readings at another calibration point (D39, D48) are squares, the reported runs circles
    cal = (~r["calibration"].astype(str).str.startswith("reported") if "calibration" in r
           else pd.Series(False, index=r.index))
    size = 14 if len(r) > 40 else 30
    for verdict, sub in r.groupby("verdict"):
        on = cal[sub.index]
        ax.scatter(sub.index[~on], sub["plotted"][~on], s=size, color=_colour(verdict),
                   label=f"{verdict} ({len(sub)})", zorder=3)
        ax.scatter(sub.index[on], sub["plotted"][on], s=size, color=_colour(verdict),
                   marker="s", zorder=3)
    if cal.any():
        ax.scatter([], [], s=size, marker="s", color="grey",
                   label=f"another calibration point ({int(cal.sum())})")
    prim = r[r["primary"]]
    ax.scatter(prim.index, prim["plotted"], s=160, facecolors="none", edgecolors="black",
               linewidths=1.5, zorder=4, label="primary reading")
    if r["statistic"].isna().any():
        ax.text(0.01, 0.02, "statistic undefined (no interval) plotted at 0",
                transform=ax.transAxes, fontsize=7)
    ax.set_xlim(-1, len(r))
    ax.set_ylim(lo, hi)
    ax.set_xticks(x if len(r) <= 30 else [])
    if dims and len(r) <= 30:
        ax.set_xticklabels([" / ".join(f"{v:g}" if isinstance(v, float) else str(v)
                                       for v in row) for row in r[dims].itertuples(index=False)],
                           rotation=60, ha="right", fontsize=6)
    ax.set_xlabel(f"reading (sorted by the statistic), {len(r)} readings"
                  + (f": {' / '.join(dims)}" if dims and len(r) <= 30 else ""), fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", frameon=False)
    paths = save(fig, out_dir, name)
    plt.close(fig)
    return paths
