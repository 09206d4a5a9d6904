"""The claims C1-C7: what the paper says, the primary verdict, its verdicts over the declared
readings (D39) with the specification curve, the rule branch that decided it, the evidence and
the separate (9b) finding (the rules live in :mod:`replication.report.claims` and
:mod:`replication.report.claims_text`)."""

from __future__ import annotations

from replication.analysis.runs import Context
from replication.report import inputs, readings
from replication.report.markdown import rel

#: the specification-curve figure of claim ``id`` (written by the pipeline's figure step)
FIGURE = "multiverse_{id}"


def figure_link(ctx: Context, claim_id: str) -> str:
    name = FIGURE.format(id=claim_id)
    return f"[specification curve]({rel(ctx.figures / (name + '.png'), ctx.out)})"


def readings_text(ctx: Context, c) -> str:
    """The claim's summary line (D39 words), robustness and its figure."""
    return (f"{c.spread.line()}; {c.spread.robustness()} "
            f"({figure_link(ctx, c.id)}: {readings.STATISTIC[c.id]})")


def calibration_scope() -> str:
    """Which claims have readings at other calibration points (D39, D48), from their dimensions."""
    with_cal = [c for c, dims in readings.DIMENSIONS.items() if "calibration" in dims]
    without = [c for c in readings.DIMENSIONS if c not in with_cal]
    return (f"Readings at other calibration points exist for {', '.join(with_cal)} only: the "
            "calibration runs hold one α and store no learning curve or Q-table, so "
            f"{', '.join(without)} are robust or not over their thresholds, windows and "
            "scoring choices only, never across calibration points.")


def section(ctx: Context) -> str:
    lines = ["## Claims, with evidence", "",
             "Every claim of the paper (its figures: C1-C4; its abstract, motivation and "
             "conclusion: C5-C7, D40), decided by the primary reading (the D21/D22 rule) and "
             "under every reading declared in D39; the (9b) finding is kept apart from the "
             "verdict on what the paper says. Provenance of each rule: D41. "
             + calibration_scope(), "",
             "| claim | where | the paper says | primary verdict | over the readings | "
             "rule that decided it | evidence | (9b) finding |",
             "|---|---|---|---|---|---|---|---|"]
    for c in inputs.decided_claims(ctx):
        lines.append(f"| {c.id} | {c.figure} | {c.statement} | **{c.verdict}** | "
                     f"{readings_text(ctx, c)} | {c.rule} | " + "; ".join(c.evidence)
                     + f" | {c.finding or '—'} |")
    lines += ["", "### Specification curves", "",
              "Each claim's statistic under every reading, sorted; markers coloured by that "
              "reading's verdict, the ranges of the statistic that decide a verdict shaded, the "
              "primary reading ringed.", ""]
    for c in inputs.decided_claims(ctx):
        name = FIGURE.format(id=c.id)
        lines.append(f"![{c.id}: {c.spread.line()}]"
                     f"({rel(ctx.figures / (name + '.png'), ctx.out)})")
    return "\n".join(lines)
