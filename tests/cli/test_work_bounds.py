"""Bounds on disk and total work, checked before anything starts: a training run whose dataset
would not fit the free disk (with a margin) is refused in one line with its estimate, before
its output folder exists; a sweep of more tasks or slot-steps than the stated limits is refused
before any task starts; ``--allow-large`` overrides both."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import pytest

from replication.limits import MAX_SLOT_STEPS, MAX_TASKS
from replication.documents import MAX_DOCUMENT_BYTES

#: the small scenario's [scenario] fields (tests/small_scenario.toml; the fixture small_scenario
#: holds the same, but these specs are built at import time)
SMALL_SCENARIO = tomllib.loads((Path(__file__).parents[1] / "small_scenario.toml").read_text())


def test_a_training_run_larger_than_the_disk_is_refused(run_cli, tmp_path):
    out = tmp_path / "run"
    res = run_cli(["train", "--episodes", "50000000", "--log-steps", "all", "--out", out,
                   "--no-progress"])
    assert res.code == 2, res.err
    line = res.error
    assert "GB" in line and "free" in line and "--allow-large" in line, line
    assert not out.exists()


def test_the_estimate_is_checked_against_the_free_disk(run_cli, tmp_path, monkeypatch,
                                                      small_scenario):
    """A small run on a disk with (pretended) 1 MB free is refused; the estimate is in the
    message; with --allow-large the check is skipped (the run then trains for real)."""
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage",
                        lambda p: usage._replace(free=1_000_000))
    cfg = tmp_path / "small.toml"
    cfg.write_text("[scenario]\n" + "".join(
        f"{k} = {list(v) if isinstance(v, (list, tuple)) else v}\n"
        for k, v in small_scenario.items()) + "[learning]\nepisodes = 2000\n"
        "[experiment]\neval_paths = 5\n")
    out = tmp_path / "run"
    res = run_cli(["train", "--config", cfg, "--out", out, "--no-progress", "--no-rrd"])
    assert res.code == 2 and "MB" in res.error and not out.exists(), res.err
    res = run_cli(["train", "--config", cfg, "--out", out, "--no-progress", "--no-rrd",
                   "--allow-large"])
    assert res.code == 0, res.err


def _spec(seeds: str, episodes: int = 300) -> str:
    s = SMALL_SCENARIO
    return (f'description = "big"\nseeds = {seeds}\nepisodes = {episodes}\npaths = 5\n'
            f"path_seed = 7\n[base.scenario]\n"
            + "".join(f"{k} = {list(v) if isinstance(v, (list, tuple)) else v}\n"
                      for k, v in s.items())
            + '[learners.solver]\npreset = "solver"\n'
            '[factors.flight_time]\nkey = "scenario.flight_time_s"\nlevels = [40]\n')


def test_a_sweep_of_150000_seeds_is_refused_before_any_task(run_cli, tmp_path):
    text = _spec("[" + ",".join(str(i) for i in range(150_000)) + "]")
    assert len(text.encode()) < MAX_DOCUMENT_BYTES
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    res = run_cli(["sweep", spec, "--out", out, "--no-progress", "--jobs", "1"])
    assert res.code == 2, res.err[-2000:]
    line = res.err.splitlines()[-1]
    assert "150001 tasks" in line and str(MAX_TASKS) in line, res.err[-2000:]
    assert "--allow-large" in line
    assert not (out / "cache").exists() or not any((out / "cache").iterdir())


def test_a_sweep_of_too_many_slot_steps_is_refused(run_cli, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(_spec(str(list(range(3000))), episodes=10_000_000))
    res = run_cli(["sweep", spec, "--out", tmp_path / "out", "--no-progress", "--jobs", "1"])
    assert res.code == 2, res.err[-2000:]
    line = res.err.splitlines()[-1]
    assert "slot-steps" in line and f"{MAX_SLOT_STEPS:.3g}" in line, line


def test_sweep_estimate_limits_are_stated():
    assert MAX_TASKS >= 1000 and MAX_SLOT_STEPS >= 1e10


@pytest.mark.parametrize("argv", [["sweep", "--help"], ["train", "--help"],
                                  ["figures", "--help"]])
def test_allow_large_is_documented(argv, capsys):
    from replication.cli import main

    with pytest.raises(SystemExit):
        main(argv)
    assert "--allow-large" in capsys.readouterr().out
