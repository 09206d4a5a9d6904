"""Tests of replication.pipeline.tasks: local pool and Dask LocalCluster agree bit for bit; killed workers,
failing tasks, the cache and corrupt cache entries. No fixed sleeps: every wait is a poll for an
observable state (a marker file) with a generous deadline."""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import socket
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from replication.pipeline.account import record_work
from replication.pipeline.tasks import (SchedulerError, Task, TaskFailure, run, run_tasks, spec_rng,
                                        task, task_key)

DEADLINE = 120.0  # s; a bound on waiting for a state, never a duration anything depends on


def _until(cond, what: str):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > DEADLINE:
            raise TimeoutError(f"gave up waiting for {what}")
        time.sleep(0.02)


@task("tests.sim", "1")
def sim(spec: dict) -> dict:
    """~0.2 s of seeded numpy work; spec fields other than seed/n only steer the test."""
    if spec.get("log"):  # one file per call: start-<seed>-<pid>-<ns>
        Path(spec["log"], f"start-{spec['seed']}-{os.getpid()}-{time.time_ns()}").touch()
    if spec.get("gate"):
        _until(lambda: Path(spec["gate"]).exists(), "the gate")
    if spec.get("fail"):
        raise ValueError(f"bad seed {spec['seed']}")
    if spec.get("die") or (spec.get("die_once") and not Path(spec["die_once"]).exists()):
        if spec.get("die_once"):
            Path(spec["die_once"]).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    rng = spec_rng(spec)
    x = rng.standard_normal(spec.get("n", 20_000))
    for _ in range(20):
        x = np.tanh(x + 1e-3 * rng.standard_normal(x.size)) * 1.5
    time.sleep(0.15)
    return {"seed": spec["seed"], "mean": float(x.mean()), "std": np.float64(x.std()),
            "n_pos": int((x > 0).sum()), "q": np.quantile(x, np.linspace(0, 1, 11)),
            "hist": np.histogram(x, bins=16)[0], "label": f"s{spec['seed']}"}


class Evil:
    """Unpickling this creates a file: proof that a cache file is never unpickled."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def fingerprint(results) -> str:
    h = hashlib.sha256()
    for r in results:
        for k in sorted(r or {}):
            v = r[k]
            if isinstance(v, np.ndarray):
                h.update(f"{k}:{v.dtype.str}{v.shape}:".encode() + v.tobytes())
            else:  # repr of a float round-trips exactly: equal text <=> equal bits
                h.update(f"{k}:{type(v).__name__}:{json.dumps(v)};".encode())
        h.update(b"|")
    return h.hexdigest()


def specs(n=8, **extra):
    return [{"seed": 1000 + i, "n": 20_000, **extra} for i in range(n)]


def calls(log: Path, seed=None) -> int:
    return sum(1 for p in log.glob("start-*") if seed is None or p.name.split("-")[1] == str(seed))


@pytest.fixture(scope="module")
def reference():
    return run_tasks(sim, specs(), jobs=1, progress=False).results


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import dask

    # a task that kills its worker fails after 2 deaths instead of 4 (the default): saves time
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as c:
            yield c


def test_key_is_canonical_and_versioned():
    a, b = {"seed": 1, "n": 2, "x": [1.5, "a"]}, {"x": [1.5, "a"], "n": 2, "seed": 1}
    assert task_key(sim, a) == task_key(sim, b) != task_key(sim, {**a, "seed": 2})
    other = task("tests.other", "2")(lambda s: s)
    k2 = task_key(other, a)
    assert k2 != task_key(sim, a) and k2 != task_key(task("tests.other", "3")(other), a)
    with pytest.raises(ValueError, match="task 0"):
        run_tasks(sim, [{"seed": float("nan")}], progress=False)


def test_local_pool_and_dask_agree_bit_for_bit(reference, cluster):
    ref = fingerprint(reference)
    local = run_tasks(sim, specs(), jobs=2, progress=False)
    dask = run_tasks(sim, specs(), scheduler=cluster.scheduler_address, progress=False)
    assert local.ok and dask.ok and local.computed == dask.computed == 8
    assert fingerprint(local.results) == fingerprint(dask.results) == ref
    assert [r["seed"] for r in dask.results] == [s["seed"] for s in specs()]  # input order
    assert isinstance(dask.results[0]["q"], np.ndarray) and dask.results[0]["q"].dtype == float


@pytest.mark.subprocess  # a local pool of 2 (spawned interpreters)
def test_duplicate_specs_run_once(tmp_path, reference):
    tasks = specs(2, log=str(tmp_path)) * 2
    out = run_tasks(sim, tasks, jobs=2, progress=False)
    assert calls(tmp_path) == 2 and fingerprint(out.results) == fingerprint(reference[:2] * 2)


def test_killed_dask_worker_mid_sweep(tmp_path, reference, cluster):
    from distributed import Client

    gate, log = tmp_path / "gate", tmp_path / "log"
    log.mkdir()
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        pids = set(client.run(os.getpid).values())
        assert len(pids) == 2
        with ThreadPoolExecutor(1) as pool:
            job = pool.submit(run_tasks, sim, specs(gate=str(gate), log=str(log)),
                              scheduler=cluster.scheduler_address, progress=False)

            def running():  # a task blocked at the gate inside a worker process
                return [p for p in log.glob("start-*") if int(p.name.split("-")[2]) in pids]

            _until(lambda: running() or job.done(), "a task to start on a worker")
            assert not job.done(), job.result()
            victim = running()[0]
            seed, pid = victim.name.split("-")[1:3]
            os.kill(int(pid), signal.SIGKILL)
            gate.touch()
            out = job.result(timeout=DEADLINE)
        assert set(client.run(os.getpid).values()) != pids  # the nanny started a new worker
    assert out.ok and fingerprint(out.results) == fingerprint(reference)
    assert calls(log, seed) >= 2  # the killed task was run again


@pytest.mark.subprocess  # a local pool of 2
def test_killed_local_worker_is_retried_and_a_poison_task_fails(tmp_path, reference):
    tasks = specs(6)
    tasks[1] = {**tasks[1], "die_once": str(tmp_path / "died")}
    tasks[4] = {**tasks[4], "die": True, "log": str(tmp_path)}
    out = run_tasks(sim, tasks, jobs=2, progress=False)
    # three deaths while it ran alone; once more if it first died in a pool with another task
    assert (tmp_path / "died").exists() and calls(tmp_path, tasks[4]["seed"]) in (3, 4)
    assert [f.index for f in out.failures] == [4] and "worker process died" in out.failures[0].error
    assert out.results[4] is None
    assert fingerprint(out.results[:4] + out.results[5:]) == fingerprint(reference[:4] +
                                                                        reference[5:6])


def test_poison_task_on_dask_is_a_killed_worker_failure(reference, cluster):
    tasks = specs(4)
    tasks[1] = {**tasks[1], "die": True}
    out = run_tasks(sim, tasks, scheduler=cluster.scheduler_address, progress=False)
    assert [f.index for f in out.failures] == [1] and "KilledWorker" in out.failures[0].error
    assert "on 2 different workers" in out.failures[0].error
    assert fingerprint(out.results[:1] + out.results[2:]) == fingerprint(reference[:1] +
                                                                        reference[2:4])


@pytest.mark.parametrize("where", ["local", "dask"])
def test_failing_task_is_reported_and_others_complete(where, tmp_path, reference, cluster,
                                                      capfd):
    tasks = specs(6)
    tasks[3] = {**tasks[3], "fail": True}
    kw = {"scheduler": cluster.scheduler_address} if where == "dask" else {"jobs": 2}
    out = run_tasks(sim, tasks, cache_dir=tmp_path, progress=False, **kw)
    assert len(out.failures) == 1
    f = out.failures[0]
    assert isinstance(f, TaskFailure) and (f.index, f.spec) == (3, tasks[3])
    assert f.error == "ValueError: bad seed 1003" and "Traceback" in f.details
    assert out.results[3] is None and not out.ok
    assert fingerprint(out.results[:3] + out.results[4:]) == fingerprint(reference[:3] +
                                                                        reference[4:6])
    lines = [ln for ln in capfd.readouterr().err.splitlines() if "failed" in ln]
    spec = json.dumps(tasks[3], sort_keys=True, separators=(",", ":"))
    assert lines == [f"task 3 failed: ValueError: bad seed 1003 | spec {spec}"]
    assert len(list(tmp_path.glob("*.json"))) == 5  # a failure is not cached: a rerun retries it


def test_cache_resumes_and_is_shared_by_executors(tmp_path, reference, cluster):
    cache, log = tmp_path / "cache", tmp_path / "log"
    log.mkdir()
    tasks = specs(log=str(log))
    first = run_tasks(sim, tasks[:3], jobs=2, cache_dir=cache, progress=False)  # "interrupted"
    assert calls(log) == 3 and first.computed == 3
    resumed = run_tasks(sim, tasks, jobs=2, cache_dir=cache, progress=False)
    assert calls(log) == 8 and (resumed.cached, resumed.computed) == (3, 5)
    again = run_tasks(sim, tasks, scheduler=cluster.scheduler_address, cache_dir=cache,
                      progress=False)
    assert calls(log) == 8 and (again.cached, again.computed) == (8, 0)
    assert fingerprint(resumed.results) == fingerprint(again.results) == fingerprint(reference)


@pytest.mark.subprocess  # a local pool of 2
def test_corrupt_cache_entries_are_recomputed_never_executed(tmp_path, reference, capfd):
    cache, log, marker = tmp_path / "cache", tmp_path / "log", tmp_path / "unpickled"
    log.mkdir()
    tasks = specs(6, log=str(log))
    run_tasks(sim, tasks, jobs=2, cache_dir=cache, progress=False)
    k = [cache / task_key(sim, t) for t in tasks]
    k[0].with_suffix(".json").write_text("{not json")
    k[1].with_suffix(".json").write_bytes(k[2].with_suffix(".json").read_bytes())  # wrong spec
    npz = k[2].with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:-7] + b"garbage")  # checksum mismatch
    k[3].with_suffix(".json").write_bytes(b"")  # truncated
    buf = io.BytesIO()  # a pickle inside the .npz, with a checksum that matches it
    np.savez(buf, q=np.array([Evil(str(marker))], dtype=object), allow_pickle=True)
    k[4].with_suffix(".npz").write_bytes(buf.getvalue())
    doc = json.loads(k[4].with_suffix(".json").read_text())
    doc["npz_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    k[4].with_suffix(".json").write_text(json.dumps(doc))
    capfd.readouterr()
    out = run_tasks(sim, tasks, jobs=2, cache_dir=cache, progress=False)
    assert not marker.exists()
    ignored = [ln for ln in capfd.readouterr().err.splitlines() if ln.startswith("ignoring")]
    assert len(ignored) == 5 and (out.cached, out.computed) == (1, 5) and calls(log) == 11
    assert fingerprint(out.results) == fingerprint(reference[:6])
    assert run_tasks(sim, tasks, jobs=2, cache_dir=cache, progress=False).cached == 6


def test_unreachable_scheduler_is_one_line(capfd, tmp_path):
    with socket.socket() as s:  # a port with nobody listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(SchedulerError) as exc:
        run_tasks(sim, specs(1), scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=2,
                  progress=False, cache_dir=tmp_path / "out" / "cache")
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "out").exists()  # nothing created before the connection failed
    msg = str(exc.value)
    assert isinstance(exc.value, ValueError) and "\n" not in msg and f"127.0.0.1:{port}" in msg
    with pytest.raises(SchedulerError, match="bad scheduler address"):
        run_tasks(sim, specs(1), scheduler="bogus://x:1", progress=False)
    assert "Traceback" not in capfd.readouterr().err


@task("tests.odd", "1")
def odd(spec: dict) -> dict:
    if spec["kind"] == "text":
        return {"m": np.array(["a", "b"])}
    if spec["kind"] == "object":
        return {"o": object()}
    return {"i": np.int64(3), "b": np.bool_(True), "t": (1, 2.5), "nan": float("nan"),
            "a": np.arange(3, dtype=np.int32)}


def test_results_are_the_same_fresh_or_cached_and_unstorable_ones_fail(tmp_path):
    tasks = [{"kind": "ok"}, {"kind": "text"}, {"kind": "object"}]
    fresh = run_tasks(odd, tasks, jobs=1, cache_dir=tmp_path, progress=False)
    assert [f.index for f in fresh.failures] == [1, 2]
    assert all(f.error.startswith("result not storable") for f in fresh.failures)
    cached = run_tasks(odd, tasks[:1], jobs=1, cache_dir=tmp_path, progress=False)
    assert cached.cached == 1
    for r in (fresh.results[0], cached.results[0]):
        assert (r["i"], r["b"], r["t"], type(r["i"])) == (3, True, [1, 2.5], int)
        assert np.isnan(r["nan"]) and r["a"].dtype == np.int32 and list(r["a"]) == [0, 1, 2]


def test_progress_bar_only_on_a_terminal_or_when_forced(monkeypatch, capfd):
    run_tasks(odd, [{"kind": "ok"}], jobs=1, desc="sweepbar")
    assert "sweepbar" not in capfd.readouterr().err  # stderr is not a terminal here
    monkeypatch.setenv("REPLICATION_PROGRESS", "1")
    run_tasks(odd, [{"kind": "ok"}], jobs=1, desc="sweepbar")
    assert "sweepbar: 100%" in capfd.readouterr().err


# ------------------------------------------------------------------ the graph

@task("tests.add", "1")
def add(spec: dict, inputs: list | None = None) -> dict:
    return {"x": spec["x"] + sum(r["x"] for r in inputs or [])}


@task("tests.write", "1")
def write(spec: dict, folder: str) -> dict:
    p = Path(folder, spec["name"])
    p.write_text(spec["text"])
    Path(folder, "calls").open("a").write("x")
    return {"bytes": len(spec["text"])}


@pytest.mark.subprocess  # a local pool of 2
def test_dependencies_get_their_inputs_and_key_their_cache(tmp_path):
    a, b = Task(add, {"x": 1}, cache=tmp_path), Task(add, {"x": 2}, cache=tmp_path)
    c = Task(add, {"x": 10}, after=(a, b), cache=tmp_path)
    out = run([a, b, c], jobs=2, progress=False)
    assert out.ok and [r["x"] for r in out.results] == [1, 2, 13]
    # the dependent task's key holds its inputs' keys: changing an input recomputes it
    a2 = Task(add, {"x": 5}, cache=tmp_path)
    c2 = Task(add, {"x": 10}, after=(a2, b), cache=tmp_path)
    again = run([a2, b, c2], jobs=1, progress=False)
    assert (again.cached, again.computed) == (1, 2) and again.results[2]["x"] == 17


def test_identity_is_the_registered_name_not_the_module_path():
    moved = lambda spec: spec  # noqa: E731  (the same task, defined somewhere else)
    moved.__module__, moved.__qualname__ = "replication.tests.elsewhere", "add"
    moved.task_name, moved.task_version = "tests.add", "1"
    assert task_key(moved, {"x": 1}) == task_key(add, {"x": 1})
    with pytest.raises(ValueError, match="already registered"):
        task("tests.add", "1")(lambda spec: spec)
    with pytest.raises(TypeError, match="not a registered task"):
        task_key(lambda spec: spec, {})


def test_a_dataset_entry_is_bound_to_its_file(tmp_path, capfd):
    folder, cache = tmp_path / "data", tmp_path / "cache"
    folder.mkdir()

    def graph():
        return [Task(write, {"name": "d.txt", "text": "abc"}, cache=cache,
                     outputs=(folder / "d.txt",), args={"folder": str(folder)})]

    assert run(graph(), jobs=1, progress=False).computed == 1
    assert run(graph(), jobs=1, progress=False).cached == 1
    (folder / "d.txt").write_text("abd")  # same size, other bytes
    capfd.readouterr()
    redo = run(graph(), jobs=1, progress=False)
    assert redo.computed == 1 and (folder / "d.txt").read_text() == "abc"
    assert "is not the file it computed" in capfd.readouterr().err
    (folder / "d.txt").unlink()
    assert run(graph(), jobs=1, progress=False).computed == 1
    assert (folder / "calls").read_text() == "xxx"


def adopt_text(spec, folder):
    text = Path(folder, spec["name"]).read_text()
    return {"bytes": len(text)} if text == spec["text"] else None


@task("tests.write_adoptable", "1", adopt=adopt_text)
def write_adoptable(spec: dict, folder: str) -> dict:
    return write(spec, folder)


def test_an_existing_output_without_entry_is_adopted_only_if_it_checks_out(tmp_path):
    (tmp_path / "good.txt").write_text("abc")
    (tmp_path / "bad.txt").write_text("xyz")
    graph = [Task(write_adoptable, {"name": n, "text": "abc"}, cache=tmp_path / "cache",
                  outputs=(tmp_path / n,), args={"folder": str(tmp_path)})
             for n in ("good.txt", "bad.txt")]
    out = run(graph, jobs=1, progress=False)
    assert (out.cached, out.computed) == (1, 1) and (tmp_path / "bad.txt").read_text() == "abc"
    assert run(graph, jobs=1, progress=False).cached == 2


@pytest.mark.subprocess  # a local pool of 2
def test_driver_tasks_failures_and_skipped_dependents(tmp_path):
    seen = []
    ok = Task(add, {"x": 1})
    bad = Task(sim, {"seed": 1, "fail": True})
    after_bad = Task(lambda spec, inputs: seen.append("ran"), after=(bad,), on_driver=True,
                     label="after bad")
    after_ok = Task(lambda spec, inputs: seen.append(inputs[0]["x"]) or "kept", after=(ok,),
                    on_driver=True)
    out = run([ok, bad, after_bad, after_ok], jobs=2, progress=False)
    assert seen == [1] and out.results[3] == "kept"  # a driver task's result is kept as is
    assert [f.index for f in out.failures] == [1, 2]
    assert out.failures[1].error.startswith("not run:") and out.results[2] is None


def test_longest_chains_start_first(tmp_path):
    order = []

    @task("tests.log_order", "1")
    def logged(spec, inputs=None):
        order.append(spec["name"])
        return {}

    short = Task(logged, {"name": "short"}, cost=1)
    long = Task(logged, {"name": "long"}, cost=5)
    feeds = Task(logged, {"name": "feeds a long chain"}, cost=1)
    chain = Task(logged, {"name": "chain"}, cost=10, after=(feeds,))
    run([short, long, feeds, chain], jobs=1, progress=False)
    assert order == ["feeds a long chain", "chain", "long", "short"]


def test_the_account_sums_what_tasks_record():
    out = run([Task(work, {"k": k}, group="g") for k in (1, 2)], jobs=1, progress=False)
    g = out.account.groups["g"]
    assert (g.computed, g.kernel_s, g.slot_steps, g.unreported) == (2, 3.0, 30, 1)
    assert g.compile_s == 1.5  # compiling is counted apart from the kernels' seconds
    assert any("compute account" in line and "(compiling them 1.5 CPU-s more)" in line
               for line in out.account.lines())
    timeline = out.account.timeline_records()
    assert [r["group"] for r in timeline] == ["g", "g"]
    assert all(0 <= r["start"] <= r["end"] and r["cpu_s"] >= 0 for r in timeline)


@task("tests.work", "1")
def work(spec):
    record_work(float(spec["k"]), 10 * spec["k"] if spec["k"] == 1 else None,
                compile_s=0.5 * spec["k"])
    record_work(0.0, 20) if spec["k"] == 2 else None
    return {}
