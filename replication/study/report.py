"""The replication report: claim verdicts computed from data, rendered as Markdown.

Every number in ``paper/REPLICATION.md`` comes from a function here applied to loaded data
(:mod:`replication.results`); nothing is typed by hand. Verdict rules (D22) are fixed in code:

* **C1** (Fig. 2) per greedy path the three tests of :func:`metrics.path_behaviour`; the claim
  is *reproduced* when the mean fraction of paths passing all three is ≥ 0.5, *partly* when at
  least one path passes or when two of the three tests pass on a majority of paths, else *not
  reproduced*.
* **C2** (Fig. 3) for each α the reward curve has converged (:func:`metrics.converged`) and the
  landing rate over the last 10,000 episodes is ≥ 0.9: *reproduced* when all three α pass,
  *partly* when some do.
* **C3** (Fig. 3) late reward = mean episodic reward over the last 20,000 episodes, per seed;
  *reproduced* when the 95 % CI of both differences (α = 0.01 minus 0.1, minus 0.3) lies above
  0, *partly* when one does and the other's CI contains 0, *not reproduced* otherwise.
* **C4** (Fig. 4) as C2's convergence test on the secrecy curve and as C3 on late secrecy;
  *reproduced* when both hold, *partly* when one does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import calibration, metrics, runs
from .. import experiments
from ..config import LearningConfig, RewardConfig, RunConfig
from ..model import optimum
from ..model.mdp import build_tables
from ..storage.atomic import atomic_open
from .runs import ROOT, Context
from .stored_comparison import DESCRIPTIONS

LATE_BLOCKS = 20  # last 20,000 episodes
LAND_BLOCKS = 10


@dataclass
class Claim:
    id: str
    figure: str
    statement: str
    verdict: str
    evidence: str
    reason: str = ""


def _fmt_ci(est, lo, hi, digits=3):
    return f"{est:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def claim_c1(behaviour: pd.DataFrame) -> Claim:
    """behaviour: one row per (seed, path) with the path_behaviour columns + landed."""
    per_seed = behaviour.groupby("seed")[["all", "approach", "linger", "late_landing",
                                          "landed"]].mean()
    parts = {c: metrics.bootstrap_ci(per_seed[c].to_numpy()) for c in per_seed.columns}
    frac = parts["all"][0]
    majority = sum(parts[c][0] >= 0.5 for c in ("approach", "linger", "late_landing"))
    if frac >= 0.5:
        verdict = "reproduced"
    elif behaviour["all"].any() or majority >= 2:
        verdict = "partly"
    else:
        verdict = "not reproduced"
    slots = behaviour.loc[behaviour["landed"], "landing_slot"]
    ev = (f"{len(per_seed)} seeds x {behaviour.groupby('seed').size().iloc[0]} eave paths; "
          f"fraction of greedy flights showing all three: {_fmt_ci(*parts['all'], 2)}; "
          f"approach GU ≤ 10 m: {_fmt_ci(*parts['approach'], 2)}; linger ≥ 50 slots within "
          f"15 m: {_fmt_ci(*parts['linger'], 2)}; land at t ≥ 150: "
          f"{_fmt_ci(*parts['late_landing'], 2)}; landed at all: {_fmt_ci(*parts['landed'], 2)}"
          + (f"; mean landing slot {slots.mean():.1f}" if len(slots) else ""))
    return Claim("C1", "Fig. 2", "the agent flies toward the GU, stays in its vicinity where "
                 "secrecy is better, and reaches the landing point by the end of the flight",
                 verdict, ev)


def _late(curves: pd.DataFrame, value: str, blocks: int) -> pd.DataFrame:
    """Per (alpha, seed): mean of ``value`` over the last ``blocks`` blocks."""
    last = curves.sort_values("episode").groupby(["alpha", "seed"]).tail(blocks)
    return last.groupby(["alpha", "seed"], as_index=False)[value].mean()


def claim_c2(curves: pd.DataFrame) -> Claim:
    alphas = sorted(curves["alpha"].unique())
    rows, ok = [], 0
    land = _late(curves, "landing_rate", LAND_BLOCKS)
    for a in alphas:
        mean_curve = curves[curves["alpha"] == a].groupby("episode")["episode_return"].mean().to_numpy()
        conv = metrics.converged(mean_curve)
        lr = metrics.bootstrap_ci(land.loc[land["alpha"] == a, "landing_rate"].to_numpy())
        good = conv and lr[0] >= 0.9
        ok += good
        rows.append(f"α={a:g}: converged={'yes' if conv else 'no'}, landing rate (last 10k) "
                    f"{_fmt_ci(*lr, 3)}")
    verdict = "reproduced" if ok == len(alphas) else ("partly" if ok else "not reproduced")
    return Claim("C2", "Fig. 3", "for all three α training converges and the agent earns high "
                 "episodic reward by reaching s_L", verdict, "; ".join(rows))


def _compare_alpha(late: pd.DataFrame, value: str, best=0.01):
    out = {}
    a = late.loc[np.isclose(late["alpha"], best), value].to_numpy()
    for other in sorted(late["alpha"].unique()):
        if np.isclose(other, best):
            continue
        b = late.loc[np.isclose(late["alpha"], other), value].to_numpy()
        out[other] = metrics.bootstrap_diff_ci(a, b)
    return out


def _diff_verdict(diffs) -> str:
    pos = sum(lo > 0 for _, lo, _ in diffs.values())
    neg = sum(hi < 0 for _, _, hi in diffs.values())
    if pos == len(diffs):
        return "reproduced"
    if neg:
        return "not reproduced"
    return "partly" if pos else "not reproduced"


def claim_c3(curves: pd.DataFrame) -> Claim:
    late = _late(curves, "episode_return", LATE_BLOCKS)
    diffs = _compare_alpha(late, "episode_return")
    means = late.groupby("alpha")["episode_return"].mean()
    ev = ("late reward (last 20k episodes, mean over seeds): "
          + ", ".join(f"α={a:g}: {m:.1f}" for a, m in means.items())
          + "; α=0.01 minus " + ", ".join(f"α={o:g}: {_fmt_ci(*d, 1)}" for o, d in diffs.items()))
    return Claim("C3", "Fig. 3", "α = 0.01 earns higher episodic reward late in training than "
                 "α = 0.1 and 0.3", _diff_verdict(diffs), ev)


def claim_c4(curves: pd.DataFrame) -> Claim:
    alphas = sorted(curves["alpha"].unique())
    conv = {a: metrics.converged(curves[curves["alpha"] == a].groupby("episode")
                                  ["avg_secrecy_rate"].mean().to_numpy()) for a in alphas}
    late = _late(curves, "avg_secrecy_rate", LATE_BLOCKS)
    diffs = _compare_alpha(late, "avg_secrecy_rate")
    highest = _diff_verdict(diffs) == "reproduced"
    stable = all(conv.values())
    verdict = "reproduced" if (stable and highest) else ("partly" if (stable or highest)
                                                          else "not reproduced")
    means = late.groupby("alpha")["avg_secrecy_rate"].mean()
    ev = ("stabilised: " + ", ".join(f"α={a:g}: {'yes' if c else 'no'}" for a, c in conv.items())
          + "; late secrecy rate [bit/s/Hz]: "
          + ", ".join(f"α={a:g}: {m:.4f}" for a, m in means.items())
          + "; α=0.01 minus " + ", ".join(f"α={o:g}: {_fmt_ci(*d, 4)}" for o, d in diffs.items()))
    return Claim("C4", "Fig. 4", "the average secrecy rate stabilises by the end of training, "
                 "and α = 0.01 reaches the highest", verdict, ev)


def claims_table(claims: list[Claim]) -> str:
    lines = ["| claim | figure | the paper says | verdict | our evidence (95 % bootstrap CI over "
             "seeds) |", "|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.id} | {c.figure} | {c.statement} | **{c.verdict}** | {c.evidence}"
                     + (f" — {c.reason}" if c.reason else "") + " |")
    return "\n".join(lines)


def dataframe_markdown(df: pd.DataFrame, floatfmt: str = ".4f") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if isinstance(v, (float, np.floating)):
                cells.append("" if not np.isfinite(v) else format(v, floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------- the whole report

def secrecy_geometry(cfg=None) -> dict:
    """Where hovering pays: expected R_sec (Eq. (7)) under the eave's stationary distribution
    directly above the GU, and at the best grid point; and the largest R_sec anywhere."""
    cfg = cfg or RunConfig()
    t = build_tables(cfg)
    exp = optimum.expected_secrecy(t)
    gu = t.uav.index(0.0, 0.0)
    best = optimum.hover_point(t)  # the fly-hover-fly point (ties broken as documented there)
    bx, by = t.uav.xy(best)
    return {"above_gu": float(exp[gu]), "best": float(exp[best]), "best_xy": (float(bx), float(by)),
            "max_rsec": float(t.secrecy.max()), "max_rd": float(t.r_d.max()),
            "r_f": cfg.reward.r_f}


def greedy_final(ctx) -> pd.DataFrame:
    """Greedy-policy landing rate and secrecy at the last evaluation, mean over seeds, per α."""
    g = runs.greedy_curves(ctx)
    last = g[g["episode"] == g["episode"].max()]
    return last.groupby("alpha")[["landing_rate", "avg_secrecy_rate"]].mean()


def compute_claims(ctx) -> list[Claim]:
    """C1-C4 with verdicts, and reasons/notes built from the same data."""
    curves = runs.learning_curves(ctx)
    beh = runs.fig2_behaviour(ctx)
    claims = [claim_c1(beh), claim_c2(curves), claim_c3(curves), claim_c4(curves)]
    geo = secrecy_geometry()
    gf = greedy_final(ctx)
    greedy_land = ", ".join(f"α={a:g}: {r.landing_rate:.0%}" for a, r in gf.iterrows())
    late_land = _late(curves, "landing_rate", LAND_BLOCKS).groupby("alpha")["landing_rate"].mean()
    land_txt = ", ".join(f"α={a:g}: {v:.0%}" for a, v in late_land.items())
    scale = (f"R_sec never exceeds {geo['max_rsec']:.2f} bit/s/Hz per slot, against up to "
             f"{geo['max_rd']:.0f} per slot from ζ/d_u and r_f = {geo['r_f']:g} once")
    c1, c2, c3, c4 = claims
    if c1.verdict != "reproduced":
        landed = beh["landed"]
        c1.reason = (
            f"{beh['all'].mean():.0%} of the greedy flights show all three parts and "
            f"{landed.mean():.0%} land at all (mean landing slot "
            f"{beh.loc[landed, 'landing_slot'].mean():.0f}). The paper's state has no time index "
            "(D10), so a greedy policy cannot hover for a while and then leave on time; and the "
            "GU's vicinity is where the eavesdropper roams, so secrecy there is poor: under the "
            f"eave's stationary distribution E[R_sec] is {geo['above_gu']:.3f} bit/s/Hz above "
            f"the GU against {geo['best']:.3f} at ({geo['best_xy'][0]:g}, "
            f"{geo['best_xy'][1]:g}) m (secrecy_maps figure). The calibration heatmap shows the "
            "behaviour only in a narrow band between flying straight and never landing")
    if c2.verdict != "reproduced":
        late_ret = _late(curves, "episode_return", LATE_BLOCKS)["episode_return"].mean()
        c2.reason = (f"training episodes land on {land_txt} over the last 10,000 episodes, and "
                     f"the final greedy policies on {greedy_land} of the evaluation paths; the "
                     f"late episodic reward (mean {late_ret:.0f}) is high mainly through ζ/d_u "
                     f"while hovering near the GU, not through r_f ({scale})")
    if c3.verdict != "reproduced":
        c3.reason = ("at least one of the two differences has a 95 % interval that includes or "
                     "lies below 0 (see the evidence column)")
    c4_note = (f"the final greedy policies land on {greedy_land} of the evaluation paths; a "
               "secrecy rate earned without landing violates (9b)")
    if c4.verdict != "reproduced":
        c4.reason = f"{scale}, so it is not what the learner optimises; {c4_note}"
    else:
        c4.reason = f"note: {c4_note}"
    return claims


def _git_commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def build_markdown(ctx, base: Path | None = None) -> str:
    """The full report as Markdown; links are relative to ``base`` (default: ``ctx.out``, where
    REPLICATION.md lives)."""
    base = base or ctx.out
    claims = compute_claims(ctx)
    rows = runs.calibration_table(ctx)
    agg = calibration.aggregate(rows)
    best, why = calibration.select(agg)
    defaults = (RewardConfig().zeta, RewardConfig().eta, LearningConfig().q0)
    chosen = (float(best.zeta), float(best.eta), float(best.q0))
    scale = "QUICK (small-scale) run — numbers are NOT paper scale" if ctx.quick else \
        "paper scale (180,000 / 200,000 episodes, 10 seeds per setting)"
    out = [
        "# Replication report",
        "",
        f"Generated by `{ctx.make_target}` from the datasets under `{_rel(ctx.data)}` "
        f"(code commit {_git_commit()}; {scale}). Every number below is computed from data by "
        "`replication/report.py`; nothing is typed by hand.",
        "",
        "## What reproduced and what did not",
        "",
    ]
    for c in claims:
        why = "" if not c.reason else (f" {c.reason[0].upper()}{c.reason[1:]}." if
                                        c.reason.startswith("note") else f" Why not: {c.reason}.")
        out.append(f"- **{c.id} ({c.figure}) — {c.verdict}.** The paper: {c.statement}." + why)
    gap = _comparison_summary(ctx)
    if gap:
        out += ["", gap]
    out += ["", "## Claims, with evidence", "", claims_table(claims), ""]
    comp = _comparison_section(ctx, base)
    if comp:
        out += comp
    out += [
        "## Calibration of the values the paper does not report (D3-D5)", "",
        f"{len(agg)} settings of (ζ, η, q0), each trained at full length for "
        f"{int(agg['n_seeds'].iloc[0])} seeds (`replication/experiments/calibration.toml`). "
        "Rule (`replication/calibration.py`): maximise the fraction of greedy flights showing "
        "the Fig. 2 behaviour; if none does, maximise the greedy secrecy rate among settings "
        "that land on ≥ 95 % of paths.", "",
        f"Result: {why}", "",
        ("The package defaults (ζ, η, q0) = "
         f"({defaults[0]:g}, {defaults[1]:g}, {defaults[2]:g}) "
         + ("match the sweep's choice." if defaults == chosen else
            f"**differ from this sweep's choice ({chosen[0]:g}, {chosen[1]:g}, {chosen[2]:g})**"
            " — expected for a QUICK run, whose sweep is a tiny subset.")), "",
        f"![calibration heatmap]({_rel(ctx.figures / 'calibration.png', base)})", "",
        "## Figures", "",
    ]
    for name, cap in [("fig2", "Fig. 2: greedy trajectory (canonical seed, first evaluation path)"),
                      ("fig2_paths", "Fig. 2 on six eave paths"),
                      ("fig3", "Fig. 3: mean episodic reward per 1000 episodes"),
                      ("fig4", "Fig. 4: average secrecy rate per 1000 episodes and greedy"),
                      ("optimal_vs_learned", "optimal vs learned trajectories on one eave path"),
                      ("secrecy_maps", "where hovering pays: R_sec over the plane")]:
        out.append(f"- [{cap}]({_rel(ctx.figures / (name + '.png'), base)})")
    out += ["", "Executed notebooks: " + ", ".join(
        f"[{n}]({_rel(ctx.out / 'report' / (n + '.html'), base)})" for n in ("fig2_trajectory", "fig3_episode_rewards",
                                             "fig4_secrecy_rate", "calibration", "comparison",
                                             "report")), "",
            "## Rerun recordings", "",
            "Every run has a `.rrd` next to its `.mcap`; open one with `rerun <file>.rrd` (or "
            "`replication view <file>.mcap --episode N` for any single episode). Canonical "
            "(fully logged) runs:", ""]
    for name in ("fig2", "fig3_fig4"):
        for spec in experiments.load(name, quick=ctx.quick).runs:
            if spec.canonical:
                p = runs.run_path(ctx.data, spec.config)
                out.append(f"- `{_rel(p.with_suffix('.rrd'))}`")
    out += ["", "## Deviations register", "",
            "Reproduced from `paper/deviations.md`:", "",
            (ROOT / "paper" / "deviations.md").read_text().split("\n", 2)[2].strip(), ""]
    return "\n".join(out) + "\n"


def _rel(p, base=None) -> str:
    """``p`` relative to ``base`` (default: the checkout)."""
    return os.path.relpath(Path(p).resolve(), Path(base or ROOT).resolve())


def _comparison_summary(ctx) -> str:
    try:
        table = runs.comparison_table(ctx)
    except (runs.MissingDataError, AttributeError):
        return ""
    return comparison_sentence(table)


def comparison_sentence(table: pd.DataFrame) -> str:
    t = table.set_index("policy")
    if "online_optimum" not in t.index or "straight_line" not in t.index:
        return ""
    learners = [p for p in t.index if p.startswith("q_")]
    if not learners:
        return ""
    opt = t.loc["online_optimum", "avg_secrecy_rate"]
    paper = [p for p in learners if p.startswith("q_paper")]
    best_paper = max(paper, key=lambda p: t.loc[p, "avg_secrecy_rate"]) if paper else None
    parts = [f"{p}: {t.loc[p, 'avg_secrecy_rate']:.4f} ({100 * t.loc[p, 'gap_closed']:.0f} % of "
             f"the gap, lands on {t.loc[p, 'landing_rate']:.0%} of paths)" for p in learners]
    head = (f"- **Distance from the optimum.** The exact online optimum of problem (9) reaches "
            f"{opt:.4f} bit/s/Hz (lands on every path) and the clairvoyant bound "
            f"{t.loc['clairvoyant_optimum', 'avg_secrecy_rate']:.4f}; flying straight gives "
            f"{t.loc['straight_line', 'avg_secrecy_rate']:.4f}.")
    if best_paper:
        b = t.loc[best_paper]
        straight = t.loc["straight_line", "avg_secrecy_rate"]
        head += (f" The paper's learner reaches at best {b.avg_secrecy_rate:.4f} ({best_paper}, "
                 f"landing on {b.landing_rate:.0%} of paths), {b.avg_secrecy_rate / opt:.0%} of "
                 "the online optimum and " + ("below" if b.avg_secrecy_rate < straight else
                                              "above") + " flying straight.")
    return head + " A rate earned by a policy that does not land violates (9b). Learners: " + \
        "; ".join(parts) + "."


def _comparison_section(ctx, base) -> list[str]:
    try:
        table = runs.comparison_table(ctx)
    except (runs.MissingDataError, AttributeError):
        return []
    return ["## Distance from the exact optimum of problem (9)", "",
            "All policies on the same eave paths (common random numbers), scored by Eq. (8) "
            "over all N slots; 95 % bootstrap CIs over paths (and seeds for learners). "
            "gap_closed = (policy − straight line) / (online optimum − straight line).", "",
            dataframe_markdown(_described(table)), "",
            f"![comparison]({_rel(ctx.figures / 'comparison.png', base)})", ""]


def _described(table: pd.DataFrame) -> pd.DataFrame:
    t = table.copy()
    t.insert(1, "what", [DESCRIPTIONS.get(p, "") for p in t["policy"]])
    return t


def write_report(data: Path, out: Path, quick: bool) -> Path:
    """Write ``<out>/REPLICATION.md`` for the data in ``data``."""
    md = build_markdown(Context(Path(data), Path(out), quick))
    path = Path(out) / "REPLICATION.md"
    with atomic_open(path, "w") as f:
        f.write(md)
    return path
