"""Tests of the scenario sweep (replication.pipeline.sweep, ``replication sweep``) on a tiny spec:
the table from a Dask LocalCluster (two worker processes) equals the local executor's, also
when a worker is killed mid-sweep; bad specs are one line and exit 2 before anything runs;
``--json`` is strict JSON; a failed task names its scenario. No fixed sleeps: waits poll an
observable state (a marker file)."""

from __future__ import annotations

import json
import os
import signal
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from replication.cli import main
from replication.analysis import sweep
from replication.errors import ConfigError
from replication.experiments.sweep import SweepSpec, load_spec, parse_spec
from replication.pipeline.sweep import run_sweep, sweep_task
from replication.pipeline.tasks import task, task_key

#: the small scenario's [scenario] fields (tests/small_scenario.toml; the fixture small_scenario
#: holds the same, but these specs are built at import time)
SMALL_SCENARIO = tomllib.loads((Path(__file__).parents[1] / "small_scenario.toml").read_text())

DEADLINE = 120.0  # s; a bound on waiting for a state, never a duration anything depends on

TINY = f"""
description = "tiny"
seeds = [0, 1]
episodes = 300
paths = 20
path_seed = 7

[base.scenario]
plane_size_m = {SMALL_SCENARIO['plane_size_m']}
uav_start_m = {list(SMALL_SCENARIO['uav_start_m'])}
landing_m = {list(SMALL_SCENARIO['landing_m'])}
eave_points = {SMALL_SCENARIO['eave_points']}
eave_start_m = {list(SMALL_SCENARIO['eave_start_m'])}
flight_time_s = {SMALL_SCENARIO['flight_time_s']}

[learners.paper_learner]
preset = "paper"

[learners.solver]
preset = "solver"

[factors.flight_time]
label = "T [s]"
key = "scenario.flight_time_s"
levels = [30, 40]

[factors.altitude]
label = "H [m]"
key = "scenario.altitude_m"
levels = [50, 80]
"""
N_SCENARIOS, N_TASKS = 3, 3 + 3 * 2 * 2


def _until(cond, what: str):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > DEADLINE:
            raise TimeoutError(f"gave up waiting for {what}")
        time.sleep(0.02)


def tiny_spec(text: str = TINY) -> SweepSpec:
    import tomllib

    return parse_spec(tomllib.loads(text), "tiny")


# A task wrapper for the killed-worker test: it marks its start (pid, task key) in the folder
# named by <GATE>/active and waits for <active>/gate. The environment variable is set when this
# module is first imported, so Dask worker processes started later inherit the same folder.
GATE = Path(os.environ.setdefault("REPLICATION_SWEEP_TEST_GATE",
                                  tempfile.mkdtemp(prefix="sweep-gate-")))


@task("tests.sweep.gated", sweep_task.task_version)
def gated_task(spec: dict) -> dict:
    active = Path((GATE / "active").read_text())
    key = task_key(sweep_task, spec)[:16]
    (active / f"start-{os.getpid()}-{key}-{time.time_ns()}").touch()
    _until(lambda: (active / "gate").exists(), "the gate")
    return sweep_task(spec)


@task("tests.sweep.failing", sweep_task.task_version)
def failing_task(spec: dict) -> dict:
    if spec["config"]["scenario"]["flight_time_s"] == 30 and spec.get("seed") == 1:
        raise ValueError("injected failure")
    return sweep_task(spec)


@pytest.fixture(scope="module")
def reference():
    return run_sweep(tiny_spec(), None, jobs=1, progress=False).table


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


def test_bundled_spec_is_the_issue_grid():
    spec = load_spec()
    levels = {f: [lv.x for lv in spec.levels if lv.factor == f] for f in spec.factors}
    assert levels == {"flight_time": [100, 150, 200, 300, 400], "altitude": [30, 50, 80, 100],
                      "eave_area": [3, 5, 7, 9], "tx_power": [20, 30, 40],
                      "start_landing": [20, 30, 40]}
    assert (spec.episodes, spec.seeds, spec.paths) == (200_000, (0, 1, 2, 3, 4), 200)
    # the base (Sec. IV) is shared by the five factors and runs once
    # ... and the paper's learner also runs rescaled (D46) where the rescaling changes the
    # config: 4 flight times, 3 altitudes and 2 start/landing distances besides the base
    assert spec.rescaled == ("paper_learner",)
    assert sweep.rescale_changes(spec) == {"flight_time=100", "flight_time=150",
                                           "flight_time=300", "flight_time=400", "altitude=30",
                                           "altitude=80", "altitude=100", "start_landing=20",
                                           "start_landing=40"}
    assert len(spec.scenarios) == 15 and len(sweep.task_list(spec)) == 15 + 15 * 3 * 5 + 9 * 5
    base = [sc for sc in spec.scenarios if sc.label == "base"][0]
    assert base.config.scenario == type(base.config.scenario)()
    quick = load_spec(quick=True)
    assert len(quick.scenarios) == 3 and quick.episodes < 10_000


def test_table_shape_and_gap(reference):
    t = reference
    assert list(t.columns) == list(sweep.COLUMNS)
    # 2 factors x 2 levels x (5 baselines + 2 learners x 2 seeds)
    assert len(t) == 4 * (5 + 4) and t["scenario"].nunique() == N_SCENARIOS
    assert t.loc[t["base"], "scenario"].eq("base").all()
    for sc, g in t.groupby("scenario"):
        r = g.drop_duplicates(["policy", "seed"]).set_index("policy")["avg_secrecy_rate"]
        sl, on = r["straight_line"], r["online_optimum"]
        assert on > sl and r["clairvoyant_optimum"] >= on - 1e-12
        lg = g[g["policy"] == "solver"]
        np.testing.assert_allclose(lg["gap_closed"], (lg["avg_secrecy_rate"] - sl) / (on - sl))


def test_dask_cluster_gives_the_local_table(reference, cluster, tmp_path):
    out = run_sweep(tiny_spec(), tmp_path, scheduler=cluster.scheduler_address,
                          progress=False, figures=False)
    assert not out.failures and out.computed == N_TASKS
    pd.testing.assert_frame_equal(out.table, reference, check_exact=True)
    local = run_sweep(tiny_spec(), None, jobs=2, progress=False)
    pd.testing.assert_frame_equal(local.table, reference, check_exact=True)
    again = run_sweep(tiny_spec(), tmp_path, jobs=2, progress=False, figures=False)
    assert (again.cached, again.computed) == (N_TASKS, 0)  # the cache is shared by executors
    pd.testing.assert_frame_equal(again.table, reference, check_exact=True)


def test_killed_worker_mid_sweep_gives_the_same_table(reference, cluster, tmp_path):
    from distributed import Client

    (GATE / "active").write_text(str(tmp_path))
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        pids = set(client.run(os.getpid).values())
        assert len(pids) == 2
        with ThreadPoolExecutor(1) as pool:
            job = pool.submit(run_sweep, tiny_spec(), None,
                              scheduler=cluster.scheduler_address, progress=False,
                              task_fn=gated_task)

            def running():  # tasks blocked at the gate inside a worker process
                return [p for p in tmp_path.glob("start-*") if int(p.name.split("-")[1]) in pids]

            _until(lambda: running() or job.done(), "a task to start on a worker")
            assert not job.done(), job.result()
            victim = running()[0]
            pid, key = victim.name.split("-")[1:3]
            os.kill(int(pid), signal.SIGKILL)
            (tmp_path / "gate").touch()
            out = job.result(timeout=DEADLINE)
        assert set(client.run(os.getpid).values()) != pids  # the nanny started a new worker
    assert not out.failures
    pd.testing.assert_frame_equal(out.table, reference, check_exact=True)
    assert len(list(tmp_path.glob(f"start-*-{key}-*"))) >= 2  # the killed task ran again


def test_failed_task_names_its_scenario_and_the_rest_complete(reference, capfd):
    out = run_sweep(tiny_spec(), None, jobs=1, progress=False, task_fn=failing_task)
    assert len(out.failures) == 2  # seed 1 of each learner at T = 30
    assert all(f.startswith("sweep task failed: scenario flight_time=30, ") and
               "seed 1: ValueError: injected failure" in f for f in out.failures)
    lost = (reference["scenario"] == "flight_time=30") & (reference["seed"] == 1)
    pd.testing.assert_frame_equal(out.table, reference[~lost.fillna(False)].reset_index(drop=True),
                                  check_exact=True)


def _write(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("change, message", [
    (("seeds = [0, 1]", "seeds = [0, 1]\nfoo = 3"), "tiny: foo: unknown key"),
    (('key = "scenario.altitude_m"', 'key = "scenario.altitude"'),
     "factors.altitude.key: scenario.altitude: unknown config key (did you mean "
     "scenario.altitude_m?)"),
    (('label = "H [m]"', 'label = "H [m]"\nstep = 2'), "factors.altitude.step: unknown key"),
    (("levels = [50, 80]", "levels = []"), "factors.altitude.levels: expected a non-empty list"),
    (("levels = [30, 40]", "levels = [5, 40]"),
     "level 5: scenario.flight_time_s: 5 slots are too few to fly the 7 grid moves"),
    (("levels = [50, 80]", "levels = [-1, 80]"), "level -1: scenario.altitude_m: must be positive"),
    (('preset = "solver"', 'preset = "solver"\ngama = 0.5'), "learners.solver.gama: unknown"),
    (("seeds = [0, 1]", "seeds = []"), "seeds: expected a non-empty list"),
    (("seeds = [0, 1]", 'seeds = [0, 1]\nrescaled = ["paper"]'),
     "rescaled: no learner 'paper' in learners"),
])
def test_bad_spec_is_one_line_and_exit_2(tmp_path, capfd, change, message):
    text = TINY.replace(*change, 1)
    assert text != TINY
    if message.startswith("tiny: "):
        message = message.replace("tiny", str(tmp_path / "spec.toml"))
    out = tmp_path / "out"
    assert main(["sweep", str(_write(tmp_path, text)), "--out", str(out), "--no-progress"]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("replication: error: ") and message in err, err
    assert not out.exists()  # checked before anything runs


def test_empty_factors_and_unparsable_spec(tmp_path, capfd):
    empty = TINY[:TINY.index("[factors.flight_time]")] + "[factors]\n"
    for text, message in ((empty, "factors: empty"), ("seeds = [", "cannot parse")):
        assert main(["sweep", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")]) == 2
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and message in err, err


@pytest.mark.subprocess  # --jobs 2: a local pool
def test_cli_json_is_strict_and_a_rerun_is_cached(tmp_path, capfd, reference):
    spec, out = _write(tmp_path, TINY), tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--json", "--no-progress", "--jobs", "2"]
    assert main(args) == 0
    cap = capfd.readouterr()

    def strict(name):
        raise ValueError(f"bare {name} in --json output")

    rows = json.loads(cap.out, parse_constant=strict)
    assert len(rows) == N_SCENARIOS * 7 and all(r["n"] in (1, 2) for r in rows)
    assert any(r["sd"] is None for r in rows)  # a baseline's sd over one value: null, not NaN
    base = [r for r in rows if r["scenario"] == "base" and r["policy"] == "solver"][0]
    assert base["changes"] == {} and base["n"] == 2
    m = sweep.means(reference).set_index(["scenario", "policy"])
    assert base["avg_secrecy_rate"] == m.loc[("base", "solver"), "avg_secrecy_rate"]
    assert f"{N_TASKS} computed, 0 cached, 0 failed" in cap.err
    table = sweep.read_table(out / "table.csv")
    pd.testing.assert_frame_equal(table, reference, check_exact=True)
    assert (out / "sweep_rate_vs_T.png").exists() and (out / "sweep_gap_closed.png").exists()
    assert main(args) == 0
    assert f"0 computed, {N_TASKS} cached" in capfd.readouterr().err


def test_the_eave_model_is_a_sweep_factor():
    import tomllib
    text = TINY[:TINY.index("[factors.flight_time]")] + """
[factors.mobility]
label = "eave model"
key = "scenario.eave_model"
levels = ["uniform", "lazy", "pursuit"]
x = [0, 1, 2]
"""
    spec = parse_spec(tomllib.loads(text), "tiny")
    models = [lv.scenario.config.scenario.eave_model for lv in spec.levels]
    assert models == ["uniform", "lazy", "pursuit"]
    assert spec.levels[0].scenario.label == "base"
    with pytest.raises(ConfigError, match="scenario.eave_model"):
        parse_spec(tomllib.loads(text.replace('"pursuit"]', '"chase"]')), "tiny")
