"""The closing part of the section "What it takes for Q-learning to solve problem (9)" (its
last subsection, placed after it in :data:`replication.report.build.SECTIONS`): the
learner that must learn (9b) itself (ablation rows N0-N7, the comparison's ``q_no_shield``)
against SOLVER with its (9b) shield (row P5, ``q_solver``). Every sentence is computed from the
ablation tables and the comparison table of the same run.

Rules (written in ``paper/deviations.md``, D29-D31, before the runs): the learner meets the
issue's target when its mean gap closed is ≥ ``TARGET_GAP`` = 0.9 and every seed lands with
probability ≥ ``TARGET_LANDING`` = 0.99 (the stretch: :func:`ablation.solves`, ≥ 0.999); the
difference to SOLVER is paired over the seeds both rows share (95 % bootstrap over seeds of the
per-seed differences); one of its own choices matters by :func:`ablation.matters` against N0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from replication.analysis import runs
from replication.analysis.metrics import bootstrap_ci
from replication.analysis.runs import Context
from replication.report.sections import ablation

TARGET_GAP = ablation.TARGET_GAP
TARGET_LANDING = 0.99
REFERENCE = "N0"
#: the rows around the learner's own choices, by choice
CHOICES = {"slack resolution K": ("N1", "N2", "N0", "N3"), "deadline penalty": ("N0", "N4", "N5"),
           "γ": ("N6", "N0", "N7")}


def _gap(r) -> str:
    return (f"{r['exact_gap_closed']:.1%} [{r['exact_gap_ci_low']:.1%}, "
            f"{r['exact_gap_ci_high']:.1%}]")


def meets_target(r) -> bool:
    """Mean gap closed ≥ 0.9 and every seed lands with probability ≥ 0.99."""
    return (r["exact_gap_closed"] >= TARGET_GAP
            and r["min_exact_landing_probability"] >= TARGET_LANDING)


def paired_gap_difference(per_seed: pd.DataFrame, refs: dict, a: str, b: str):
    """(mean, low, high, n) of gap closed of row ``a`` minus row ``b`` over the seeds both hold,
    95 % bootstrap over seeds (D31); None without a shared seed."""
    return ablation.paired_gap(per_seed, refs, a, b, interval=bootstrap_ci)


def _slot(comparison: pd.DataFrame | None, policy: str):
    if comparison is None:
        return None
    c = comparison.set_index("policy")
    if policy not in c.index or np.isnan(c.loc[policy, "mean_landing_slot"]):
        return None
    return c.loc[policy]


def _headline(t: pd.DataFrame, per_seed: pd.DataFrame, refs: dict) -> str:
    n0 = t.loc[REFERENCE]
    verdict = ("meets the target (gap ≥ 90 %, P(9b) ≥ 0.99 on every seed)"
               + (" and the stretch P(9b) ≥ 0.999" if ablation.solves(n0) else "")
               if meets_target(n0) else "does NOT meet the target (gap ≥ 90 %, P(9b) ≥ 0.99 on "
               "every seed): the issue is blocked on it")
    out = (f"- **A learner that must learn (9b) itself (N0, `q_no_shield`)**: no mask, no "
           "shield, nothing overriding its greedy action; its state adds the slack (moves left "
           "minus grid steps to the landing point, bucketed, D29) and its reward is R_sec with −100 "
           "and the end of the episode when the landing point goes out of reach. Over "
           f"{int(n0.n_seeds)} seeds × {int(n0.episodes):,} episodes it closes {_gap(n0)} "
           f"of the gap (95 % bootstrap over seeds) and lands with probability "
           f"{n0.exact_landing_probability:.4f} (lowest seed "
           f"{n0.min_exact_landing_probability:.4f}): it {verdict}.")
    if "P5" in t.index:
        p5 = t.loc["P5"]
        out += (f" SOLVER with its shield (P5) closes {_gap(p5)} (lowest seed P(9b) "
                f"{p5.min_exact_landing_probability:.4f})")
        diff = paired_gap_difference(per_seed, refs, REFERENCE, "P5")
        if diff is not None:
            est, lo, hi, k = diff
            out += (f"; N0 − P5, paired over {k} shared seeds: {est:+.1%} [{lo:+.1%}, {hi:+.1%}] "
                    "(95 % bootstrap over seeds)")
        out += "."
    return out


def _landing_sentence(comparison: pd.DataFrame | None) -> list[str]:
    ns, sv = _slot(comparison, "q_no_shield"), _slot(comparison, "q_solver")
    if ns is None:
        return []
    text = (f"- **When it lands** (the comparison, {int(ns.n_seeds)} seeds × {int(ns.n_paths):,} "
            f"common eave paths): `q_no_shield` lands at slot {ns.mean_landing_slot:.1f} on "
            f"average (landing rate {ns.landing_rate:.4f})")
    if sv is not None:
        text += (f", `q_solver` at slot {sv.mean_landing_slot:.1f} (the shield walks it home; "
                 f"landing rate {sv.landing_rate:.4f})")
    return [text + "."]


def _choice_sentence(t: pd.DataFrame, per_seed: pd.DataFrame, refs: dict) -> list[str]:
    if REFERENCE not in t.index:
        return []
    parts = []

    def label(r: str) -> str:
        return "the reference" if r == REFERENCE else t.loc[r].what.removeprefix("NO_SHIELD with ")

    for choice, rows in CHOICES.items():
        have = [r for r in rows if r in t.index]
        if len(have) < 2:
            continue
        parts.append(f"{choice}: " + ", ".join(
            f"{r} ({label(r)}) "
            f"{t.loc[r].exact_gap_closed:.1%}, "
            f"P(9b) ≥ {t.loc[r].min_exact_landing_probability:.3f}"
            + (" — matters" if r != REFERENCE and ablation.matters(per_seed, refs, r, REFERENCE)
               else "")
            for r in have))
    if not parts:
        return []
    return ["- **Its own choices** (gap closed, lowest seed's P(9b); \"matters\" by the rule "
            "above against N0): " + "; ".join(parts) + "."]


def closing_markdown(table: pd.DataFrame, per_seed: pd.DataFrame, refs: dict,
                     comparison: pd.DataFrame | None = None) -> str:
    """The subsection (its heading only, without row N0)."""
    t = table.set_index("row", drop=False)
    head = ["### Learning (9b) without a shield", ""]
    if REFERENCE not in t.index:
        return "\n".join(head + ["The ablation of this run has no row N0."]) + "\n"
    lines = [_headline(t, per_seed, refs)] + _landing_sentence(comparison) + _choice_sentence(t, per_seed, refs)
    return "\n".join(head + lines) + "\n"


def section(ctx: Context) -> str:
    ab = runs.ablation_tables(ctx)
    return closing_markdown(ab["table"], ab["per_seed"], ab["references"],
                            runs.comparison_table(ctx))
