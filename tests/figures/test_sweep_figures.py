"""The sweep's figures draw what a hand-made table says: per-level means over seeds, the range
as a band or bars, and a cross where the mean P(9b) is below 0.99 (D47)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from replication.figures.sweep import sweep_gap_closed, sweep_rate_vs_time


@pytest.fixture
def table() -> pd.DataFrame:
    """One factor (T = 100 base, 200), two baselines and a learner with two seeds; the learner
    lands with mean probability 0.5 at T = 200."""
    rows = []
    for level, base in ((100.0, True), (200.0, False)):
        common = {"factor": "flight_time", "factor_label": "T [s]", "level": level, "base": base}
        rows.append({**common, "policy": "straight_line", "seed": pd.NA,
                     "avg_secrecy_rate": 0.1, "landing_probability": 1.0, "gap_closed": 0.0})
        rows.append({**common, "policy": "online_optimum", "seed": pd.NA,
                     "avg_secrecy_rate": 0.3, "landing_probability": 1.0, "gap_closed": 1.0})
        for seed, rate in enumerate((0.2, 0.26) if base else (0.12, 0.2)):
            rows.append({**common, "policy": "solver", "seed": seed, "avg_secrecy_rate": rate,
                         "landing_probability": 1.0 if base else 0.5,
                         "gap_closed": (rate - 0.1) / 0.2})
    yield pd.DataFrame(rows)
    plt.close("all")


def test_rate_vs_time_plots_the_mean_over_seeds_and_marks_missed_landings(table):
    fig = sweep_rate_vs_time(table)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    solver = np.asarray(lines["SOLVER"].get_ydata(), float)
    np.testing.assert_allclose(solver, [0.23, 0.16])  # (0.2 + 0.26) / 2, (0.12 + 0.2) / 2
    np.testing.assert_allclose(lines["online optimum"].get_ydata(), [0.3, 0.3])
    crosses = [ln for ln in fig.axes[0].get_lines()
               if ln.get_marker() in ("x", "X") and len(ln.get_xdata())]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [200.0]
    assert sweep_rate_vs_time(table, factor="no such factor") is None


def test_gap_closed_bars_span_the_seeds(table):
    fig = sweep_gap_closed(table)
    ax = fig.axes[0]
    (bars,) = ax.containers  # the learner's errorbar; the baselines are not drawn
    means = np.asarray(bars.lines[0].get_ydata(), float)
    np.testing.assert_allclose(means, [0.65, 0.3])  # (0.5 + 0.8) / 2, (0.1 + 0.5) / 2
    assert "2 seeds" in fig.get_suptitle()
    assert sweep_gap_closed(table.iloc[:0]) is None
