"""Session-wide test environment, shared fixtures and the markers of ``make test-fast``.

Environment (set before collection, so that imports and subprocesses see it too):

* HOME and the XDG folders point at a temporary folder for the whole session: the ``rerun``
  CLI's analytics files and any other per-user state stay out of the real home directory.
* numba keeps its on-disk cache of compiled kernels where it is outside the tests: the
  package's ``__pycache__`` folders, or ``NUMBA_CACHE_DIR`` if set, or (read-only checkout) the
  user's cache folder, not the temporary HOME, so that a second run does not compile again.
* ``REPLICATION_GIT_COMMIT`` is pinned, so datasets written a few seconds apart compare equal
  even if someone commits in between (the git commit is part of every dataset's metadata).

Fixtures (request them by name; nothing here is imported by the test modules):

* ``small_scenario``: the 5 x 5-point, 40-slot scenario (a dict for ``RunConfig.replace``);
* ``small_config(episodes, **sections)``: a RunConfig of that scenario for fast runs;
* ``reference_run(cfg, snapshot_at=())``: everything the kernel produced for ``cfg``, in memory;
* ``fresh_python(code)``: ``code`` run in a new interpreter (a crash is a return code);
* ``run_cli(args)``: ``replication.cli.main(args)`` in-process, with its exit code and output;
* ``interrupt_at(E)``: the next ``record_run`` is interrupted at the chunk starting at episode E;
* ``quick_run``: ``replication figures --quick`` once per session.

Markers (registered in pyproject.toml; ``make test-fast`` deselects all three, ``make test``
runs everything): ``slow`` (long in-process runs: the QUICK pipeline, paper-scale training,
seconds-long cases whose code a faster case also runs; and cases that compile a learner
kernel no fast test needs, seconds each in a fresh clone: the fast suite keeps one case per
kernel family), ``subprocess`` (starts a fresh
interpreter: a CLI process, a crash-isolated reader, the web viewer, a local process pool),
``cluster`` (starts a Dask LocalCluster). A test that uses ``quick_run`` is marked
``slow``, one that uses ``fresh_python`` ``subprocess``, and one that uses a fixture named
``cluster`` ``cluster``, by :func:`pytest_collection_modifyitems`; other tests carry their
markers explicitly.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import settings

#: ``make test-fast`` passes ``--hypothesis-profile=fast``: the property-test modules then run a
#: tenth of the examples they name (their ``FAST`` flag; ``make test`` runs the full counts)
settings.register_profile("fast", max_examples=10)

REPO = Path(__file__).resolve().parents[1]

_SAVED: dict[str, str | None] = {}
_HOME: list[Path] = []

#: The small scenario of ``tests/small_scenario.toml`` (5 x 5 UAV points, 3 x 3 eave points, 40
#: slots) for fast end-to-end runs; tests read it through the ``small_scenario`` fixture, or,
#: where they build TOML at import time, from that file (never by importing conftest).
SMALL_SCENARIO = tomllib.loads((Path(__file__).parent / "small_scenario.toml").read_text())

@pytest.fixture(scope="session")
def small_sweep_spec() -> str:
    """A one-level sweep spec (SOLVER only, 200 episodes, 5 paths) on :data:`SMALL_SCENARIO`,
    as TOML text: a sweep that finishes in seconds."""
    sc = SMALL_SCENARIO
    return f"""
description = "small"
seeds = [0]
episodes = 200
paths = 5
path_seed = 7

[base.scenario]
plane_size_m = {sc['plane_size_m']}
uav_start_m = {list(sc['uav_start_m'])}
landing_m = {list(sc['landing_m'])}
eave_points = {sc['eave_points']}
eave_start_m = {list(sc['eave_start_m'])}
flight_time_s = {sc['flight_time_s']}

[learners.solver]
preset = "solver"

[factors.flight_time]
key = "scenario.flight_time_s"
levels = [40]
"""


#: fixture name -> the marker every test that uses it gets
MARK_BY_FIXTURE = {"quick_run": "slow", "fresh_python": "subprocess", "cluster": "cluster"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        for fixture, marker in MARK_BY_FIXTURE.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(marker)


def _user_numba_cache() -> str:
    """The folder numba caches compiled kernels in when the package's ``__pycache__`` folders
    are read-only (its user-wide cache): kept for the session, which otherwise would point numba
    at the temporary HOME and compile every kernel anew in every run."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "numba")


def pytest_configure(config):
    home = Path(tempfile.mkdtemp(prefix="replication-test-home-"))
    _HOME.append(home)
    values = {
        "HOME": str(home),
        "XDG_CONFIG_HOME": str(home / ".config"),
        "XDG_DATA_HOME": str(home / ".local" / "share"),
        "XDG_CACHE_HOME": str(home / ".cache"),
        "XDG_STATE_HOME": str(home / ".local" / "state"),
        "MPLCONFIGDIR": str(home / ".config" / "matplotlib"),
        "REPLICATION_GIT_COMMIT": "0000000000000000000000000000000000000000-tests",
    }
    if "NUMBA_CACHE_DIR" not in os.environ and not os.access(REPO / "replication", os.W_OK):
        values["NUMBA_CACHE_DIR"] = _user_numba_cache()
    for k, v in values.items():
        _SAVED[k] = os.environ.get(k)
        if v.startswith(str(home)):
            Path(v).mkdir(parents=True, exist_ok=True)
        os.environ[k] = v


def pytest_unconfigure(config):
    for k, v in _SAVED.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    for home in _HOME:
        shutil.rmtree(home, ignore_errors=True)


# ----------------------------------------------------------------------------- configs and runs
@pytest.fixture(scope="session")
def small_scenario() -> dict:
    """The small scenario's fields (5 x 5 UAV points on a 20 m plane, 3 x 3 eave points,
    40 slots): a copy of :data:`SMALL_SCENARIO`, one for the session (read it, do not change
    it)."""
    return {k: list(v) if isinstance(v, list) else v for k, v in SMALL_SCENARIO.items()}


def _small_config(episodes: int = 3000, **sections):
    from replication.config import RunConfig

    exp = {"eval_paths": 5, **sections.pop("experiment", {})}
    learning = {"episodes": episodes, **sections.pop("learning", {})}
    scenario = {**SMALL_SCENARIO, **sections.pop("scenario", {})}
    return RunConfig().replace(scenario=scenario, learning=learning, experiment=exp, **sections)


@pytest.fixture(scope="session")
def small_config():
    """``small_config(episodes=3000, **sections)``: the small scenario with ``episodes`` episodes
    and 5 evaluation paths; ``sections`` (e.g. ``experiment={"seed": 3}``) override further
    fields."""
    return _small_config


def _reference_run(cfg, snapshot_at=()):
    import numpy as np

    from replication.learning.train import train
    from replication.model import mobility
    from replication.model.mdp import build_tables

    tables = build_tables(cfg)
    parts: dict[str, list] = {}
    snaps = {}

    def on_chunk(chunk, state):
        for k in ("uav", "eave", "action", "reward", "secrecy_rate", "xi", "episode_return",
                  "avg_secrecy_rate", "landed", "landing_slot", "steps"):
            attr = "n_decisions" if k == "steps" else k  # the dataset's column name
            parts.setdefault(k, []).append(np.array(getattr(chunk, attr)))
        if state.episode in snapshot_at:
            snaps[state.episode] = state.q.copy()

    evals = {}
    result = train(cfg, on_chunk=on_chunk, on_eval=lambda e, ro: evals.__setitem__(e, ro))
    ref = {k: np.concatenate(v) for k, v in parts.items()}
    ux, uy = tables.uav.xy(ref["uav"])
    eaves = mobility.split(tables, ref["eave"])  # (e,) or, for two eaves, (e1, e2)
    ex, ey = tables.eave.xy(eaves[0])
    ref.update(uav_x=ux, uav_y=uy, eave_x=ex, eave_y=ey)
    if len(eaves) == 2:
        ref["eave2_x"], ref["eave2_y"] = tables.eave.xy(eaves[1])
    return {"steps": ref, "summary": result.summary, "evals": evals, "q": result.q,
            "snapshots": snaps, "tables": tables}


@pytest.fixture(scope="session")
def reference_run():
    """``reference_run(cfg, snapshot_at=())``: train ``cfg`` in memory and keep everything the
    kernel produced: per-episode arrays (positions in metres; with two eaves ``eave_x/y`` are
    eave 1's and ``eave2_x/y`` eave 2's), evaluations {episode: Rollouts},
    the final Q and Q copies after the episodes in ``snapshot_at``."""
    return _reference_run


@pytest.fixture
def interrupt_at(monkeypatch):
    """``interrupt_at(E)``: the next ``record_run`` raises KeyboardInterrupt when it receives
    the chunk starting at episode E (before writing it); ``interrupt_at(None)`` undoes it."""
    from replication.io.dataset.recorder import Recorder

    orig = Recorder.on_chunk

    def arm(first_episode):
        def on_chunk(self, chunk, state):
            if chunk.first_episode == first_episode:
                raise KeyboardInterrupt
            orig(self, chunk, state)

        monkeypatch.setattr(Recorder, "on_chunk", orig if first_episode is None else on_chunk)

    return arm


# ----------------------------------------------------------------------------- processes
@pytest.fixture(scope="session")
def fresh_python():
    """``fresh_python(code, timeout=120, env=None)``: run ``code`` (dedented) in a new interpreter
    at the repository root and return the CompletedProcess (text output): a segfault there is a
    return code, not a dead suite, and the child's memory and file counters are its own."""

    def run(code: str, timeout: float = 120, env: dict | None = None):
        return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                              text=True, timeout=timeout, cwd=REPO, env=env)

    return run


@dataclass
class CliResult:
    """What ``replication.cli.main`` returned and printed."""

    code: int
    out: str
    err: str

    @property
    def error(self) -> str:
        """stderr's only line, which must be ``replication: error: ...``."""
        lines = self.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("replication: error: "), self.err
        return lines[0]


@pytest.fixture
def run_cli(capsys):
    """``run_cli(args)``: ``replication.cli.main(args)`` in this process; a :class:`CliResult`
    with the exit code, stdout and stderr of that call."""
    from replication import cli

    def run(args) -> CliResult:
        code = cli.main([str(a) for a in args])
        out, err = capsys.readouterr()
        return CliResult(code, out, err)

    return run


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """`replication figures --quick` into a temporary folder, run twice (the second time without
    notebooks): (data, out, first, second); ``first.report`` holds the first report's bytes."""
    base = tmp_path_factory.mktemp("quick")
    data, out = base / "data", base / "out"
    cmd = [sys.executable, "-m", "replication", "figures", "--quick", "--data", str(data),
           "--out", str(out), "--jobs", "2"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    first.report = (out / "REPLICATION.md").read_bytes()
    second = subprocess.run(cmd + ["--no-notebooks"], capture_output=True, text=True,
                            timeout=300)
    return data, out, first, second
