"""The replication report: claim verdicts computed from data, rendered as Markdown.

Every number in ``paper/REPLICATION.md`` comes from a function here applied to loaded data
(:mod:`replication.results`); nothing is typed by hand. Verdict rules (D22) are fixed in code:

* **C1** (Fig. 2) per greedy path the three tests of :func:`analysis.path_behaviour`; the claim
  is *reproduced* when the mean fraction of paths passing all three is ≥ 0.5, *partly* when at
  least one path passes or when two of the three tests pass on a majority of paths, else *not
  reproduced*.
* **C2** (Fig. 3) for each α the reward curve has converged (:func:`analysis.converged`) and the
  landing rate over the last 10,000 episodes is ≥ 0.9: *reproduced* when all three α pass,
  *partly* when some do.
* **C3** (Fig. 3) late reward = mean episodic reward over the last 20,000 episodes, per seed;
  *reproduced* when the 95 % CI of both differences (α = 0.01 minus 0.1, minus 0.3) lies above
  0, *partly* when one does and the other's CI contains 0, *not reproduced* otherwise.
* **C4** (Fig. 4) as C2's convergence test on the secrecy curve and as C3 on late secrecy;
  *reproduced* when both hold, *partly* when one does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import analysis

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
    parts = {c: analysis.bootstrap_ci(per_seed[c].to_numpy()) for c in per_seed.columns}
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
        mean_curve = curves[curves["alpha"] == a].groupby("episode")["return"].mean().to_numpy()
        conv = analysis.converged(mean_curve)
        lr = analysis.bootstrap_ci(land.loc[land["alpha"] == a, "landing_rate"].to_numpy())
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
        out[other] = analysis.bootstrap_diff_ci(a, b)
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
    late = _late(curves, "return", LATE_BLOCKS)
    diffs = _compare_alpha(late, "return")
    means = late.groupby("alpha")["return"].mean()
    ev = ("late reward (last 20k episodes, mean over seeds): "
          + ", ".join(f"α={a:g}: {m:.1f}" for a, m in means.items())
          + "; α=0.01 minus " + ", ".join(f"α={o:g}: {_fmt_ci(*d, 1)}" for o, d in diffs.items()))
    return Claim("C3", "Fig. 3", "α = 0.01 earns higher episodic reward late in training than "
                 "α = 0.1 and 0.3", _diff_verdict(diffs), ev)


def claim_c4(curves: pd.DataFrame) -> Claim:
    alphas = sorted(curves["alpha"].unique())
    conv = {a: analysis.converged(curves[curves["alpha"] == a].groupby("episode")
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
