"""The report section "What it takes for Q-learning to solve problem (9)": every sentence is
computed from the ablation tables of :mod:`replication.analysis.ablation` (no fixed verdicts).
It opens with the order-free attribution of the path P0 -> P5 (:func:`attribution_part`,
:mod:`replication.report.attribution`, rules D32-D33).

Thresholds, fixed before the ablation was run (recorded in ``paper/deviations.md``, D27):
``TARGET_GAP`` = 0.9 (the issue's target) with a landing probability of at least
``MIN_LANDING`` = 0.999 on every seed; a change "matters" when it moves the mean gap closed by
more than ``NEGLIGIBLE_GAP`` = 0.01 and, since D50, the 95 % Student-t interval of the per-seed
differences (row minus reference, over their shared seeds) excludes 0.
"""

from __future__ import annotations

import pandas as pd

from replication.analysis import metrics, runs
from replication.analysis.runs import Context
from replication.experiments.attribution import FACTORS
from replication.report.attribution import attribution_markdown
from replication.report.markdown import rel

TARGET_GAP = 0.9
MIN_LANDING = 0.999
NEGLIGIBLE_GAP = 0.01
PATH = ("P0", "P1", "P2", "P3", "P4", "P5")


def _ci(r, key="exact_avg_secrecy_rate", lo="ci_low", hi="ci_high", d=4) -> str:
    return f"{r[key]:.{d}f} [{r[lo]:.{d}f}, {r[hi]:.{d}f}]"


def _gap(r) -> str:
    return (f"{r['exact_gap_closed']:.1%} [{r['exact_gap_ci_low']:.1%}, "
            f"{r['exact_gap_ci_high']:.1%}]")


def solves(r) -> bool:
    """The target: mean gap closed ≥ 0.9 and every seed lands with probability ≥ 0.999."""
    return r["exact_gap_closed"] >= TARGET_GAP and r["min_exact_landing_probability"] >= MIN_LANDING


def paired_gap(per_seed: pd.DataFrame, refs: dict, row: str, ref_row: str,
               interval=metrics.paired_t_ci):
    """(mean, low, high, n) of exact gap closed of ``row`` minus ``ref_row`` per seed both hold
    (they share the seed's random streams), with ``interval`` over those seeds (default the 95 %
    Student-t interval of D42, D50); None without a shared seed."""
    span = refs["online_optimum"] - refs["straight_line"]
    rates = per_seed.pivot_table(index="seed", columns="row", values="exact_avg_secrecy_rate")
    if not {row, ref_row} <= set(rates.columns):
        return None
    d = ((rates[row] - rates[ref_row]) / span).dropna().to_numpy(float)
    if not len(d):
        return None
    return (*interval(d), len(d))


def matters(per_seed: pd.DataFrame, refs: dict, row: str, ref_row: str) -> bool:
    """A change off ``ref_row`` matters (D50): the paired mean difference of gap closed is larger
    than 0.01 in size and its interval excludes 0."""
    p = paired_gap(per_seed, refs, row, ref_row)
    if p is None:
        return False
    est, lo, hi, _ = p
    return abs(est) > NEGLIGIBLE_GAP and (lo > 0 or hi < 0)


def first_budget(curve: pd.DataFrame, row: str, refs: dict, target: float = TARGET_GAP):
    """The smallest budget at which ``row``'s mean gap closed reaches ``target`` (or None)."""
    span = refs["online_optimum"] - refs["straight_line"]
    g = curve[curve["row"] == row].groupby("episodes")["exact_avg_secrecy_rate"].mean()
    hit = g[(g - refs["straight_line"]) / span >= target]
    return int(hit.index.min()) if len(hit) else None


def table_markdown(table: pd.DataFrame) -> str:
    lines = ["| row | what changed | E[Eq. (8)], exact [95 % CI over seeds] | P(landed) mean "
             "(min over seeds) | gap closed [95 % CI] |", "|---|---|---|---|---|"]
    for _, r in table.iterrows():
        lines.append(f"| {r['row']} | {r['what']} | {_ci(r)} | "
                     f"{r['exact_landing_probability']:.3f} "
                     f"({r['min_exact_landing_probability']:.3f}) | {_gap(r)} |")
    return "\n".join(lines)


def _changes() -> str:
    """SOLVER's changes to the paper's learner, as the attribution's factors name them."""
    what = [f.what for f in FACTORS]
    return ", ".join(what[:-1]) + " and " + what[-1]


def summary_sentence(table: pd.DataFrame) -> str:
    """One sentence for the README: what the paper's formulation costs and what fixes it."""
    t = table.set_index("row")
    if not {"P0", "P5"} <= set(t.index):
        return ""
    p0, p5 = t.loc["P0"], t.loc["P5"]
    if p0.exact_gap_closed >= 0:
        paper = f"closes {p0.exact_gap_closed:.0%} of the gap between flying straight and"
    else:
        paper = (f"ends below flying straight, by {-p0.exact_gap_closed:.0%} of the gap between "
                 "flying straight and")
    lands = ("always lands" if p5.min_exact_landing_probability >= 1 - 1e-9 else
             f"lands with probability {p5.min_exact_landing_probability:.2f} or more on every seed")
    return (f"With the paper's formulation Q-learning {paper} the exact optimum of problem (9) "
            f"(landing with probability {p0.exact_landing_probability:.2f}); the same tabular "
            f"Q-learning with {_changes()} closes {p5.exact_gap_closed:.0%} of that gap and "
            f"{lands} "
            f"({int(p5.n_seeds)} seeds, {int(p5.episodes):,} episodes).")


def _intro(table: pd.DataFrame, refs: dict) -> str:
    n, ep = int(table["n_seeds"].max()), int(table["episodes"].max())
    return (
        f"Every row: {n} seeds × {ep:,} episodes of tabular Q-learning "
        "(`replication/experiments/ablation.toml`, kernel `replication/learning/kernel.py`), "
        "the final greedy policy scored **exactly** (E[Eq. (8)] and P(landed by slot N) by policy "
        "evaluation over the eavesdropper's walk; no sampling). Gap closed = (rate − straight "
        f"line) / (online optimum − straight line), with the exact straight line "
        f"{refs['straight_line']:.4f} and online optimum {refs['online_optimum']:.4f} bit/s/Hz. "
        "Intervals: 95 % bootstrap over seeds. Rules: a learner *solves* (9) when its mean gap "
        f"closed is ≥ {TARGET_GAP:.0%} and every seed lands with probability ≥ {MIN_LANDING}; a "
        f"change *matters* when it moves the mean gap by more than {NEGLIGIBLE_GAP:.0%} and its "
        "interval excludes the reference's mean.")


def _path_bullets(t: pd.DataFrame) -> list[str]:
    """P0 and P5, and the gain of each step along the path P0 -> P5."""
    out = []
    if {"P0", "P5"} <= set(t.index):
        p0, p5 = t.loc["P0"], t.loc["P5"]
        out.append(f"- **The paper's learner (P0)** reaches {_ci(p0)} bit/s/Hz, lands with "
                   f"probability {p0.exact_landing_probability:.3f} (lowest seed "
                   f"{p0.min_exact_landing_probability:.3f}) "
                   f"and closes {_gap(p0)} of the gap"
                   + (", i.e. it is below the straight line." if p0.exact_gap_closed < 0 else "."))
        verdict = "solves problem (9) by the rule above" if solves(p5) else \
            "does not meet the rule above"
        out.append(f"- **P5 (SOLVER)** reaches {_ci(p5)} bit/s/Hz, lands with probability "
                   f"{p5.exact_landing_probability:.3f} (lowest seed "
                   f"{p5.min_exact_landing_probability:.3f}) and closes "
                   f"{_gap(p5)}: it {verdict}.")
    path = [p for p in PATH if p in t.index]
    if len(path) > 1:
        steps = [(t.loc[b].exact_gap_closed - t.loc[a].exact_gap_closed, b)
                 for a, b in zip(path, path[1:])]
        seeds = int(t.loc[path, "n_seeds"].min())
        out.append("- **Along the path P0 → P5** (one order of the changes; the attribution "
                   "above credits each over every order), gap closed per step on the "
                   f"ablation's {seeds} seeds: " + "; ".join(
                       f"{b} {d:+.1%} ({t.loc[b].what.split(' + ', 1)[-1]})"
                       for d, b in steps) + ".")
    return out


def _single_change_bullets(t: pd.DataFrame, per_seed: pd.DataFrame, refs: dict) -> list[str]:
    """Single changes to the paper's learner (A rows) and to SOLVER (S rows)."""
    out = []
    single = [r for r in ("A1", "A2", "A3", "A4", "A5") if r in t.index]
    if single and "P0" in t.index:
        best = max(single, key=lambda r: t.loc[r].exact_gap_closed)
        # rows that print the same gap closed (0.1 %) tie with the best
        tied = [r for r in single if r != best and round(t.loc[r].exact_gap_closed, 3)
                == round(t.loc[best].exact_gap_closed, 3)]
        never = [r for r in single if t.loc[r].exact_landing_probability < 0.5]
        name = (f"the best, {best} ({t.loc[best].what}), closes" if not tied else
                " and ".join(f"{r} ({t.loc[r].what})" for r in [best, *tied])
                + " tie as the best at the printed precision; the first closes")
        out.append(f"- **Single changes to the paper's learner** (A1-A5): {name} "
                   f"{_gap(t.loc[best])}; "
                   + (f"{', '.join(f'{r} ({t.loc[r].what})' for r in never)} land with "
                      "probability below 0.5." if never else
                      "every one of them lands with probability ≥ 0.5."))
    around = [r for r in t.index if r.startswith("S")]
    if around and "P5" in t.index:
        ref = t.loc["P5"]
        hurt = [r for r in around if matters(per_seed, refs, r, "P5") and
                t.loc[r].exact_gap_closed < ref.exact_gap_closed]
        helped = [r for r in around if matters(per_seed, refs, r, "P5") and
                  t.loc[r].exact_gap_closed > ref.exact_gap_closed]
        none = [r for r in around if not matters(per_seed, refs, r, "P5")]
        if hurt:
            out.append("- **Single changes to SOLVER that matter** (worse): " + "; ".join(
                f"{r} {t.loc[r].what.removeprefix('SOLVER ')}: {t.loc[r].exact_gap_closed:.1%}"
                for r in sorted(hurt, key=lambda r: t.loc[r].exact_gap_closed)) + ".")
        if helped:
            out.append("- **Single changes to SOLVER that help**: " + "; ".join(
                f"{r} {t.loc[r].what.removeprefix('SOLVER ')}: {t.loc[r].exact_gap_closed:.1%}"
                for r in helped) + f" (against SOLVER's {ref.exact_gap_closed:.1%}: SOLVER is "
                + ("one configuration that solves (9)" if solves(ref) else "one configuration")
                + ", not the best one found).")
        if none:
            out.append(f"- **No measurable effect** (paired over the shared seeds, the mean "
                       f"difference from SOLVER's gap closed within {NEGLIGIBLE_GAP:.0%}, or its "
                       "interval contains 0; D50): " + ", ".join(
                           f"{r} ({t.loc[r].what.removeprefix('SOLVER ')})" for r in none) + ".")
    return out


def _curve_bullet(curve: pd.DataFrame, refs: dict) -> list[str]:
    """The sample-efficiency curve: best and final gap per row, first budget reaching 90 %."""
    if not len(curve):
        return []
    rows = list(dict.fromkeys(curve["row"]))
    budgets = sorted(curve["episodes"].unique())
    parts = []
    span = refs["online_optimum"] - refs["straight_line"]
    for r in rows:
        g = curve[curve["row"] == r].groupby("episodes")["exact_avg_secrecy_rate"].mean()
        gaps = (g - refs["straight_line"]) / span
        hit = first_budget(curve, r, refs)
        parts.append(f"{r} reaches {gaps.max():.1%} at best (at {int(gaps.idxmax()):,} "
                     f"episodes), {gaps.iloc[-1]:.1%} at {int(gaps.index[-1]):,}; "
                     + (f"{TARGET_GAP:.0%} first at {hit:,} episodes" if hit else
                        f"never {TARGET_GAP:.0%}"))
    seeds = int(curve.groupby(["row", "episodes"])["seed"].nunique().min())
    noun = "seed" if seeds == 1 else "seeds"
    return [f"- **Sample efficiency** ({seeds} {noun} per point, budgets "
            f"{int(budgets[0]):,} to {int(budgets[-1]):,}): " + "; ".join(parts) + "."]


def ablation_markdown(table: pd.DataFrame, curve: pd.DataFrame, refs: dict, figure: str,
                      lead: str = "", per_seed: pd.DataFrame | None = None) -> str:
    """The section from the ablation tables; ``figure`` is the sample-efficiency plot's link,
    ``lead`` the part that opens it (the attribution, :func:`attribution_part`), ``per_seed``
    each row's per-seed exact rates (for the paired "matters" rule, D50)."""
    per_seed = per_seed if per_seed is not None else pd.DataFrame(
        columns=["row", "seed", "exact_avg_secrecy_rate"])
    t = table.set_index("row", drop=False)
    out = ["## What it takes for Q-learning to solve problem (9)", ""]
    out += [lead] if lead else []
    out += [_intro(table, refs), ""]
    out += _path_bullets(t) + _single_change_bullets(t, per_seed, refs) + _curve_bullet(curve, refs)
    out += ["", table_markdown(table), "", f"![sample efficiency]({figure})", ""]
    return "\n".join(out)


def attribution_part(ctx: Context) -> str:
    """The attribution that opens the section (:mod:`replication.report.attribution`)."""
    return attribution_markdown(runs.attribution_tables(ctx),
                                rel(ctx.figures / "attribution.png", ctx.out))


def section(ctx: Context) -> str:
    ab = runs.ablation_tables(ctx)
    return ablation_markdown(ab["table"], ab["curve"], ab["references"],
                             rel(ctx.figures / "sample_efficiency.png", ctx.out),
                             lead=attribution_part(ctx), per_seed=ab["per_seed"])
