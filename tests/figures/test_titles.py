"""Computed figure text: Fig. 2's title (α, γ, the C1 behaviour of the flight shown) and the
reference lines of Fig. 4, on hand-made flights and numbers."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from replication.config import RunConfig  # noqa: E402
from replication.figures import fig2_title, fig4_secrecy_rate  # noqa: E402


def _rollouts(x, y, landed, slot):
    return {"config": RunConfig(), "train_episode": 180_000, "seed": 0,
            "uav_x": np.array([x], float), "uav_y": np.array([y], float),
            "landed": np.array([landed]), "landing_slot": np.array([slot])}


def test_fig2_title_says_the_flight_shows_c1():
    n = RunConfig().scenario.n_slots  # 200
    # at the GU for 160 slots, then at the landing point from slot 170 (>= 0.75 N = 150)
    x = np.r_[np.zeros(160), np.full(n - 160, 30.0)]
    title = fig2_title(_rollouts(x, x, True, 170))
    assert title.startswith("Greedy trajectory after 180,000 episodes, α = 0.3, γ = 0.99")
    assert title.endswith("shows the C1 behaviour (D21)")


def test_fig2_title_names_the_failed_tests():
    n = RunConfig().scenario.n_slots
    # a straight flight: passes over the GU (approach), lands at slot 25
    t = np.linspace(-30, 30, 25)
    x = np.r_[t, np.full(n - 25, 30.0)]
    title = fig2_title(_rollouts(x, x, True, 25))
    assert "does not show the C1 behaviour (D21; fails: linger, late_landing)" in title


def test_fig4_reference_lines():
    curves = pd.DataFrame({"alpha": 0.3, "seed": [0, 0, 1, 1], "episode": [1000, 2000] * 2,
                           "avg_secrecy_rate": [0.07, 0.083, 0.069, 0.08]})
    refs = {"straight_line": 0.0854, "open_loop_optimum": 0.0893, "online_optimum": 0.1880}
    fig = fig4_secrecy_rate(curves, references=refs)
    ys = sorted(round(line.get_ydata()[0], 4) for line in fig.axes[0].get_lines()
                if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2)
    # the online optimum lies far above the curves (0.069-0.083) and the other references:
    # named, not drawn
    assert ys == [0.0854, 0.0893]
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "straight line, exact (0.0854)" in labels
    assert "online optimum of (9), exact (0.1880, above the axis)" in labels
    assert fig.axes[0].get_ylim()[1] < 0.1


def test_fig4_draws_a_reference_near_the_curves():
    curves = pd.DataFrame({"alpha": 0.3, "seed": [0, 0, 1, 1], "episode": [1000, 2000] * 2,
                           "avg_secrecy_rate": [0.07, 0.071, 0.069, 0.072]})
    fig = fig4_secrecy_rate(curves, references={"online_optimum": 0.075})
    ys = [round(line.get_ydata()[0], 4) for line in fig.axes[0].get_lines()
          if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2]
    assert ys == [0.075]
