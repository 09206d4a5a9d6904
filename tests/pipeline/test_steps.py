"""Steps of ``make figures`` run on their own through the task runner (QUICK scale)."""

from __future__ import annotations

import pandas as pd
import pytest

from replication.analysis import runs
from replication.experiments.attribution import ALL
from replication.pipeline import ablation, attribution, tasks


@pytest.mark.slow  # the QUICK ablation step
def test_quick_ablation_end_to_end(tmp_path):
    graph = ablation.tasks(tmp_path, quick=True)
    first = tasks.run(graph, jobs=1, progress=False)
    assert first.ok and first.cached == 0
    tables = runs.ablation_tables(runs.Context(tmp_path, tmp_path, quick=True))
    t = tables["table"]
    assert list(t["row"]) == ["P0", "P1", "P5", "S10", "N0", "N4"]
    assert (t["n_seeds"] == 2).all() and t["exact_landing_probability"].between(0, 1).all()
    again = tasks.run(ablation.tasks(tmp_path, quick=True), jobs=1, progress=False)
    assert (again.computed, again.cached) == (1, first.computed - 1)  # only the writer runs
    pd.testing.assert_frame_equal(runs.ablation_tables(
        runs.Context(tmp_path, tmp_path, quick=True))["table"], t)


@pytest.mark.slow
def test_quick_attribution_end_to_end(tmp_path):
    first = tasks.run(attribution.tasks(tmp_path, quick=True), jobs=1, progress=False)
    # 48 distinct learners per seed (the mask-free ones ignore the bootstrap factor), 2 seeds,
    # the references and the writer
    assert first.ok and first.computed == 48 * 2 + 2
    t = runs.attribution_tables(runs.Context(tmp_path, tmp_path, quick=True))
    assert len(t["per_seed"]) == (ALL + 1) * 2
    for game in ("gap", "landing"):
        s = t["shapley"][t["shapley"]["game"] == game]
        c = t["chain"][t["chain"]["game"] == game]
        assert s["shapley"].sum() == pytest.approx(c["credit"].sum())  # efficiency
    # the ablation's P0, P1 and P5 on the same seeds are the same tasks: cached now
    again = tasks.run(ablation.tasks(tmp_path, quick=True), jobs=1, progress=False)
    assert again.cached >= 2 * 3 + 1
