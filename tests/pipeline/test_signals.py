"""SIGTERM and SIGKILL of ``replication sweep`` with a local process pool: on SIGTERM the
workers are stopped and the exit status is 143; on SIGKILL of the parent its workers exit by
themselves, so nothing is left holding the output pipe (``| tee`` returns). Every process the
test's sweep started is found by a tag in its environment (inherited by the pool's workers and
the resource tracker), whatever its parent is now. Waits poll an observable state with a
generous bound; nothing depends on a fixed duration."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
import uuid
from pathlib import Path

import pytest

#: the small scenario's [scenario] fields (tests/small_scenario.toml; the fixture small_scenario
#: holds the same, but these specs are built at import time)
SMALL_SCENARIO = tomllib.loads((Path(__file__).parents[1] / "small_scenario.toml").read_text())


pytestmark = pytest.mark.subprocess

BOUND = 90.0  # s: a bound on waiting for a state on a loaded machine

SPEC = f"""
description = "long"
seeds = [0, 1, 2, 3]
episodes = 3000000
paths = 5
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
key = "scenario.flight_time_s"
levels = [40]
"""


def _tagged(tag: str) -> list[int]:
    """Pids of the live processes whose environment holds ``tag``."""
    needle = f"REPLICATION_TEST_TAG={tag}".encode()
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                env = f.read()
            with open(f"/proc/{d}/stat", "rb") as f:
                state = f.read().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue
        if needle in env.split(b"\0") and state != b"Z":
            found.append(int(d))
    return found


def _until(cond, what):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > BOUND:
            raise AssertionError(f"gave up waiting for {what} after {BOUND} s")
        time.sleep(0.1)


def _start(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    tag = uuid.uuid4().hex
    env = {**os.environ, "REPLICATION_TEST_TAG": tag}
    proc = subprocess.Popen([sys.executable, "-m", "replication", "sweep", str(spec), "--out",
                             str(tmp_path / "out"), "--jobs", "2", "--no-progress",
                             "--no-figures"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            stdin=subprocess.DEVNULL)
    # the driver and two workers (and the resource tracker)
    _until(lambda: len(_tagged(tag)) >= 3 or proc.poll() is not None, "the pool's workers")
    assert proc.poll() is None, proc.stderr.read().decode()
    return proc, tag


def _drain(proc):
    """Read stdout and stderr to their end in threads (the pipes close when every process
    holding them has exited); the texts in a dict when done."""
    got = {}

    def read(name, stream):
        got[name] = stream.read().decode(errors="replace")

    threads = [threading.Thread(target=read, args=(n, s), daemon=True)
               for n, s in (("out", proc.stdout), ("err", proc.stderr))]
    for t in threads:
        t.start()
    return got, threads


def test_sigterm_stops_the_workers_and_exits_143(tmp_path):
    proc, tag = _start(tmp_path)
    got, threads = _drain(proc)
    proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(BOUND)
    finally:
        if proc.poll() is None:
            proc.kill()
    try:
        _until(lambda: not _tagged(tag), "every process of the sweep to exit")
    finally:
        for pid in _tagged(tag):
            os.kill(pid, signal.SIGKILL)
    for t in threads:
        t.join(BOUND)
    assert code == 143, got
    assert "Traceback" not in got.get("err", ""), got


def test_sigkill_of_the_parent_leaves_no_worker_holding_the_pipe(tmp_path):
    proc, tag = _start(tmp_path)
    got, threads = _drain(proc)
    proc.kill()
    proc.wait(BOUND)
    try:
        _until(lambda: not _tagged(tag), "the orphaned workers to exit")
    finally:
        for pid in _tagged(tag):  # do not leave them behind if the test fails
            os.kill(pid, signal.SIGKILL)
    for t in threads:
        t.join(BOUND)
        assert not t.is_alive(), "a process still holds the sweep's output pipe"
