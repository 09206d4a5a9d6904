"""The paper's figures (and the calibration heatmap), one function each. Each takes data
(arrays / DataFrames) and returns a Figure; none trains or reads files.

| function                 | paper figure |
|--------------------------|--------------|
| ``fig2_trajectory``      | Fig. 2: greedy trajectory coloured by slot, eave path in an inset |
| ``fig2_paths``           | Fig. 2 on several eave paths (one path is an anecdote) |
| ``fig3_episode_rewards`` | Fig. 3: mean episodic reward per 1000 episodes vs episodes, per α |
| ``fig4_secrecy_rate``    | Fig. 4: average secrecy rate per 1000 episodes, and of the greedy policy |
| ``calibration_heatmap``  | (ours) the ζ, η, q0 sweep of D3-D5 |
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from replication.analysis.metrics import bootstrap_band, path_behaviour
from replication.figures.common import colored_path, draw_plane

ALPHA_COLORS = {0.01: "tab:green", 0.1: "tab:orange", 0.3: "tab:blue"}


def _eave_inset(ax, eave_x, eave_y, scenario, n: int):
    """The eave's walk in a small axes of its own area: no jitter; each visited point is a dot
    whose area grows with the number of slots spent there, the path coloured by slot."""
    e = (scenario.eave_points - 1) * scenario.eave_spacing_m / 2
    ins = ax.inset_axes([0.66, 0.125, 0.31, 0.29])
    norm = plt.Normalize(1, n)
    ex, ey = np.asarray(eave_x, float), np.asarray(eave_y, float)
    colored_path(ins, ex, ey, cmap="plasma", lw=1.0, norm=norm, dots=False)
    pts, counts = np.unique(np.column_stack([ex, ey]), axis=0, return_counts=True)
    ins.scatter(pts[:, 0], pts[:, 1], s=4 + 60 * counts / counts.max(), facecolors="none",
                edgecolors="0.3", lw=0.6, zorder=4)
    ins.plot(0, 0, marker="^", color="k", ms=5, zorder=5)
    pad = scenario.eave_spacing_m / 2
    ins.set_xlim(-e - pad, e + pad)
    ins.set_ylim(-e - pad, e + pad)
    ins.set_xticks([-e, 0, e])
    ins.set_yticks([-e, 0, e])
    ins.tick_params(labelsize=5, pad=1, length=2)
    ins.set_xlabel("x [m]", fontsize=5, labelpad=0)
    ins.set_ylabel("y [m]", fontsize=5, labelpad=0)
    ins.set_title("eave walk (colour: slot; circle area: slots spent)", fontsize=5, pad=2)
    ins.set_aspect("equal")
    cax = ax.inset_axes([0.66, 0.03, 0.31, 0.015])
    cb = plt.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="plasma"), cax=cax,
                      orientation="horizontal")
    cb.ax.tick_params(labelsize=4.5, pad=1, length=1.5)
    return ins


def fig2_trajectory(uav_x, uav_y, eave_x, eave_y, scenario, *, title: str | None = None,
                    landing_slot: int | None = None, ax=None):
    """Fig. 2: one greedy flight (uav_x/uav_y (N,) metres) coloured by slot over the whole
    episode, with the eave's walk (eave_x/eave_y (N,)) in an inset on its own area.

    ``landing_slot`` (1-based, 0 = never) goes into the title; the slots after landing, spent
    hovering at the landing point (D9), are marked on the plane and on the colour bar.
    """
    own = ax is None
    fig, ax = (plt.subplots(figsize=(6.6, 5.8)) if own else (ax.figure, ax))
    draw_plane(ax, scenario)
    n = len(uav_x)
    norm = plt.Normalize(1, n)
    sc = colored_path(ax, uav_x, uav_y, norm=norm)
    land = None if landing_slot is None else int(landing_slot)
    if land and land < n:
        ax.annotate(f"slots {land}-{n}: hovering\nat the landing point (D9)",
                    xy=scenario.landing_m, xytext=(scenario.landing_m[0] - 2,
                                                   scenario.landing_m[1] + 11),
                    fontsize=6.5, ha="center", arrowprops=dict(arrowstyle="-", lw=0.6))
    if own:
        cb = fig.colorbar(sc, ax=ax, label="time slot t", shrink=0.85)
        if land:
            cb.ax.axhline(land, color="tab:red", lw=1.5)
            cb.ax.text(1.9, land, f"lands t={land}", transform=cb.ax.get_yaxis_transform(),
                       fontsize=6, color="tab:red", va="center")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    _eave_inset(ax, eave_x, eave_y, scenario, n)
    head = title or "Greedy UAV trajectory"
    if land is not None:
        head += f"\nlands at slot {land} of {n}" if land else f"\ndoes not land by slot {n} (violates (9b))"
    ax.set_title(head, fontsize=9)
    return fig


def fig2_paths(uav_x, uav_y, eave_x, eave_y, scenario, *, k: int = 6, landed=None,
               landing_slot=None, suptitle: str | None = None):
    """The greedy flight on the first ``k`` eave paths (arrays (P, N)), small multiples."""
    k = min(k, len(uav_x))
    cols = 3
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols + 1.0, 4.3 * rows), squeeze=False,
                             layout="constrained")
    for i, ax in enumerate(axes.flat):
        if i >= k:
            ax.set_visible(False)
            continue
        slot = None
        if landed is not None:
            slot = int(landing_slot[i]) if landed[i] else 0
        fig2_trajectory(uav_x[i], uav_y[i], eave_x[i], eave_y[i], scenario, title=f"path {i}",
                        landing_slot=slot, ax=ax)
    fig.colorbar(plt.cm.ScalarMappable(norm=plt.Normalize(1, len(uav_x[0])), cmap="viridis"),
                 ax=axes.ravel().tolist(), label="time slot t (UAV)", shrink=0.6)
    if suptitle:
        fig.suptitle(suptitle)
    return fig


BAND_NOTE = "shaded band: 95 % bootstrap interval of the mean over seeds"


def _band_plot(ax, curves: pd.DataFrame, value: str, x: str = "episode"):
    """Mean over seeds with a 95 % bootstrap band, one line per α. ``curves`` has columns
    alpha, seed, ``x`` and ``value``."""
    for alpha, g in curves.groupby("alpha"):
        m = g.pivot(index="seed", columns=x, values=value)
        mean, lo, hi = bootstrap_band(m.to_numpy())
        xs = m.columns.to_numpy()
        c = ALPHA_COLORS.get(round(float(alpha), 6))
        ax.plot(xs, mean, color=c, lw=1.3, label=f"α = {alpha:g} ({len(m)} seeds)")
        ax.fill_between(xs, lo, hi, color=c, alpha=0.25, lw=0)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, title=BAND_NOTE, title_fontsize=7)


def fig3_episode_rewards(curves: pd.DataFrame):
    """Fig. 3: mean episodic reward per 1000-episode block vs training episodes, per α, with a
    95 % bootstrap band over seeds. ``curves``: columns alpha, seed, episode (block end),
    episode_return."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    _band_plot(ax, curves, "episode_return")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("mean episodic reward (per 1000 episodes)")
    ax.set_title("Fig. 3: episodic reward vs training episodes", fontsize=10)
    return fig


REFERENCE_STYLES = {"online_optimum": ("online optimum of (9), exact", "--"),
                    "open_loop_optimum": ("open-loop optimum, exact", ":"),
                    "straight_line": ("straight line, exact", "-.")}


def fig4_secrecy_rate(curves: pd.DataFrame, greedy: pd.DataFrame | None = None,
                      references: dict[str, float] | None = None):
    """Fig. 4: average secrecy rate (Eq. (8)) per 1000-episode block during training, and, if
    given, of the greedy policy at each evaluation point (``greedy``: alpha, seed, episode,
    avg_secrecy_rate, landing_rate averaged over the evaluation paths) with its landing rate —
    a rate earned without landing violates (9b). ``references`` (straight_line,
    open_loop_optimum, online_optimum: exact rates) are drawn as horizontal lines on the rate
    panels."""
    n = 1 if greedy is None else 3
    fig, axes = plt.subplots(1, n, figsize=(6.5 * n, 5.4), squeeze=False)
    ax = axes[0, 0]
    _band_plot(ax, curves, "avg_secrecy_rate")
    _reference_lines([ax], references)
    ax.set_xlabel("training episodes")
    ax.set_ylabel("average secrecy rate [bit/s/Hz]")
    ax.set_title("Fig. 4: average secrecy rate of the training episodes (ξ-greedy), per 1000 "
                 "episodes", fontsize=10)
    if greedy is not None:
        ax = axes[0, 1]
        _band_plot(ax, greedy, "avg_secrecy_rate")
        _reference_lines([ax], references)
        ax.set_xlabel("training episodes")
        ax.set_ylabel("average secrecy rate [bit/s/Hz]")
        ax.set_title("greedy policy on the fixed evaluation paths", fontsize=10)
        ax = axes[0, 2]
        _band_plot(ax, greedy, "landing_rate")
        ax.set_xlabel("training episodes")
        ax.set_ylabel("landing rate by slot N, (9b)")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title("greedy policy: fraction of paths that land", fontsize=10)
    fig.tight_layout()
    return fig


#: references are taken into the axis from the lowest up while each lies at most this many
#: spans (of what is already on the axis) above it; the rest are named, not drawn, so that the
#: differences between the curves stay visible
FAR_ABOVE = 1.5


def _reference_lines(axes, references: dict[str, float] | None) -> None:
    """Exact references as horizontal lines on each axis (drawn after its curves), and the
    legend redrawn with them."""
    if not references:
        return
    keys = sorted((k for k in REFERENCE_STYLES if k in references), key=lambda k: references[k])
    for ax in axes:
        lo, hi = ax.get_ylim()
        drawn = set()
        for k in keys:
            if references[k] <= hi + FAR_ABOVE * (hi - lo):
                drawn.add(k)
                hi = max(hi, references[k])
            else:
                break
        for key, (text, ls) in REFERENCE_STYLES.items():
            if key not in references:
                continue
            v = references[key]
            if key in drawn:
                ax.axhline(v, color="k", ls=ls, lw=1.0, label=f"{text} ({v:.4f})")
            else:
                ax.plot([], [], color="k", ls=ls, lw=1.0,
                        label=f"{text} ({v:.4f}, above the axis)")
        ax.legend(fontsize=7, title=BAND_NOTE, title_fontsize=7, loc="upper center",
                  bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)


def fig2_title(r: dict, path: int = 0) -> str:
    """Fig. 2's title for the flight on eave path ``path`` of :func:`replication.analysis.runs.
    final_rollouts` ``r``: episodes, α, γ, seed, and whether the flight shows the C1 behaviour
    (approach, linger, late landing: D21, :func:`replication.analysis.metrics.path_behaviour`)."""
    cfg = r["config"]
    beh = path_behaviour(r["uav_x"][path:path + 1], r["uav_y"][path:path + 1],
                         r["landed"][path:path + 1], r["landing_slot"][path:path + 1],
                         cfg.scenario.n_slots).iloc[0]
    missing = [k for k in ("approach", "linger", "late_landing") if not beh[k]]
    shows = ("shows the C1 behaviour (D21)" if beh["all"] else
             "does not show the C1 behaviour (D21; fails: " + ", ".join(missing) + ")")
    return (f"Greedy trajectory after {r['train_episode']:,} episodes, α = "
            f"{cfg.learning.alpha:g}, γ = {cfg.learning.gamma:g} (seed {r['seed']}, path {path})"
            f"\n{shows}")


def calibration_heatmap(agg: pd.DataFrame, chosen: dict | None = None,
                        metrics=("behaviour", "greedy_landing_rate", "greedy_landing_slot",
                                 "greedy_avg_secrecy_rate")):
    """Heatmaps of the calibration sweep (D3-D5): one row per q0, one column per metric, axes
    ζ (x) and η (y), one colour scale per metric shared by all q0 rows; cells that never land
    (no landing slot) are hatched grey; the chosen setting is outlined in red."""
    from matplotlib.patches import Patch

    labels = {"behaviour": "Fig. 2 behaviour (fraction of paths)",
              "greedy_landing_rate": "greedy landing rate",
              "greedy_landing_slot": "mean landing slot",
              "greedy_avg_secrecy_rate": "greedy avg secrecy [bit/s/Hz]"}
    q0s = sorted(agg["q0"].unique())
    fig, axes = plt.subplots(len(q0s), len(metrics), figsize=(4.3 * len(metrics), 3.6 * len(q0s)),
                             squeeze=False, layout="constrained")
    cmap = plt.get_cmap("viridis")
    for j, m in enumerate(metrics):
        vals = agg[m].to_numpy(float)
        norm = plt.Normalize(np.nanmin(vals), np.nanmax(vals)) if np.isfinite(vals).any() \
            else plt.Normalize(0, 1)
        for i, q0 in enumerate(q0s):
            ax = axes[i, j]
            piv = agg[agg["q0"] == q0].pivot(index="eta", columns="zeta", values=m).sort_index()
            z = piv.to_numpy(float)
            ax.set_facecolor("0.85")
            im = ax.imshow(np.ma.masked_invalid(z), origin="lower", aspect="auto", cmap=cmap,
                           norm=norm)
            for (r, c), v in np.ndenumerate(z):
                if np.isfinite(v):
                    rgb = cmap(norm(v))[:3]
                    light = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2] > 0.5
                    txt = (f"{v:.3f}" if m == "greedy_avg_secrecy_rate" else f"{v:.2f}" if abs(v) < 10
                           else f"{v:.0f}")
                    ax.text(c, r, txt, ha="center",
                            va="center", fontsize=6.5, color="k" if light else "w")
                else:
                    ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False,
                                               hatch="xx", ec="0.55", lw=0))
            if chosen is not None and chosen["q0"] == q0:
                c = list(piv.columns).index(chosen["zeta"])
                r = list(piv.index).index(chosen["eta"])
                ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, ec="red", lw=2))
            ax.set_xticks(range(piv.shape[1]), [f"{v:g}" for v in piv.columns], fontsize=7,
                          rotation=45)
            ax.set_yticks(range(piv.shape[0]), [f"{v:g}" for v in piv.index], fontsize=7)
            ax.set_xlabel("ζ")
            ax.set_ylabel("η")
            ax.set_title(f"{labels.get(m, m)}\nq0 = {q0:g}", fontsize=8)
        fig.colorbar(im, ax=axes[:, j].tolist(), shrink=0.7, location="bottom")
    keys = [Patch(facecolor="0.85", hatch="xx", edgecolor="0.55", label="never lands (no slot)"),
            Patch(facecolor="none", edgecolor="red", lw=2, label="chosen setting")]
    fig.legend(handles=keys, loc="outside upper center", ncol=2, fontsize=8)
    return fig
