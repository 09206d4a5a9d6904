"""The dataset of record: one MCAP file per training run, written while it trains.

``record_run(cfg, out_dir)`` trains one run (:func:`replication.train.train`) and writes
``<out_dir>/<run>.mcap`` (zstd chunks, protobuf schemas of :mod:`replication.schema` embedded),
readable by any MCAP tool, Foxglove or ``rerun mcap convert`` without this package, and by
:mod:`replication.storage.reader`.

File layout
-----------
Header profile ``replication``, library ``replication-<version>``. Times are derived from the
episode index, never the wall clock: ``log_time = publish_time = episode x 1e9 ns`` (one second
per episode).

=====================  ===========================  ==============================================
channel                schema                       one message per
=====================  ===========================  ==============================================
``/episode``           ``replication.Episode``      training episode (sequence = episode index);
                                                    step arrays per ``log_steps``
``/episode_summary``   ``replication.EpisodeSummaries``  block of <= 1000 consecutive episodes
                                                    (summary fields only, for fast reading)
``/evaluation``        ``replication.Evaluation``   greedy rollout of the Q-table after
                                                    ``train_episode`` episodes along fixed eave
                                                    path ``path`` (every ``eval_every`` episodes)
=====================  ===========================  ==============================================

Metadata record ``run``: ``format``, ``format_version``, ``config`` (resolved RunConfig JSON),
``seed``, ``experiment``, ``run``, ``n_slots``, ``episodes``, ``log_steps``, ``segment_episodes``,
``snapshot_every``, ``replication_version``, ``git_commit``, ``python``, ``numpy``, ``numba``,
``mcap``, ``protobuf``, ``zstandard``. Metadata record ``result`` (written last): ``episodes``,
``steps``, ``final_window``, ``mean_return``, ``landing_rate``, ``avg_secrecy_rate``,
``mean_landing_slot`` (``repr`` of floats). Attachments: ``qtable/final.npy`` and snapshots
``qtable/episode-<E:07d>.npy`` (Q after E episodes, every ``snapshot_every`` episodes; none for the
time-aware Q); a Q-table larger than 8 MiB is stored zstd-compressed as ``*.npy.zst``.

Writing order and resuming
--------------------------
Episodes are grouped in segments of ``segment_episodes`` (10,000 rounded to a multiple of the
evaluation cadence). At the end of a segment the writer closes its MCAP chunk, then writes the
segment's summary blocks and its evaluations in chunks of their own (so readers of summaries and
evaluations never decompress step arrays), a Q snapshot if due, and finally a checkpoint.

The MCAP is written to ``<out_dir>/.<run>.partial/<run>.mcap`` and renamed to the final path only
when complete, so an interrupted run (Ctrl-C, SIGKILL) never leaves a file there. The checkpoint
(``.<run>.partial/checkpoint.pkl``, written atomically after an fsync of the MCAP) holds the
training state (:class:`~replication.train.TrainState`: Q, generator state, episode, ξ), the
summaries so far, the byte length and CRC-32 of the MCAP written so far and the MCAP writer's
bookkeeping. ``resume=True`` checks the prefix against the CRC, cuts the file back to it and
continues. The writer is deterministic in its calls, so the finished file is byte-identical to
that of an uninterrupted run; same config and seed give the same bytes (the ``git_commit``
metadata aside, which ``REPLICATION_GIT_COMMIT`` can pin).

Speed
-----
The numba encoder (:mod:`replication.wire`) turns each training chunk into complete MCAP Message
records in one buffer; :func:`.bulk.add_records` appends them to the ``mcap`` writer a chunk at a
time with the writer's own bookkeeping (byte-identical to one ``Writer.add_message`` per
message).
``benchmarks/bench_logging.py`` measures a paper-scale run.

The checkpoint and the bulk path (:mod:`.bulk`) use private attributes of
``mcap.writer.Writer`` (mcap 1.6); a checkpoint records the mcap version and is refused by
another one, and :func:`.bulk.add_records` falls back to ``add_message`` if the attributes are
missing.

Modules: :mod:`.recorder` (the callbacks and segments), :mod:`.checkpoint` (resume),
:mod:`.metadata` (the ``run`` record), :mod:`.format` (names and constants).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from ..config import RunConfig
from ..errors import OutputExistsError
from ..learning.train import final_metrics, train
from ..model.mdp import build_tables
from .atomic import check_writable
from .checkpoint import TrackedFile, load_checkpoint, open_partial_prefix
from .format import parse_log_steps
from .metadata import metre_tables
from .recorder import Recorder
from .recording import write_run_recording


def mcap_path(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{cfg.experiment.run}.mcap"


def partial_dir(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f".{cfg.experiment.run}.partial"


def record_run(cfg: RunConfig, out_dir: str | Path, *, log_steps: str = "all",
               force: bool = False, resume: bool = False, progress: bool = False,
               rrd_every: int | None = None, rrd: bool = True, _bulk: bool = True) -> dict:
    """Train one run and write its MCAP dataset ``<out_dir>/<run>.mcap`` (and, with ``rrd``,
    its default Rerun recording ``<run>.rrd``, :mod:`.recording`).

    ``force`` replaces existing outputs and discards a leftover interrupted run; ``resume``
    continues an interrupted run from its last checkpoint (from scratch if there is none).
    Returns :func:`replication.learning.train.final_metrics` plus ``steps``, ``wall_s``,
    ``kernel_s``, ``encode_s`` / ``write_s`` (time encoding messages / in MCAP writes), ``path``
    and ``rrd`` (path or None). ``_bulk=False`` writes every message through
    ``Writer.add_message`` (slow; for the equivalence test of :func:`.bulk.add_records`). With ``force``, a stale ``<run>.rrd`` of the replaced run is removed when no
    new one is written.
    """
    t0 = time.perf_counter()
    parse_log_steps(log_steps)
    tables = build_tables(cfg)
    metre_tables(cfg, tables)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputExistsError(f"{out_dir} exists and is not a folder")
    final = mcap_path(cfg, out_dir)
    check_writable(final, force)
    rrd_path = final.with_suffix(".rrd") if rrd else None
    if rrd_path is not None:
        check_writable(rrd_path, force)
    part = partial_dir(cfg, out_dir)
    ck = None
    if part.exists():
        if resume:
            ck = load_checkpoint(part, cfg, log_steps)
        elif not force:
            raise OutputExistsError(f"{part} holds an interrupted run (use --resume to continue "
                                    "it or --force to start over)")
        if ck is None:
            shutil.rmtree(part)
    part.mkdir(parents=True, exist_ok=True)
    part_mcap = part / final.name
    if ck is None:
        f = open(part_mcap, "wb")
        stream = TrackedFile(f)
    else:
        f = open_partial_prefix(part_mcap, ck["offset"], ck["crc"])
        stream = TrackedFile(f, ck["offset"], ck["crc"])
    rec = Recorder(cfg, tables, log_steps, stream, part, _bulk)
    try:
        if ck is None:
            rec.start()
            state = None
        else:
            state = rec.restore(ck)
            del ck
        result = train(cfg, on_chunk=rec.on_chunk, on_eval=rec.on_eval, state=state,
                       progress=progress, keep_summary=False)
        summary = rec.summary_frame()
        metrics = final_metrics(summary)
        steps = int(summary["steps"].sum())
        rec.finish(result.q, metrics, steps)
    finally:
        f.close()
    os.replace(part_mcap, final)
    shutil.rmtree(part, ignore_errors=True)
    stale = final.with_suffix(".rrd")
    if force and rrd_path is None and stale.exists():
        stale.unlink()
    out = {**metrics, "steps": steps, "kernel_s": result.kernel_s, "encode_s": rec.encode_s,
           "write_s": rec.write_s, "path": str(final), "rrd": None}
    if rrd_path is not None:
        if rrd_every is None:
            write_run_recording(final, rrd_path)
        else:
            write_run_recording(final, rrd_path, every=rrd_every)
        out["rrd"] = str(rrd_path)
    out["wall_s"] = time.perf_counter() - t0
    return out
