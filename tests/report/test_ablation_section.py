"""The report section "What it takes for Q-learning to solve problem (9)"
(replication.report.sections.ablation): the rules decide known cases on both sides of their
thresholds, and the section's numbers are its own."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication.report.sections import ablation


def _row(name, gap, lo, hi, min_land=1.0):
    return {"row": name, "what": name, "exact_avg_secrecy_rate": 0.1, "ci_low": 0.09,
            "ci_high": 0.11, "exact_landing_probability": min_land,
            "min_exact_landing_probability": min_land, "exact_gap_closed": gap,
            "exact_gap_ci_low": lo, "exact_gap_ci_high": hi, "n_seeds": 10, "episodes": 200_000}


@pytest.mark.parametrize("gap, min_land, expected", [
    (0.90, 1.0, True), (0.8999, 1.0, False), (0.95, 0.999, True), (0.95, 0.998, False)])
def test_solves_rule(gap, min_land, expected):
    assert ablation.solves(_row("x", gap, gap, gap, min_land)) is expected


REFS_GAP = {"straight_line": 0.0, "online_optimum": 1.0}  # gap closed = the rate itself


def _per_seed(rows: dict) -> pd.DataFrame:
    return pd.DataFrame([{"row": r, "seed": s, "exact_avg_secrecy_rate": v}
                         for r, vals in rows.items() for s, v in enumerate(vals)])


@pytest.mark.parametrize("row, expected", [
    ([0.93, 0.92, 0.94], True),      # d = -0.02, -0.02, -0.02 (no spread): excludes 0
    ([0.945, 0.94, 0.955], False),   # mean d = -0.005: negligible
    ([0.90, 0.97, 0.92], False),     # mean d = -0.02 but d = -0.05, +0.03, -0.03: t holds 0
    ([0.97, 0.965, 0.975], True)])   # d = +0.02, +0.025, +0.025: better, and it matters
def test_matters_rule_is_paired(row, expected):
    ps = _per_seed({"x": row, "ref": [0.95, 0.94, 0.95]})
    assert ablation.matters(ps, REFS_GAP, "x", "ref") is expected


def test_paired_gap_uses_shared_seeds_and_a_t_interval():
    ps = _per_seed({"x": [0.90, 0.97, 0.92, 0.5], "ref": [0.95, 0.94, 0.95]})
    ps = ps[~((ps["row"] == "ref") & (ps["seed"] == 3))]
    est, lo, hi, n = ablation.paired_gap(ps, REFS_GAP, "x", "ref")
    d = np.array([-0.05, 0.03, -0.03])  # seed 3 is held by x only
    half = 4.302652729911275 * d.std(ddof=1) / np.sqrt(3)  # t_{0.975, 2}
    assert n == 3 and est == pytest.approx(d.mean())
    assert (lo, hi) == pytest.approx((d.mean() - half, d.mean() + half))
    assert ablation.paired_gap(ps, REFS_GAP, "x", "missing") is None


def test_section_numbers_are_its_own():
    table = pd.DataFrame([_row("P0", -0.145, -0.17, -0.12, 0.64), _row("P5", 0.945, 0.94, 0.95),
                          _row("S6", 0.335, 0.31, 0.36), _row("S13", 0.944, 0.94, 0.95)])
    refs = {"straight_line": 0.0854, "online_optimum": 0.1880, "clairvoyant_optimum": 0.22}
    curve = pd.DataFrame({"row": ["P5"] * 4, "episodes": [1000, 1000, 100_000, 100_000],
                          "seed": [0, 1, 0, 1],
                          "exact_avg_secrecy_rate": [0.09, 0.09, 0.18, 0.182]})
    md = ablation.ablation_markdown(table, curve, refs, "f.png")
    assert "closes -14.5% [-17.0%, -12.0%]" in md
    assert "it solves problem (9)" in md
    assert "S6 with γ" not in md or "33.5%" in md
    assert "S13" in md.split("No measurable effect")[1]
    assert "90% first at 100,000 episodes" in md
    assert ablation.first_budget(curve, "P5", refs) == 100_000
    assert "closes -14.5% [-17.0%, -12.0%] of the gap, i.e. it is below the straight line" in md
    line = ablation.summary_sentence(table)
    assert "ends below flying straight, by 14% of the gap" in line  # -0.145 rounds to 14 %
    assert "closes 94% of that gap and always lands (10 seeds, 200,000 episodes)" in line
    table.loc[table["row"] == "P0", "exact_gap_closed"] = 0.2
    table.loc[table["row"] == "P5", "min_exact_landing_probability"] = 0.95
    line = ablation.summary_sentence(table)
    assert "Q-learning closes 20% of the gap" in line
    assert "lands with probability 0.95 or more on every seed" in line
