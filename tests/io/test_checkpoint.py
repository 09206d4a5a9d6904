"""Atomic output and resuming: a run killed with SIGKILL (the ``replication train`` CLI in a
subprocess) or interrupted leaves no file at the final path, and ``--resume`` finishes it with
bytes identical to an uninterrupted run. Existing outputs are never overwritten silently."""

from __future__ import annotations

import hashlib
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w

from replication import data
from replication.io.dataset import write as dataset
from replication.errors import DatasetError
from replication.io.dataset.checkpoint import CHECKPOINT_NAME
from replication.errors import OutputExistsError


@pytest.fixture(scope="module")
def long_cfg(small_config):
    """12 segments of 10,000 episodes in the small scenario: a few seconds in a subprocess."""
    return small_config(120_000, experiment={"eval_every": 1000})


@pytest.fixture(scope="module")
def short_cfg(small_config):
    """25,000 episodes: three segments, the last one partial."""
    return small_config(25_000, experiment={"eval_every": 1000})


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_toml(cfg, path: Path) -> Path:
    path.write_text(tomli_w.dumps(cfg.to_dict()))
    return path


def train_args(config: Path, out: Path, *extra) -> list[str]:
    return ["train", "--config", str(config), "--out", str(out), "--no-rrd", "--no-progress",
            *extra]


def cli(config: Path, out: Path, *extra, timeout=300) -> subprocess.CompletedProcess:
    """``python -m replication train ...``"""
    return subprocess.run([sys.executable, "-m", "replication", *train_args(config, out, *extra)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, long_cfg, short_cfg):
    """``reference("long")`` / ``reference("short")``: the sha256 of an uninterrupted run of
    long_cfg / short_cfg, written in-process when first asked for."""
    out = tmp_path_factory.mktemp("reference")
    refs = {}

    def sha(name: str) -> str:
        if name not in refs:
            dataset.record_run({"long": long_cfg, "short": short_cfg}[name], out / name,
                               rrd=False)
            refs[name] = sha256(out / name / "run.mcap")
        return refs[name]

    return sha


#: ``python -c HELD_CLI <hold> train ...``: the CLI, with the recorder's checkpoint call wrapped
#: so that after each checkpoint it creates the file ``<hold>`` and waits while it exists (the
#: test hook lives here, not in the package).
HELD_CLI = r"""
import os, sys, time
from pathlib import Path
from replication.cli import main
from replication.io.dataset import recorder

hold = Path(sys.argv.pop(1))
save = recorder.save_checkpoint

def save_and_hold(*args, **kwargs):
    save(*args, **kwargs)
    hold.write_text(f"{os.getpid()}\n")
    while hold.exists():
        time.sleep(0.01)

recorder.save_checkpoint = save_and_hold
sys.exit(main(sys.argv[1:]))
"""


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_and_wait_for_checkpoint(args, part: Path, hold: Path, sig: int) -> subprocess.Popen:
    """Start the CLI with ``args``, held after its first checkpoint (:data:`HELD_CLI`), wait for
    that observable state, then send ``sig``: no race with a run that finishes first, however
    busy the machine."""
    cmd = [sys.executable, "-c", HELD_CLI, str(hold), *args]
    # A shell starts background jobs with SIGINT ignored, and an ignored signal stays ignored
    # across exec (Python then installs no KeyboardInterrupt handler): give the run the
    # default disposition, as a terminal would.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    deadline = time.monotonic() + 300
    while not hold.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no checkpoint within 300 s"
        time.sleep(0.01)
    assert (part / CHECKPOINT_NAME).exists()
    proc.send_signal(sig)
    proc.communicate(timeout=120)
    hold.unlink(missing_ok=True)
    return proc


@pytest.mark.subprocess
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_subprocess_resumes_byte_identical(tmp_path, reference, long_cfg, sig):
    config = write_toml(long_cfg, tmp_path / "long.toml")
    out = tmp_path / "out"
    final = out / "run.mcap"
    part = dataset.partial_dir(long_cfg, out)
    proc = _start_and_wait_for_checkpoint(train_args(config, out), part, tmp_path / "held", sig)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, proc.stderr
    assert not final.exists()  # nothing at the final path
    assert (part / CHECKPOINT_NAME).exists() and (part / "run.mcap").exists()
    # without --resume the leftover run is not silently discarded
    again = cli(config, out)
    assert again.returncode == 2 and "--resume" in again.stderr
    assert len(again.stderr.splitlines()) == 1
    # --resume finishes it, byte-identical to the uninterrupted run
    done = cli(config, out, "--resume", "--json")
    assert done.returncode == 0, done.stderr
    assert sha256(final) == reference("long")
    assert not part.exists()
    assert [p.name for p in out.iterdir()] == ["run.mcap"]


@pytest.mark.parametrize("stop_at", [5_000, 10_000, 17_000, 24_000])
def test_interrupt_anywhere_then_resume(tmp_path, reference, short_cfg, interrupt_at, stop_at):
    """Interrupted before the first checkpoint, right after one, mid-segment, near the end."""
    interrupt_at(stop_at)
    with pytest.raises(KeyboardInterrupt):
        dataset.record_run(short_cfg, tmp_path, rrd=False)
    assert not (tmp_path / "run.mcap").exists()
    interrupt_at(None)
    result = dataset.record_run(short_cfg, tmp_path, rrd=False, resume=True)
    assert sha256(tmp_path / "run.mcap") == reference("short")
    assert result["episodes"] == 25_000
    # the returned metrics cover the whole run, also the part trained before the interruption
    assert result["steps"] == data.run_info(tmp_path / "run.mcap")["result"]["steps"]


def test_resume_without_checkpoint_starts_over(tmp_path, reference, short_cfg):
    result = dataset.record_run(short_cfg, tmp_path, rrd=False, resume=True)
    assert sha256(Path(result["path"])) == reference("short")


@pytest.mark.subprocess
def test_resume_refuses_other_config_and_damaged_partials(tmp_path, short_cfg, interrupt_at):
    interrupt_at(12_000)
    with pytest.raises(KeyboardInterrupt):
        dataset.record_run(short_cfg, tmp_path, rrd=False)
    interrupt_at(None)
    part = dataset.partial_dir(short_cfg, tmp_path)
    # a different config (same run name) is refused, naming the differing field
    other = short_cfg.replace(learning={"alpha": 0.1})
    with pytest.raises(DatasetError, match="different config.*learning.alpha"):
        dataset.record_run(other, tmp_path, rrd=False, resume=True)
    with pytest.raises(DatasetError, match="log_steps"):
        dataset.record_run(short_cfg, tmp_path, rrd=False, resume=True, log_steps="none")
    # a damaged partial MCAP is refused (CRC of the checkpointed prefix)
    mcap = part / "run.mcap"
    raw = bytearray(mcap.read_bytes())
    raw[1000] ^= 0xFF
    mcap.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match="does not match its checkpoint"):
        dataset.record_run(short_cfg, tmp_path, rrd=False, resume=True)
    # via the CLI: exit 2, one line naming the file
    config = write_toml(short_cfg, tmp_path / "short.toml")
    proc = cli(config, tmp_path, "--resume")
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and str(mcap) in proc.stderr
    # --force discards it and starts over
    proc = cli(config, tmp_path, "--force")
    assert proc.returncode == 0, proc.stderr
    assert not part.exists() and (tmp_path / "run.mcap").exists()


def test_existing_output_not_overwritten_without_force(tmp_path, capsys, small_config):
    from replication.cli import main

    cfg = small_config(1200)
    config = write_toml(cfg, tmp_path / "c.toml")
    out = tmp_path / "out"
    args = ["train", "--config", str(config), "--out", str(out), "--no-rrd", "--no-progress"]
    assert main(args) == 0
    capsys.readouterr()
    before = sha256(out / "run.mcap")
    for extra in ([], ["--resume"], ["--seed", "3"]):
        assert main(args + extra) == 2, extra
        stdout, stderr = capsys.readouterr()
        assert "already exists" in stderr and len(stderr.splitlines()) == 1 and stdout == ""
        assert sha256(out / "run.mcap") == before
    assert main(args + ["--seed", "3", "--force"]) == 0
    assert data.load_config(out / "run.mcap").experiment.seed == 3
    assert not list(out.glob(".*"))  # no temporary files or partial folders left
    with pytest.raises(OutputExistsError):
        dataset.record_run(cfg, out, rrd=False)


def test_run_without_checkpoints_writes_the_same_bytes(tmp_path, reference, short_cfg,
                                                       monkeypatch):
    """``checkpoints=False`` (the tasks of ``make figures``): no checkpoint is saved, and the
    dataset is byte-identical to a run that saves one at every segment end."""
    from replication.io.dataset import recorder
    saved = []
    monkeypatch.setattr(recorder, "save_checkpoint", lambda *a, **k: saved.append(a))
    dataset.record_run(short_cfg, tmp_path, rrd=False, checkpoints=False)
    assert saved == []
    assert sha256(tmp_path / "run.mcap") == reference("short")
