"""Checkpoints of an interrupted run: the tracked partial MCAP, its CRC-checked prefix and the
state needed to continue it (see :mod:`.writer`, "Writing order and resuming")."""

from __future__ import annotations

import json
import os
import pickle
import time
import zlib
from pathlib import Path

import mcap

from ..config import RunConfig
from ..errors import DatasetError
from .atomic import atomic_open

CHECKPOINT_FORMAT = 1
CHECKPOINT_NAME = "checkpoint.pkl"
#: Test hook: when this environment variable names a file, the writer creates it after each
#: checkpoint and waits while it exists, so a test can interrupt a run at a known state.
HOLD_ENV = "REPLICATION_TEST_HOLD_AFTER_CHECKPOINT"


class TrackedFile:
    """Write-side file wrapper keeping the byte count and CRC-32 of everything written."""

    def __init__(self, f, pos: int = 0, crc: int = 0):
        self.f, self.pos, self.crc = f, pos, crc

    def write(self, data) -> int:
        self.crc = zlib.crc32(data, self.crc)
        self.pos += len(data)
        return self.f.write(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        self.f.flush()

    def sync(self) -> None:
        self.f.flush()
        os.fsync(self.f.fileno())


def save_checkpoint(part: Path, ck: dict) -> None:
    """Write the checkpoint ``ck`` atomically into the partial folder ``part``."""
    with atomic_open(part / CHECKPOINT_NAME) as f:
        pickle.dump({"checkpoint_format": CHECKPOINT_FORMAT, "mcap": mcap.__version__, **ck}, f,
                    protocol=5)
    hold = os.environ.get(HOLD_ENV)
    if hold:  # tests only: signal the checkpoint and wait to be interrupted (or released)
        Path(hold).write_text(f"{os.getpid()}\n")
        while Path(hold).exists():
            time.sleep(0.01)


def load_checkpoint(part: Path, cfg: RunConfig, log_steps: str) -> dict | None:
    path = part / CHECKPOINT_NAME
    if not path.exists():
        return None
    try:
        with open(path, "rb") as f:
            ck = pickle.load(f)
        ok = isinstance(ck, dict) and ck.get("checkpoint_format") == CHECKPOINT_FORMAT
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means a corrupt file
        raise DatasetError(f"{path}: corrupt checkpoint ({type(exc).__name__}); "
                           "use --force to start over") from None
    if not ok:
        raise DatasetError(f"{path}: not a checkpoint of this format; use --force to start over")
    if ck["config"] != cfg.to_json():
        old, new = json.loads(ck["config"]), cfg.to_dict()
        diff = [f"{s}.{k}" for s in new for k in new[s] if old.get(s, {}).get(k) != new[s][k]]
        raise DatasetError(f"{path}: checkpoint was written with a different config "
                           f"({', '.join(diff) or 'unknown field'}); use --force to start over")
    if ck["log_steps"] != log_steps:
        raise DatasetError(f"{path}: checkpoint was written with log_steps={ck['log_steps']}, "
                           f"not {log_steps}; use --force to start over")
    if ck["mcap"] != mcap.__version__:
        raise DatasetError(f"{path}: checkpoint was written with mcap {ck['mcap']}, this is "
                           f"{mcap.__version__}; use --force to start over")
    return ck


def open_partial_prefix(path: Path, offset: int, crc: int):
    """Open the partial MCAP, check its first ``offset`` bytes against ``crc``, cut the rest."""
    if not path.exists() or path.stat().st_size < offset:
        raise DatasetError(f"{path}: partial MCAP is shorter than its checkpoint; "
                           "use --force to start over")
    f = open(path, "r+b")
    c, left = 0, offset
    while left:
        block = f.read(min(left, 1 << 22))
        c = zlib.crc32(block, c)
        left -= len(block)
    if c != crc:
        f.close()
        raise DatasetError(f"{path}: partial MCAP does not match its checkpoint (CRC); "
                           "use --force to start over")
    f.truncate(offset)
    f.seek(offset)
    return f
