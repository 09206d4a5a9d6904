"""The dataset of record: one MCAP file per training run, written while it trains.

``record_run(cfg, out_dir)`` trains one run (:func:`replication.learning.train.train`) and
writes ``<out_dir>/<run>.mcap`` (zstd chunks, the protobuf schemas of :mod:`.schema` embedded),
readable by any MCAP tool, Foxglove or ``rerun mcap convert`` without this package, and by
:mod:`.read` (public as :mod:`replication.data`).

File layout
-----------
Header profile ``replication``, library ``replication-<version>``. Times are derived from the
episode index, never the wall clock: ``log_time = publish_time = episode x 1e9 ns`` (one second
per episode).

=====================  ===========================  ==============================================
channel                schema                       one message per
=====================  ===========================  ==============================================
``/episode``           ``replication.Episode``      training episode logged with its step arrays
                                                    (``log_steps``; sequence = episode index)
``/episode_summary``   ``replication.EpisodeSummaries``  block of <= 1000 consecutive episodes
                                                    (summary fields only, for fast reading)
``/evaluation``        ``replication.Evaluation``   greedy rollout of the Q-table after
                                                    ``train_episode`` episodes along the fixed
                                                    eave path of index ``path`` (every
                                                    ``eval_every`` episodes); step arrays unless
                                                    ``eval_steps`` = none
=====================  ===========================  ==============================================

This is format version 2 (``format_version``, :data:`.format.FORMAT_VERSION`; readers refuse
other versions but 3): an episode logged without step arrays has no ``/episode`` message (its
summary is in ``/episode_summary``).

Two eavesdroppers (``scenario.eave_count`` = 2, D35) make it format version 3
(:data:`.format.FORMAT_VERSION_TWO_EAVES`): the same channels, but ``/episode`` carries
``replication.EpisodeTwoEaves`` and ``/evaluation`` ``replication.EvaluationTwoEaves``, the
one-eave messages' fields 1..14 (``eave_x``, ``eave_y``: eave 1) plus ``eave2_x`` = 15,
``eave2_y`` = 16 (:mod:`.schema`); every channel's schema data is then the descriptor set of
both schema files. A one-eave run is written exactly as before (version 2, the first schema
file only), so its bytes do not change. Readers check that the version, the stored config's
``eave_count`` and each step channel's message agree, and refuse fields 15-16 in a one-eave
file. Whatever a file leaves out is replayed exactly on demand
(:mod:`.replay`): every episode and evaluation of every run is available.

Metadata record ``run`` (:func:`.metadata.run_metadata`): ``format``, ``format_version``,
``config`` (resolved RunConfig JSON), ``seed``, ``experiment``, ``run``, ``n_slots``,
``episodes``, ``log_steps``, ``eval_steps``, ``segment_episodes``, ``snapshot_every``,
``replication_version``, ``git_commit``, ``python``, ``numpy``, ``numba``, ``mcap``,
``protobuf``, ``zstandard``. Metadata record ``result`` (written last): ``episodes``, ``steps``,
``final_window``, ``mean_return``, ``landing_rate``, ``avg_secrecy_rate``,
``mean_landing_slot`` (``repr`` of floats). Attachments: ``config.json`` (written first, the
same bytes as the metadata ``config``: an attachment carries a CRC, a metadata record does not,
so readers verify the metadata copy against it), ``qtable/final.npy`` and snapshots
``qtable/episode-<E:07d>.npy`` (Q after E episodes, every ``snapshot_every`` episodes; none for
the time-aware Q, and none with ``eval_steps`` = none, whose replays start from episode 0); a
Q-table larger than 8 MiB is stored zstd-compressed as ``*.npy.zst``.

Writing order and resuming
--------------------------
Episodes are grouped in segments of ``segment_episodes`` (:func:`.recorder.segment_episodes`:
about 10,000, a multiple of the evaluation cadence). At the end of a segment the writer closes
its MCAP chunk, then writes the segment's summary blocks and its evaluations in chunks of their
own (so readers of summaries and evaluations never decompress step arrays), a Q snapshot if
due, and finally a checkpoint.

The MCAP is written to ``<out_dir>/.<run>.partial/<run>.mcap`` and renamed to the final path
only when complete, so an interrupted run (Ctrl-C, SIGKILL) never leaves a file there. The
checkpoint (``.<run>.partial/checkpoint.json`` + ``.npz``, :mod:`.checkpoint`, written
atomically after an fsync of the MCAP) holds the training state
(:class:`~replication.learning.train.TrainState`: Q, generator state, episode, ξ), the summaries
so far, the byte length, CRC-32 and SHA-256 of the MCAP written so far and the MCAP writer's
bookkeeping, all tied together by the checkpoint's binding (:mod:`.binding`). ``resume=True``
checks the checkpoint against the run's config and the prefix's bytes (reading only), then cuts
the file back to the prefix and continues; a partial folder left next to a finished file (a
kill after the final rename) is recognised and removed once the file is checked. The writer is deterministic in its calls, so the finished file is byte-identical to
that of an uninterrupted run; same config and seed give the same bytes (the ``git_commit``
metadata aside, which ``REPLICATION_GIT_COMMIT`` can pin).

Speed
-----
The numba encoder (:mod:`.codec`) turns each training chunk into complete MCAP Message records
in one buffer; :meth:`replication.io.mcap.writer.McapWriter.add_records` appends them a chunk at
a time. ``benchmarks/bench_logging.py`` measures a paper-scale run.

The MCAP bytes come from the project's own writer (:mod:`replication.io.mcap.writer`,
byte-identical to ``mcap.writer.Writer`` of mcap 1.6, as a test checks), whose bookkeeping is
plain JSON and arrays: a checkpoint (:mod:`.checkpoint`) holds no pickle.

Modules: :mod:`.recorder` (the callbacks and segments), :mod:`.checkpoint` (resume),
:mod:`.metadata` (the ``run`` record), :mod:`.format` (names and constants).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import time
from pathlib import Path

from replication.config import RunConfig
from replication.errors import DiskFull, OutputExistsError, UserError, os_error_text
from replication.io.dataset.checkpoint import (CHECKPOINT_NAME, TrackedFile, load_checkpoint,
                                               open_partial_prefix)
from replication.io.dataset.format import parse_eval_steps, parse_log_steps
from replication.io.dataset.metadata import load_config, metre_tables, run_info
from replication.io.dataset.read_episodes import load_episodes
from replication.io.dataset.recorder import Recorder, segment_episodes
from replication.io.files import RunLock, check_writable
from replication.io.rerun.recording import write_run_recording
from replication.learning.train import evaluation_paths, final_metrics, q_shape, train
from replication.model.mdp import build_tables


def mcap_path(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{cfg.experiment.run}.mcap"


def partial_dir(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f".{cfg.experiment.run}.partial"


def lock_path(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f".{cfg.experiment.run}.lock"


def _check_output_folder(out_dir: Path, final: Path, part: Path) -> None:
    """Refuse, before any training, outputs that cannot be written: a folder that is a file or
    cannot be created or written, a final path that is a folder, a name too long. Every
    OSError becomes one line naming the path and the reason."""
    try:
        _check_output_folder_raw(out_dir, final, part)
    except UserError:  # OutputExistsError is an OSError too
        raise
    except OSError as exc:
        raise UserError(f"cannot write the run into {out_dir}: {os_error_text(exc)}") from None


def _check_output_folder_raw(out_dir: Path, final: Path, part: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputExistsError(f"{out_dir} exists and is not a folder")
    for p in (final, final.with_suffix(".rrd")):
        if p.is_dir():
            raise OutputExistsError(f"{p} is a folder; remove it or choose another --out")
    if part.is_symlink():
        raise OutputExistsError(f"{part} is a symbolic link, not a partial run folder; "
                                "remove it")
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = out_dir / f".{final.stem}.probe-{os.getpid()}"
    with open(probe, "wb") as f:  # read-only folder or filesystem, /proc, name too long
        f.write(b"x")
    probe.unlink()


def _recording(final: Path, rrd_path: Path, rrd_every: int | None) -> None:
    if rrd_every is None:
        write_run_recording(final, rrd_path)
    else:
        write_run_recording(final, rrd_path, every=rrd_every)


def record_run(cfg: RunConfig, out_dir: str | Path, *, log_steps: str = "all",
               eval_steps: str = "all", force: bool = False, resume: bool = False,
               progress: bool = False,
               rrd_every: int | None = None, rrd: bool = True,
               checkpoints: bool = True) -> dict:
    """Train one run and write its MCAP dataset ``<out_dir>/<run>.mcap`` (and, with ``rrd``,
    its default Rerun recording ``<run>.rrd``, :mod:`replication.io.rerun.recording`).

    ``log_steps`` (all, none, every:K) chooses the training episodes stored with their per-slot
    arrays, ``eval_steps`` (all, none) whether the greedy evaluations are; the rest is replayed
    exactly when read (:mod:`.replay`).

    ``force`` replaces existing outputs and discards a leftover interrupted run; ``resume``
    continues an interrupted run from its last checkpoint (from scratch if there is none), or,
    when only the recording is missing, writes just the recording. The two exclude each other.
    The run holds :class:`replication.io.files.RunLock` throughout. A full disk keeps the last
    checkpoint. ``checkpoints=False`` writes none (each costs a hash, an ``.npz`` and two fsyncs
    per segment): for a caller that never resumes and starts over with ``force``, as the tasks
    of ``make figures`` do; the dataset's bytes are the same either way.
    Returns :func:`replication.learning.train.final_metrics` plus ``steps``, ``wall_s``,
    ``kernel_s``, ``compile_s`` (CPU-seconds compiling or loading the kernel, not in
    ``kernel_s``), ``encode_s`` / ``write_s`` (time encoding messages / in MCAP writes), ``path``
    and ``rrd`` (path or None). With ``force``, a stale ``<run>.rrd`` of the replaced run is
    removed when no new one is written.
    """
    if force and resume:
        raise UserError("--force and --resume exclude each other (--force discards an "
                        "interrupted run, --resume continues it)")
    t0 = time.perf_counter()
    parse_log_steps(log_steps)
    parse_eval_steps(eval_steps)
    tables = build_tables(cfg)
    metre_tables(cfg, tables)
    if cfg.experiment.eval_every:  # a pursuing eave has no fixed paths: refused before writing
        evaluation_paths(cfg, tables)
    out_dir = Path(out_dir)
    final = mcap_path(cfg, out_dir)
    part = partial_dir(cfg, out_dir)
    rrd_path = final.with_suffix(".rrd") if rrd else None
    _check_output_folder(out_dir, final, part)
    with RunLock(lock_path(cfg, out_dir)):
        if resume and final.exists() and part.is_dir() and not part.is_symlink() \
                and not (part / final.name).exists():
            _finished_run(cfg, final, part, log_steps, eval_steps)  # killed before the cleanup
            shutil.rmtree(part)
            if rrd_path is None or rrd_path.exists():
                return _result_of(final, None, t0)
        if resume and rrd_path is not None and final.exists() and not rrd_path.exists() \
                and not part.exists():
            return _finish_recording(cfg, final, rrd_path, rrd_every, t0)
        check_writable(final, force)
        if rrd_path is not None:
            check_writable(rrd_path, force)
        out = _train_and_write(cfg, tables, log_steps, eval_steps, final, part, force, resume,
                               progress, checkpoints)
        stale = final.with_suffix(".rrd")
        try:
            if force and rrd_path is None and stale.exists():
                stale.unlink()
            if rrd_path is not None:
                _recording(final, rrd_path, rrd_every)
                out["rrd"] = str(rrd_path)
        except UserError:  # OutputExistsError is an OSError too
            raise
        except OSError as exc:
            raise UserError(f"cannot write the Rerun recording: {os_error_text(exc)}; the "
                            f"dataset {final} is complete (add --resume to the same command "
                            "to write only the recording)") from None
    out["wall_s"] = time.perf_counter() - t0
    return out


def _finished_run(cfg, final: Path, part: Path, log_steps: str, eval_steps: str) -> None:
    """``final`` is the finished run of ``cfg`` (its partial folder ``part`` left behind by a
    kill after the final rename): same config, log_steps and eval_steps, a result record and
    every episode's summary readable (CRC-checked); else one line, and ``part`` is kept."""
    info = run_info(final)
    if load_config(final) != cfg or info.get("log_steps") != log_steps \
            or info.get("eval_steps") != eval_steps:
        raise OutputExistsError(f"{final} already exists with another config or log/eval "
                                f"steps, next to the interrupted run {part} (use --force to "
                                "replace both)")
    if "result" not in info or len(load_episodes(final, fields=["episode"])) \
            != cfg.learning.episodes:
        raise OutputExistsError(f"{final} is not a finished run, next to the interrupted run "
                                f"{part} (use --force to replace both)")


def _result_of(final: Path, rrd_path: Path | None, t0) -> dict:
    result = run_info(final).get("result", {})
    return {**result, "kernel_s": 0.0, "compile_s": 0.0, "encode_s": 0.0, "write_s": 0.0,
            "path": str(final),
            "rrd": None if rrd_path is None else str(rrd_path),
            "wall_s": time.perf_counter() - t0}


def _finish_recording(cfg, final: Path, rrd_path: Path, rrd_every, t0) -> dict:
    """``--resume`` after an interruption while the recording was written: write it only."""
    stored = load_config(final)
    if stored != cfg:
        raise OutputExistsError(f"{final} already exists with another config (use --force to "
                                "replace it)")
    try:
        _recording(final, rrd_path, rrd_every)
    except UserError:  # OutputExistsError is an OSError too
        raise
    except OSError as exc:
        raise UserError(f"cannot write the Rerun recording: {os_error_text(exc)}") from None
    return _result_of(final, rrd_path, t0)


def _train_and_write(cfg, tables, log_steps, eval_steps, final: Path, part: Path, force: bool,
                     resume: bool, progress: bool, checkpoints: bool) -> dict:
    try:
        return _train_and_write_raw(cfg, tables, log_steps, eval_steps, final, part, force,
                                    resume, progress, checkpoints)
    except UserError:  # OutputExistsError is an OSError too
        raise
    except OSError as exc:  # ENOSPC is DiskFull (a UserError) already
        raise UserError(f"cannot write the run: {os_error_text(exc)}") from None


def _train_and_write_raw(cfg, tables, log_steps, eval_steps, final: Path, part: Path,
                         force: bool, resume: bool, progress: bool,
                         checkpoints: bool) -> dict:
    seg = segment_episodes(cfg, tables)
    ck = None
    part_mcap = part / final.name
    if part.exists():
        if resume:  # every check reads only: a refused resume leaves the partial folder as it was
            ck = load_checkpoint(part, cfg, log_steps, q_shape(cfg, tables), seg, eval_steps,
                                 part_mcap)
        elif not force:
            raise OutputExistsError(f"{part} holds an interrupted run (use --resume to continue "
                                    "it or --force to start over)")
        if ck is None:
            shutil.rmtree(part)
    part.mkdir(parents=True, exist_ok=True)
    if ck is None:
        f = open(part_mcap, "wb")
        stream = TrackedFile(f)
    else:
        info = ck["info"]
        f = open_partial_prefix(part_mcap, info["offset"])
        stream = TrackedFile(f, info["offset"], info["crc"], ck["sha"])
    rec = Recorder(cfg, tables, log_steps, stream, part, eval_steps, checkpoints)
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
    except OSError as exc:
        f.close()
        if exc.errno == errno.ENOSPC:
            raise DiskFull(_free_after_disk_full(part, part_mcap)) from None
        raise
    finally:
        f.close()
    try:
        os.replace(part_mcap, final)
    except OSError as exc:  # e.g. a folder created at the final path during the training
        raise UserError(f"cannot move the finished dataset to {final} "
                        f"({exc.strerror or exc}); it is kept at {part_mcap}") from None
    shutil.rmtree(part, ignore_errors=True)
    return {**metrics, "steps": steps, "kernel_s": result.kernel_s,
            "compile_s": result.compile_s, "encode_s": rec.encode_s,
            "write_s": rec.write_s, "path": str(final), "rrd": None}


def _free_after_disk_full(part: Path, part_mcap: Path) -> str:
    """Cut the partial MCAP back to the last checkpoint (freeing what came after it) and say
    so; without a checkpoint, remove the partial run."""
    ck = part / CHECKPOINT_NAME
    try:
        offset = json.loads(ck.read_text())["offset"] if ck.exists() else None
    except (OSError, ValueError, KeyError, TypeError):
        offset = None
    for tmp in part.glob(".*.tmp-*"):
        tmp.unlink(missing_ok=True)
    if isinstance(offset, int) and part_mcap.exists():
        os.truncate(part_mcap, offset)
        return (f"no space left on the device while writing {part_mcap}; the last checkpoint "
                "is kept: free some space and add --resume to the same command")
    shutil.rmtree(part, ignore_errors=True)
    return (f"no space left on the device while writing {part_mcap} (before the first "
            "checkpoint; nothing was kept)")
