"""Cache values are checked before they are used: a sweep or ablation entry whose result is not
of its declared schema (a string, null, a list, a missing key, NaN) or not physically possible
(a negative rate, a rate above the scenario's online optimum, P(9b) outside [0, 1]) or whose
stored key is not its file name is recomputed, with one line on stderr naming the entry and the
reason; never a traceback, never a value in ``table.csv`` that could not have been computed.
The Hypothesis part writes arbitrary JSON as an entry and as its result."""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replication.analysis import sweep
from replication.cli import main
from replication.experiments.sweep import parse_spec
from replication.learning.variant import Variant
from replication.pipeline import ablation as pipeline_ablation
from replication.pipeline.sweep import run_sweep, sweep_task
from replication.pipeline.tasks import Task, read_cached, run, task_key

#: the small scenario's [scenario] fields (tests/small_scenario.toml; the fixture small_scenario
#: holds the same, but these specs are built at import time)
SMALL_SCENARIO = tomllib.loads((Path(__file__).parents[1] / "small_scenario.toml").read_text())

#: ``make test-fast`` loads the Hypothesis profile ``fast`` (tests/conftest.py): a tenth of the
#: examples
FAST = settings.get_current_profile_name() == "fast"

SPEC = f"""
description = "cache values"
seeds = [0]
episodes = 300
paths = 10
path_seed = 7

[base.scenario]
plane_size_m = {SMALL_SCENARIO['plane_size_m']}
uav_start_m = {list(SMALL_SCENARIO['uav_start_m'])}
landing_m = {list(SMALL_SCENARIO['landing_m'])}
eave_points = {SMALL_SCENARIO['eave_points']}
eave_start_m = {list(SMALL_SCENARIO['eave_start_m'])}
flight_time_s = {SMALL_SCENARIO['flight_time_s']}

[learners.solver]
preset = "solver"

[factors.flight_time]
label = "T [s]"
key = "scenario.flight_time_s"
levels = [40]
"""


def _spec():
    import tomllib

    return parse_spec(tomllib.loads(SPEC), "cache-values")


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    """A finished sweep: (spec file, its output folder, the table, the learner entry's key)."""
    base = tmp_path_factory.mktemp("cache-values")
    spec_file = base / "spec.toml"
    spec_file.write_text(SPEC)
    out = base / "out"
    table = run_sweep(_spec(), out, jobs=1, progress=False, figures=False).table
    learner = [s for m, s in sweep.task_list(_spec()) if m["policy"] != "baselines"][0]
    return spec_file, out, table, task_key(sweep_task, learner)


def _fresh_copy(computed, tmp_path):
    spec_file, out, table, key = computed
    mine = tmp_path / "out"
    shutil.copytree(out, mine)
    return spec_file, mine, table, mine / "cache" / f"{key}.json"


def _rerun(spec_file, out, capfd):
    code = main(["sweep", str(spec_file), "--out", str(out), "--jobs", "1", "--no-figures",
                 "--no-progress"])
    return code, capfd.readouterr().err


def _set_result(entry, **changes):
    doc = json.loads(entry.read_text())
    for k, v in changes.items():
        if v is KeyError:
            doc["result"].pop(k)
        else:
            doc["result"][k] = v
    entry.write_text(json.dumps(doc))


BAD_RESULTS = {
    "rate a string": {"avg_secrecy_rate": "0.05"},
    "rate null": {"avg_secrecy_rate": None},
    "rate a list": {"avg_secrecy_rate": [0.05]},
    "rate missing": {"avg_secrecy_rate": KeyError},
    "rate NaN": {"avg_secrecy_rate": math.nan},
    "rate negative": {"avg_secrecy_rate": -0.01},
    "rate above the online optimum": {"avg_secrecy_rate": 50.0},
    "landing above 1": {"landing_probability": 1.5},
    "landing negative": {"landing_probability": -0.5},
    "an extra key": {"extra": 1},
}


@pytest.mark.parametrize("case", list(BAD_RESULTS))
def test_an_impossible_sweep_value_is_recomputed_in_one_line(computed, tmp_path, capfd, case):
    spec_file, out, table, entry = _fresh_copy(computed, tmp_path)
    _set_result(entry, **BAD_RESULTS[case])
    code, err = _rerun(spec_file, out, capfd)
    assert code == 0, err
    said = [line for line in err.splitlines() if "ignoring cache entry" in line]
    assert len(said) == 1 and entry.name in said[0] and "Traceback" not in err, err
    assert "1 computed, 1 cached, 0 failed" in err, err
    pd.testing.assert_frame_equal(sweep.read_table(out / "table.csv"), table, check_exact=True)


ENTRY_TEXTS = {
    "a string": '"hello"',
    "null": "null",
    "a list": "[1, 2, 3]",
    "a number": "3.5",
    "not JSON": "{",
    "result a string": None,  # filled in below: the real entry with result = "x"
    "a stored key that is not its name": None,
}


@pytest.mark.parametrize("case", list(ENTRY_TEXTS))
def test_a_broken_sweep_entry_is_recomputed_in_one_line(computed, tmp_path, capfd, case):
    spec_file, out, table, entry = _fresh_copy(computed, tmp_path)
    text = ENTRY_TEXTS[case]
    if case == "result a string":
        doc = json.loads(entry.read_text())
        doc["result"] = "x"
        text = json.dumps(doc)
    elif case == "a stored key that is not its name":
        doc = json.loads(entry.read_text())
        doc["key"] = "0" * 64
        text = json.dumps(doc)
    entry.write_text(text)
    code, err = _rerun(spec_file, out, capfd)
    assert code == 0, err
    said = [line for line in err.splitlines() if "ignoring cache entry" in line]
    assert len(said) == 1 and entry.name in said[0] and "Traceback" not in err, err
    pd.testing.assert_frame_equal(sweep.read_table(out / "table.csv"), table, check_exact=True)


def test_an_impossible_baseline_value_is_recomputed(computed, tmp_path, capfd):
    spec_file, out, table, _ = _fresh_copy(computed, tmp_path)
    base = [s for m, s in sweep.task_list(_spec()) if m["policy"] == "baselines"][0]
    entry = out / "cache" / f"{task_key(sweep_task, base)}.json"
    _set_result(entry, online_optimum=99.0, online_optimum_landed=1.0)
    code, err = _rerun(spec_file, out, capfd)
    assert code == 0, err
    said = [line for line in err.splitlines() if "ignoring cache entry" in line]
    assert len(said) == 1 and entry.name in said[0], err
    pd.testing.assert_frame_equal(sweep.read_table(out / "table.csv"), table, check_exact=True)


@pytest.fixture(scope="module")
def ablation_entry(tmp_path_factory, small_config):
    """An ``ablation.score`` task on the small scenario, run once: (task, its result)."""
    folder = tmp_path_factory.mktemp("ablation-cache")
    t = Task(pipeline_ablation.score, {"config": small_config().to_dict(),
                                       "learner": Variant().to_dict(), "seed": 0,
                                       "episodes": 200}, cache=folder)
    out = run([t], jobs=1, progress=False)
    assert out.ok
    return t, out.results[0]


@pytest.mark.parametrize("changes", [{"avg_secrecy_rate": -1.0}, {"landing_rate": 2.0},
                                     {"avg_secrecy_rate": "a"}, {"landing_rate": None},
                                     {"avg_secrecy_rate": 1e9}])
def test_an_impossible_ablation_value_is_recomputed(ablation_entry, changes, capfd):
    t, good = ablation_entry
    entry = t.cache / f"{task_key(t.fn, t.spec)}.json"
    saved = entry.read_text()
    try:
        _set_result(entry, **changes)
        out = run([t], jobs=1, progress=False)
        err = capfd.readouterr().err
        assert out.ok and out.computed == 1 and out.results[0] == good, err
        said = [line for line in err.splitlines() if "ignoring cache entry" in line]
        assert len(said) == 1 and entry.name in said[0], err
    finally:
        entry.write_text(saved)


# ------------------------------------------------------------------ Hypothesis

JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)
RESULT_KEYS = st.sampled_from(["avg_secrecy_rate", "landing_probability", "extra"])
RESULTS = st.dictionaries(RESULT_KEYS, JSON | st.floats(min_value=-1, max_value=2), max_size=3)


def _learner_task(out):
    learner = [s for m, s in sweep.task_list(_spec()) if m["policy"] != "baselines"][0]
    return Task(sweep_task, learner, cache=out / "cache")


@settings(max_examples=6 if FAST else 60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=JSON)
def test_any_json_as_an_entry_is_refused_without_a_crash(computed, doc):
    _, out, _, _ = computed
    t = _learner_task(out)
    entry = out / "cache" / f"{task_key(sweep_task, t.spec)}.json"
    saved = entry.read_text()
    try:
        entry.write_text(json.dumps(doc))
        result, why = read_cached(t)
        assert result is None and why and "\n" not in why
    finally:
        entry.write_text(saved)


@settings(max_examples=15 if FAST else 150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(result=RESULTS)
def test_any_json_as_a_result_is_valid_or_refused(computed, result):
    _, out, _, _ = computed
    t = _learner_task(out)
    entry = out / "cache" / f"{task_key(sweep_task, t.spec)}.json"
    saved = entry.read_text()
    try:
        doc = json.loads(saved)
        doc["result"] = result
        entry.write_text(json.dumps(doc))
        got, why = read_cached(t)
        if got is None:
            assert why and "\n" not in why
        else:
            assert set(got) == {"avg_secrecy_rate", "landing_probability"}
            rate, landed = got["avg_secrecy_rate"], got["landing_probability"]
            assert all(type(v) in (int, float) and math.isfinite(v) for v in (rate, landed))
            assert rate >= 0 and 0 <= landed <= 1 + 1e-9
    finally:
        entry.write_text(saved)


def test_a_landing_policy_above_the_online_optimum_is_recomputed(computed, tmp_path, capfd):
    """Just above V* (the baselines task's own online optimum) for a policy that lands with
    probability 1: infeasible for (9b)'s optimum to be beaten, so recomputed."""
    spec_file, out, table, entry = _fresh_copy(computed, tmp_path)
    base = [s for m, s in sweep.task_list(_spec()) if m["policy"] == "baselines"][0]
    online = json.loads((out / "cache" / f"{task_key(sweep_task, base)}.json").read_text()
                        )["result"]["online_optimum"]
    _set_result(entry, avg_secrecy_rate=online * 1.001, landing_probability=1.0)
    code, err = _rerun(spec_file, out, capfd)
    said = [line for line in err.splitlines() if "ignoring cache entry" in line]
    assert code == 0 and len(said) == 1 and "online optimum" in said[0], err
    pd.testing.assert_frame_equal(sweep.read_table(out / "table.csv"), table, check_exact=True)
