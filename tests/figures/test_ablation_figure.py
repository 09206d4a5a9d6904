"""The ablation's sample-efficiency figure: the mean over seeds per budget, the three reference
lines, and a cross where the mean exact P(9b) is below 0.99."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from replication.figures.ablation import sample_efficiency


def test_curve_is_the_mean_over_seeds_with_references_and_crosses():
    curve = pd.DataFrame({"row": ["P5"] * 4, "episodes": [1000, 1000, 100_000, 100_000],
                          "seed": [0, 1, 0, 1],
                          "exact_avg_secrecy_rate": [0.1, 0.2, 0.3, 0.5],
                          "exact_landing_probability": [0.5, 0.6, 1.0, 1.0]})
    refs = {"straight_line": 0.05, "online_optimum": 0.45, "clairvoyant_optimum": 0.6}
    fig = sample_efficiency(curve, refs, labels={"P5": "paper's learner"})
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    curve_line = lines["paper's learner (2 seeds)"]
    np.testing.assert_array_equal(curve_line.get_xdata(), [1000, 100_000])
    np.testing.assert_allclose(curve_line.get_ydata(), [0.15, 0.4])
    assert lines["online optimum of (9), exact"].get_ydata()[0] == 0.45
    assert lines["straight line, exact"].get_ydata()[0] == 0.05
    crosses = [ln for ln in fig.axes[0].get_lines()
               if ln.get_marker() in ("x", "X") and len(ln.get_xdata())]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [1000]  # mean P(9b) 0.55
    plt.close(fig)
