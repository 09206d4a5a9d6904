"""What a run file says about itself, written and read here side by side: the ``run``
metadata record (config, versions, git commit; :func:`run_metadata` / :func:`run_info`,
:func:`load_config`), the Q-table attachments (:func:`qtable_bytes` / :func:`load_qtable`), and
positions in whole metres (:func:`metre_tables`)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Annotated

import google.protobuf
import mcap
import msgspec
import numba
import numpy as np
import zstandard

from replication import __version__
from replication.config import RunConfig
from replication.errors import ConfigError
from replication.io.dataset.format import (COMPRESS_Q_BYTES, FORMAT, QTABLE_FINAL,
                                           QTABLE_PREFIX, format_version)
from replication.io.dataset.runfile import RunFile, open_run
from replication.io.mcap.reader import short_repr, why
from replication.validation import FLOAT_MAX, Finite, Meta, convert
from replication.model.mdp import N_ACTIONS, Tables, eave_grid, uav_grid
from replication.model.mobility import split


def metre_tables(cfg: RunConfig, tables: Tables) -> tuple[np.ndarray, ...]:
    """int32 x/y [m] by grid index, as the encoder (:mod:`.codec`) takes them: (UAV x, UAV y,
    eave x, eave y, eave 2 x, eave 2 y); positions are stored as whole metres. The eave tables
    are indexed by the tables' eave index: with two eaves (D35) the joint index e1 E + e2
    (:func:`replication.model.mobility.split`), eave x/y then being eave 1's; with one eave the
    eave 2 tables are empty."""
    out = []
    for name, grid in (("grid_spacing_m", tables.uav), ("eave_spacing_m", tables.eave)):
        xy = grid.xy(np.arange(grid.size))
        for c in xy:
            r = np.rint(c)
            if np.any(np.abs(c - r) > 1e-9):
                raise ConfigError(f"scenario.{name}: the MCAP dataset stores positions in whole "
                                  f"metres, but grid point {c[np.argmax(np.abs(c - r))]} m is not")
            out.append(r.astype(np.int32))
    if cfg.scenario.eave_count == 1:
        return (*out, np.zeros(0, np.int32), np.zeros(0, np.int32))
    e1, e2 = split(tables, np.arange(tables.n_eave))
    ex, ey = out[2], out[3]
    return (out[0], out[1], ex[e1], ey[e1], ex[e2], ey[e2])


def git_commit() -> str:
    """HEAD of the repository holding this package (``-dirty`` if tracked files changed), or
    ``unknown``; the environment variable ``REPLICATION_GIT_COMMIT`` overrides it (tests pin it
    so that commits made meanwhile do not change the bytes they compare)."""
    pinned = os.environ.get("REPLICATION_GIT_COMMIT")
    if pinned:
        return pinned
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10)
        commit = head.stdout.strip()
        return commit + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_metadata(cfg: RunConfig, log_steps: str, segment: int, snapshot: int,
                 eval_steps: str = "all") -> dict[str, str]:
    """The ``run`` metadata record (strings only; no wall clock). ``segment`` and ``snapshot``
    are the writer's checkpoint and Q-snapshot cadences."""
    return {
        "format": FORMAT,
        "format_version": format_version(cfg.scenario.eave_count),
        "config": cfg.to_json(),
        "seed": str(cfg.experiment.seed),
        "experiment": cfg.experiment.name,
        "run": cfg.experiment.run,
        "n_slots": str(cfg.scenario.n_slots),
        "episodes": str(cfg.learning.episodes),
        "log_steps": log_steps,
        "eval_steps": eval_steps,
        "segment_episodes": str(segment),
        "snapshot_every": str(snapshot),
        "replication_version": __version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "mcap": mcap.__version__,
        "protobuf": google.protobuf.__version__,
        "zstandard": zstandard.__version__,
    }


def qtable_bytes(q: np.ndarray) -> tuple[str, str, bytes]:
    """(name suffix, media type, data) of a Q-table attachment."""
    bio = io.BytesIO()
    np.save(bio, np.ascontiguousarray(q), allow_pickle=False)
    data = bio.getvalue()
    if len(data) > COMPRESS_Q_BYTES:
        return ".npy.zst", "application/zstd", zstandard.ZstdCompressor(level=3).compress(data)
    return ".npy", "application/x-npy", data


# ----------------------------------------------------------------------------- reading
def load_config(path: str | Path) -> RunConfig:
    """The resolved RunConfig stored in the run's metadata."""
    with open_run(path) as run:
        return run.config  # verified against its CRC-covered copy when the file was opened


def qtable_names(run: RunFile) -> dict[int | None, str]:
    """Attachment names of the stored Q-tables: ``{E: snapshot after E episodes, None: the
    final one}``."""
    out: dict[int | None, str] = {}
    for name in run.attachments():
        stem = name.removesuffix(".zst").removesuffix(".npy")
        if stem == QTABLE_FINAL:
            out[None] = name
        elif stem.startswith(QTABLE_PREFIX):
            with contextlib.suppress(ValueError):
                out[int(stem[len(QTABLE_PREFIX):])] = name
    return out


def q_shape_of(cfg: RunConfig) -> tuple[int, int, int, int]:
    """The Q-table shape of a config, without building the tables (the eave axis is the joint
    index of ``eave_count`` eaves, D36)."""
    s = cfg.scenario
    t = s.n_slots - 1 if cfg.learning.time_aware else 1
    return (t, uav_grid(s).size, eave_grid(s).size ** s.eave_count, N_ACTIONS)


def load_qtable(path: str | Path, episode: int | None = None) -> np.ndarray:
    """The final Q-table, or the snapshot taken after ``episode`` training episodes."""
    with open_run(path) as run:
        names = qtable_names(run)
        if episode is not None and episode == run.episodes:
            episode = None
        if episode not in names:
            snaps = sorted(k for k in names if k is not None)
            raise run.error(f"no Q-table snapshot after {episode} episodes "
                            f"(snapshots: {snaps or 'none'}; the final one: episode=None)")
        idx = run.attachments()[names[episode]]
        shape = q_shape_of(run.config)
        npy_bytes = 8 * int(np.prod(shape)) + 4096  # the array and a generous .npy header
        data = run.attachment(idx, npy_bytes + 4096)
        try:
            if idx.name.endswith(".zst"):
                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=npy_bytes)
            q = np.load(io.BytesIO(data), allow_pickle=False)
        except Exception as exc:  # noqa: BLE001
            raise run.error(f"corrupt attachment {idx.name} ({why(exc)})") from None
        if q.shape != shape or q.dtype != np.float64:
            raise run.error(f"attachment {idx.name} holds a {q.dtype} array of shape "
                            f"{q.shape}, not the run's Q-table {shape} float64")
        return q


def run_info(path: str | Path) -> dict:
    """Metadata of a run: the ``run`` record (``config`` parsed), the ``result`` record (floats
    parsed), header, message counts, snapshots and attachments."""
    with open_run(path) as run:
        info: dict = dict(run.meta)
        with contextlib.suppress(json.JSONDecodeError):
            info["config"] = json.loads(info["config"])
        for k in ("seed", "n_slots", "episodes", "segment_episodes", "snapshot_every"):
            with contextlib.suppress(KeyError, ValueError):
                info[k] = int(info[k])
        result = run.metadata("result")
        if result is not None:
            info["result"] = result_record(run, result)
        info["message_counts"] = _message_counts(run)
        info["profile"] = run.header.profile
        info["library"] = run.header.library
        info["attachments"] = sorted(run.attachments())
        info["qtable_snapshots"] = sorted(k for k in qtable_names(run) if k is not None)
        info["path"] = str(run.path)
    return info


class ResultRecord(msgspec.Struct, forbid_unknown_fields=True):
    """The ``result`` metadata record (:meth:`.recorder.Recorder.finish`), parsed."""

    episodes: Annotated[int, Meta(ge=1)]
    steps: Annotated[int, Meta(ge=0)]
    final_window: Annotated[int, Meta(ge=1)]
    mean_return: Finite
    landing_rate: Annotated[float, Meta(ge=0.0, le=1.0)]
    avg_secrecy_rate: Annotated[float, Meta(ge=0.0, le=FLOAT_MAX)]
    mean_landing_slot: float  #: NaN when no episode of the final window landed


def result_record(run: RunFile, record: dict[str, str]) -> dict:
    """The ``result`` record's numbers, validated (:class:`ResultRecord`; the episode counts
    agree with the run); a DatasetError naming the file and the key otherwise."""
    parsed = {}
    for k, text in record.items():
        try:
            parsed[k] = int(text) if text.lstrip("-").isdigit() and text.isascii() \
                else float(text)
        except ValueError:
            raise run.error(f"'result' metadata {short_repr(k)} is not a number: "
                            f"{short_repr(text)}") from None
    try:
        rec = convert(parsed, ResultRecord, where=str(run.path), root="'result' metadata")
    except ConfigError as exc:
        raise run.error(f"invalid 'result' metadata ({str(exc).split(': ', 1)[-1]})") from None
    slot = rec.mean_landing_slot
    if rec.episodes != run.episodes or rec.final_window > rec.episodes \
            or not (math.isnan(slot) or 0 <= slot <= run.n_slots):
        raise run.error("'result' metadata disagrees with the run (episodes, final window or "
                        "landing slot out of range)")
    return {k: getattr(rec, k) for k in rec.__struct_fields__}


def _message_counts(run: RunFile) -> dict[str, int]:
    """Messages per topic, from the summary's Statistics record."""
    st = run.summary.statistics
    counts = {}
    if st is not None:
        for cid, n in st.channel_message_counts.items():
            ch = run.summary.channels.get(cid)
            if ch is not None:
                counts[ch.topic] = n
    return counts
