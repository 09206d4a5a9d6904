"""The end of "What it takes" (replication.report.sections.no_shield): the learner that learns
(9b) itself against SOLVER; the target rule on both sides of its thresholds, the paired
difference over shared seeds, and the section's numbers are its own."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from replication.report.sections import no_shield

REFS = {"straight_line": 0.1, "online_optimum": 0.2, "clairvoyant_optimum": 0.25}


def _row(name, gap, lo, hi, min_land=1.0, what=None):
    return {"row": name, "what": what or name, "exact_avg_secrecy_rate": 0.19, "ci_low": 0.18,
            "ci_high": 0.2, "exact_landing_probability": min_land,
            "min_exact_landing_probability": min_land, "exact_gap_closed": gap,
            "exact_gap_ci_low": lo, "exact_gap_ci_high": hi, "n_seeds": 3,
            "episodes": 200_000}


@pytest.mark.parametrize("gap, min_land, expected", [
    (0.90, 0.99, True), (0.8999, 1.0, False), (0.95, 0.9899, False), (0.95, 1.0, True)])
def test_target_rule(gap, min_land, expected):
    assert no_shield.meets_target(_row("N0", gap, gap, gap, min_land)) is expected


def test_paired_difference_uses_the_shared_seeds_only():
    """Rates 0.19, 0.18, 0.17 (N0) against 0.18, 0.18, 0.16 (P5) on seeds 0-2, and a seed 3 of
    N0 only: per-seed gap differences 0.1, 0.0, 0.1 (span 0.1), mean 1/15."""
    per_seed = pd.DataFrame({"row": ["N0"] * 4 + ["P5"] * 3, "seed": [0, 1, 2, 3, 0, 1, 2],
                             "exact_avg_secrecy_rate": [0.19, 0.18, 0.17, 0.5, 0.18, 0.18, 0.16],
                             "exact_landing_probability": 1.0})
    est, lo, hi, k = no_shield.paired_gap_difference(per_seed, REFS, "N0", "P5")
    assert k == 3 and est == pytest.approx(0.2 / 3) and lo <= est <= hi
    assert no_shield.paired_gap_difference(per_seed, REFS, "N0", "N9") is None


def test_section_numbers_are_its_own():
    table = pd.DataFrame([_row("P5", 0.945, 0.94, 0.95), _row("N0", 0.962, 0.96, 0.965),
                          _row("N1", 0.21, 0.2, 0.22, 1.0, "NO_SHIELD with slack resolution K = 1"),
                          _row("N4", 0.5, 0.4, 0.6, 0.7)])
    # N1 and N4 sit far below N0 on every shared seed: their paired differences matter (D50)
    per_seed = pd.DataFrame({"row": ["N0"] * 3 + ["P5"] * 3 + ["N1"] * 3 + ["N4"] * 3,
                             "seed": [0, 1, 2] * 4,
                             "exact_avg_secrecy_rate": [0.196, 0.196, 0.196, 0.194, 0.195, 0.1945,
                                                        0.121, 0.122, 0.120, 0.15, 0.14, 0.16],
                             "exact_landing_probability": 1.0})
    comparison = pd.DataFrame({"policy": ["q_solver", "q_no_shield"], "n_seeds": [3, 3],
                               "n_paths": [300, 300], "mean_landing_slot": [200.0, 199.5],
                               "landing_rate": [1.0, 1.0]})
    md = no_shield.closing_markdown(table, per_seed, REFS, comparison)
    assert md.startswith("### Learning (9b) without a shield")
    assert "closes 96.2% [96.0%, 96.5%]" in md and "it meets the target" in md
    assert "stretch P(9b) ≥ 0.999" in md
    assert "SOLVER with its shield (P5) closes 94.5% [94.0%, 95.0%]" in md
    assert "N0 − P5, paired over 3 shared seeds: +1.5%" in md
    assert "`q_no_shield` lands at slot 199.5" in md and "`q_solver` at slot 200.0" in md
    assert "N1 (slack resolution K = 1) 21.0%, P(9b) ≥ 1.000 — matters" in md
    assert "N4 (N4) 50.0%, P(9b) ≥ 0.700 — matters" in md
    failing = table.assign(min_exact_landing_probability=np.where(table.row == "N0", 0.98, 1.0))
    assert "does NOT meet the target" in no_shield.closing_markdown(failing, per_seed, REFS)
