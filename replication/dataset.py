"""The dataset of record: one MCAP file per training run, written while it trains.

``record_run(cfg, out_dir)`` trains one run (:func:`replication.train.train`) and writes
``<out_dir>/<run>.mcap`` (zstd chunks, protobuf schemas of :mod:`replication.schema` embedded),
readable by any MCAP tool, Foxglove or ``rerun mcap convert`` without this package, and by
:mod:`replication.data`.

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
records in one buffer; :func:`add_records` appends them to the ``mcap`` writer a chunk at a
time with the writer's own bookkeeping (byte-identical to one ``Writer.add_message`` per
message). Optionally (:data:`WRITER_THREAD`) all writer calls run in one writer thread, so zstd
compression overlaps training; the bytes are the same either way.
``benchmarks/bench_logging.py`` measures a paper-scale run.

The checkpoint and the bulk path use private attributes of ``mcap.writer.Writer`` (mcap 1.6);
a checkpoint records the mcap version and is refused by another one, and :func:`add_records`
falls back to ``add_message`` if the attributes are missing.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pickle
import platform
import queue
import shutil
import subprocess
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__, schema, wire
from .config import ConfigError, RunConfig
from .data import DatasetError
from .mdp import Tables, build_tables
from .storage import OutputExistsError, atomic_open, check_writable
from .train import (SUMMARY_FIELDS, EpisodeChunk, Rollouts, TrainState, final_metrics, q_shape,
                    train)

FORMAT = "replication-run"
FORMAT_VERSION = "1"
PROFILE = "replication"
LIBRARY = f"replication-{__version__}"
TOPIC_EPISODE = "/episode"
TOPIC_SUMMARY = "/episode_summary"
TOPIC_EVALUATION = "/evaluation"
NS_PER_EPISODE = 1_000_000_000
SEGMENT_EPISODES = 10_000
SNAPSHOT_EPISODES = 20_000
SUMMARY_BLOCK = 1_000
CHUNK_BYTES = 1 << 20
COMPRESS_Q_BYTES = 8 << 20  #: larger Q attachments are stored zstd-compressed
SYNC_CHECKPOINT_Q_BYTES = 8 << 20  #: larger Q: checkpoint in the training thread, no copy
CHECKPOINT_FORMAT = 1
#: Run the MCAP writes in a writer thread (zstd then overlaps training). Off by default: on the
#: shared 2-core machine, with other processes running, the GIL hand-offs between the kernel and
#: the writer cost more than the overlap gains (benchmarks/bench_logging.py --thread compares).
WRITER_THREAD = False
QTABLE_FINAL = "qtable/final"

#: summary columns as stored in the EpisodeSummaries message, with their DataFrame names
_SUMMARY_PROTO = {"xi": "xi", "return": "episode_return", "avg_secrecy_rate": "avg_secrecy_rate",
                  "landed": "landed", "landing_slot": "landing_slot", "steps": "steps"}


def snapshot_name(episode: int) -> str:
    return f"qtable/episode-{episode:07d}"


def mcap_path(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{cfg.experiment.run}.mcap"


def partial_dir(cfg: RunConfig, out_dir: str | Path) -> Path:
    return Path(out_dir) / f".{cfg.experiment.run}.partial"


def parse_log_steps(spec: str) -> int:
    """``all`` -> 1, ``none`` -> 0, ``every:K`` -> K: step arrays are kept for episodes e with
    e % K == 0."""
    if spec == "all":
        return 1
    if spec == "none":
        return 0
    if spec.startswith("every:"):
        try:
            k = int(spec[len("every:"):])
        except ValueError:
            k = 0
        if k >= 1:
            return k
    raise ConfigError(f"log_steps: expected all, none or every:K with K >= 1, got {spec!r}")


def segment_episodes(cfg: RunConfig) -> int:
    """Checkpoint cadence: ~10,000 episodes (5x that for a Q-table over 8 MiB, such as the
    88 MB time-aware one, whose fsync'd checkpoints would otherwise cost as much as the
    training), a multiple of the evaluation cadence."""
    target = SEGMENT_EPISODES
    if 8 * int(np.prod(q_shape(cfg, build_tables(cfg)))) > COMPRESS_Q_BYTES:
        target *= 5
    every = cfg.experiment.eval_every
    if not every:
        return target
    return every * max(1, round(target / every))


def snapshot_every(cfg: RunConfig) -> int:
    """Q snapshot cadence (0: none, for the 88 MB time-aware Q): ~20,000 episodes, a multiple of
    the segment length."""
    if cfg.learning.time_aware:
        return 0
    seg = segment_episodes(cfg)
    return seg * max(1, round(SNAPSHOT_EPISODES / seg))


def _metre_tables(cfg: RunConfig, tables: Tables) -> tuple[np.ndarray, ...]:
    """int32 x/y [m] of every UAV and eave grid index; positions are stored as whole metres."""
    out = []
    for name, grid in (("grid_spacing_m", tables.uav), ("eave_spacing_m", tables.eave)):
        xy = grid.xy(np.arange(grid.size))
        for c in xy:
            r = np.rint(c)
            if np.any(np.abs(c - r) > 1e-9):
                raise ConfigError(f"scenario.{name}: the MCAP dataset stores positions in whole "
                                  f"metres, but grid point {c[np.argmax(np.abs(c - r))]} m is not")
            out.append(r.astype(np.int32))
    return tuple(out)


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


def run_metadata(cfg: RunConfig, log_steps: str) -> dict[str, str]:
    """The ``run`` metadata record (strings only; no wall clock)."""
    import google.protobuf
    import mcap
    import numba
    import zstandard

    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": cfg.to_json(),
        "seed": str(cfg.experiment.seed),
        "experiment": cfg.experiment.name,
        "run": cfg.experiment.run,
        "n_slots": str(cfg.scenario.n_slots),
        "episodes": str(cfg.learning.episodes),
        "log_steps": log_steps,
        "segment_episodes": str(segment_episodes(cfg)),
        "snapshot_every": str(snapshot_every(cfg)),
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
    import io

    import zstandard

    bio = io.BytesIO()
    np.save(bio, np.ascontiguousarray(q), allow_pickle=False)
    data = bio.getvalue()
    if len(data) > COMPRESS_Q_BYTES:
        return ".npy.zst", "application/zstd", zstandard.ZstdCompressor(level=3).compress(data)
    return ".npy", "application/x-npy", data


class _TrackedFile:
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


def _new_writer(stream):
    from mcap.writer import CompressionType, Writer

    return Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)


_WRITER_TRANSIENT = ("_Writer__stream", "_Writer__record_builder", "_Writer__chunk_builder")


def _writer_state(w) -> bytes:
    """The MCAP writer's bookkeeping (indexes, statistics, channels) after a flush."""
    cb = w._Writer__chunk_builder
    if cb.num_messages or cb.count:
        raise RuntimeError("writer state taken with a chunk in progress")  # pragma: no cover
    return pickle.dumps({k: v for k, v in vars(w).items() if k not in _WRITER_TRANSIENT},
                        protocol=5)


def _bulk_capable(w) -> bool:
    return all(hasattr(w, a) for a in ("_Writer__chunk_builder", "_Writer__statistics",
                                       "_Writer__chunk_size", "_Writer__finalize_chunk"))


def add_records(w, channel_id: int, blob, offsets: np.ndarray, log_times: np.ndarray,
                bulk: bool = True) -> None:
    """Add pre-framed MCAP Message records ``blob[offsets[i]:offsets[i+1]]`` (see
    :func:`replication.wire.encode_rollouts`) to writer ``w``.

    Equivalent, byte for byte, to calling ``w.add_message`` once per message (a test checks
    this), but it appends each chunk's run of records at once and keeps the writer's
    statistics, message index and chunk-size rule itself, so 200,000 messages cost a few hundred
    Python calls. Falls back to ``add_message`` if the writer's internals are not the ones of
    mcap 1.6 (or with ``bulk=False``).
    """
    n = len(log_times)
    if n == 0:
        return
    off = np.asarray(offsets, np.int64)
    times = np.asarray(log_times, np.int64)
    if not (bulk and _bulk_capable(w)):
        mv = memoryview(blob)
        hdr = wire.MESSAGE_HEADER_BYTES
        for a, b, t in zip(off[:-1].tolist(), off[1:].tolist(), times.tolist()):
            seq = int.from_bytes(mv[a + 11:a + 15], "little")
            w.add_message(channel_id, t, mv[a + hdr:b], t, seq)
        return
    cb, st = w._Writer__chunk_builder, w._Writer__statistics
    limit = w._Writer__chunk_size
    mv = memoryview(blob)
    ends = off[1:]
    i = 0
    while i < n:
        c0 = cb.count
        # add_message finalizes the chunk right after the first message that lifts its size
        # above the limit: with messages i..k added the chunk holds c0 + ends[k] - off[i] bytes
        k = int(np.searchsorted(ends, limit - c0 + off[i], side="right"))
        j = min(n, k + 1)
        t = times[i:j]
        tmin, tmax = int(t.min()), int(t.max())
        if st.message_count == 0:
            st.message_start_time = tmin
        else:
            st.message_start_time = min(tmin, st.message_start_time)
        st.message_end_time = max(tmax, st.message_end_time)
        st.channel_message_counts[channel_id] += j - i
        st.message_count += j - i
        if cb.num_messages == 0:
            cb.message_start_time = tmin
        else:
            cb.message_start_time = min(cb.message_start_time, tmin)
        cb.message_end_time = max(cb.message_end_time, tmax)
        if not cb.message_indices.get(channel_id):
            from mcap.records import MessageIndex

            cb.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
        rel = (off[i:j] - off[i] + c0).tolist()
        cb.message_indices[channel_id].records.extend(zip(t.tolist(), rel))
        cb.num_messages += j - i
        cb.record_writer.write(mv[off[i]:off[j]])
        if cb.count > limit:
            w._Writer__finalize_chunk()
        i = j


class _Recorder:
    """Receives train() callbacks and writes the MCAP; owns the segment/checkpoint logic."""

    def __init__(self, cfg: RunConfig, tables: Tables, log_steps: str, stream: _TrackedFile,
                 part: Path, bulk: bool = True, threaded: bool | None = None):
        self.bulk = bulk
        self.thread: threading.Thread | None = None
        self.cfg, self.tables, self.log_steps = cfg, tables, log_steps
        self.keep_every = parse_log_steps(log_steps)
        self.luts = _metre_tables(cfg, tables)
        self.stream, self.part = stream, part
        self.writer = _new_writer(stream)
        self.n_slots = tables.n_slots
        self.total = cfg.learning.episodes
        self.every = cfg.experiment.eval_every
        self.segment = segment_episodes(cfg)
        self.snap_every = snapshot_every(cfg)
        self.state: TrainState | None = None
        self.seg_start = 0
        self.summaries: dict[str, list[np.ndarray]] = {k: [] for k in SUMMARY_FIELDS}
        self.eval_msgs: list[tuple[int, bytes, np.ndarray]] = []
        self.eval_seq = 0
        self.channels: dict[str, int] = {}
        self.encode_s = 0.0  # time in the numba encoder
        self.write_s = 0.0  # time in MCAP writes (chunking, zstd, CRCs, checkpoints)
        if WRITER_THREAD if threaded is None else threaded:
            self._start_thread()

    # ------------------------------------------------------------ file start / resume
    def start(self) -> None:
        w = self.writer
        w.start(profile=PROFILE, library=LIBRARY)
        fds = schema.file_descriptor_set_bytes()
        ids = {name: w.register_schema(name=name, encoding="protobuf", data=fds)
               for name in (schema.EPISODE, schema.EPISODE_SUMMARIES, schema.EVALUATION)}
        meta = {"n_slots": str(self.n_slots)}
        self.channels = {
            TOPIC_EPISODE: w.register_channel(
                TOPIC_EPISODE, "protobuf", ids[schema.EPISODE],
                {**meta, "log_steps": self.log_steps}),
            TOPIC_SUMMARY: w.register_channel(
                TOPIC_SUMMARY, "protobuf", ids[schema.EPISODE_SUMMARIES], {}),
            TOPIC_EVALUATION: w.register_channel(
                TOPIC_EVALUATION, "protobuf", ids[schema.EVALUATION],
                {**meta, "eval_paths": str(self.cfg.experiment.eval_paths)}),
        }
        w.add_metadata("run", run_metadata(self.cfg, self.log_steps))

    def restore(self, ck: dict) -> TrainState:
        vars(self.writer).update(pickle.loads(ck["writer"]))
        self.channels = ck["channels"]
        self.summaries = {k: [v] for k, v in ck["summaries"].items()}
        self.eval_seq = ck["eval_seq"]
        self.seg_start = ck["episode"]
        rs = ck["rng"]
        bg = getattr(np.random, rs["bit_generator"])()
        bg.state = rs
        return TrainState(q=ck["q"], rng=np.random.Generator(bg), episode=ck["episode"],
                          xi=ck["xi"])

    # ------------------------------------------------------------ train() callbacks
    def _encode(self, key1, key2, key2_double, ret, avg, landed, landing_slot, steps, with_steps,
                uav, eave, action, reward, secrecy, channel_id, sequence,
                log_time) -> tuple[memoryview, np.ndarray]:
        """MCAP Message records of Episode (key2_double) or Evaluation messages."""
        t0 = time.perf_counter()
        n = len(key1)
        # a fresh buffer per batch: the writer thread may still be reading the previous one
        buf = np.empty(n * wire.max_message_bytes(self.n_slots), np.uint8)
        offsets = np.zeros(n + 1, np.int64)
        f64 = np.float64
        k2 = np.ascontiguousarray(key2, dtype=f64 if key2_double else np.int64)
        total = wire.encode_rollouts(
            np.ascontiguousarray(key1, np.int64),
            np.zeros(n, np.int64) if key2_double else k2,
            k2.view(np.uint64) if key2_double else np.zeros(n, np.uint64), key2_double,
            np.ascontiguousarray(ret, f64).view(np.uint64),
            np.ascontiguousarray(avg, f64).view(np.uint64),
            np.ascontiguousarray(landed, np.bool_),
            np.ascontiguousarray(landing_slot, np.int64), np.ascontiguousarray(steps, np.int64),
            np.ascontiguousarray(with_steps, np.bool_),
            np.ascontiguousarray(uav), np.ascontiguousarray(eave), *self.luts,
            np.ascontiguousarray(action),
            np.ascontiguousarray(reward, np.float32).view(np.uint8),
            np.ascontiguousarray(secrecy, np.float32).view(np.uint8), channel_id,
            np.ascontiguousarray(sequence, np.int64), np.ascontiguousarray(log_time, np.int64),
            buf, offsets)
        blob = memoryview(buf[:total])
        self.encode_s += time.perf_counter() - t0
        return blob, offsets

    # ------------------------------------------------------------ writer thread
    # Encoding runs in the training thread; everything that touches the MCAP writer runs, in
    # submission order, in one writer thread, so zstd compression (which releases the GIL)
    # overlaps with training. The bytes do not depend on the threading.
    def _start_thread(self) -> None:
        self.jobs: queue.Queue = queue.Queue(maxsize=4)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run_jobs, name="mcap-writer", daemon=True)
        self.thread.start()

    def _run_jobs(self) -> None:
        while True:
            job = self.jobs.get()
            try:
                if job is None:
                    return
                if self.error is None:
                    t0 = time.perf_counter()
                    job[0](*job[1:])
                    self.write_s += time.perf_counter() - t0
            except BaseException as exc:  # noqa: BLE001 - re-raised in the training thread
                self.error = exc
            finally:
                self.jobs.task_done()

    def _submit(self, fn, *args) -> None:
        if self.thread is None:
            t0 = time.perf_counter()
            fn(*args)
            self.write_s += time.perf_counter() - t0
            return
        if self.error is not None:
            raise self.error
        self.jobs.put((fn,) + args)

    def drain(self) -> None:
        """Wait for every submitted write; re-raise a writer-thread failure."""
        if self.thread is not None:
            self.jobs.join()
            if self.error is not None:
                raise self.error

    def close(self) -> None:
        """Stop the writer thread after the writes already submitted (on an interruption these
        still complete, so the last checkpoint reached by training is on disk)."""
        if self.thread is not None:
            self.jobs.put(None)
            self.thread.join()
            self.thread = None

    # ------------------------------------------------------------ train() callbacks
    def on_chunk(self, chunk: EpisodeChunk, state: TrainState) -> None:
        self.state = state
        n, e0 = len(chunk), chunk.first_episode
        episodes = np.arange(e0, e0 + n, dtype=np.int64)
        with_steps = (episodes % self.keep_every == 0) if self.keep_every else np.zeros(n, bool)
        ch = self.channels[TOPIC_EPISODE]
        times = episodes * NS_PER_EPISODE
        blob, off = self._encode(episodes, chunk.xi, True, chunk.ret, chunk.avg_secrecy,
                                 chunk.landed, chunk.landing_slot, chunk.steps, with_steps,
                                 chunk.uav, chunk.eave, chunk.action, chunk.reward,
                                 chunk.secrecy, ch, episodes, times)
        self._submit(add_records, self.writer, ch, blob, off, times, self.bulk)
        for k, v in zip(SUMMARY_FIELDS, (episodes, chunk.xi, chunk.ret, chunk.avg_secrecy,
                                         chunk.landed, chunk.landing_slot, chunk.steps)):
            self.summaries[k].append(np.array(v))
        end = state.episode
        if self._boundary(end) and not self._eval_at(end):
            self._end_segment()

    def on_eval(self, episode: int, ro: Rollouts) -> None:
        p = len(ro.ret)
        steps = (ro.action >= 0).sum(axis=1)
        seq = self.eval_seq + np.arange(p)
        self.eval_seq += p
        blob, off = self._encode(np.full(p, episode), np.arange(p), False, ro.ret,
                                 ro.avg_secrecy, ro.landed, ro.landing_slot, steps,
                                 np.ones(p, bool), ro.uav, ro.eave, ro.action, ro.reward,
                                 ro.secrecy, self.channels[TOPIC_EVALUATION], seq,
                                 np.full(p, episode * NS_PER_EPISODE))
        self.eval_msgs.append((episode, blob, off))
        if self._boundary(episode):
            self._end_segment()

    def _boundary(self, episode: int) -> bool:
        return episode % self.segment == 0 or episode == self.total

    def _eval_at(self, episode: int) -> bool:
        return bool(self.every) and (episode == self.total or episode % self.every == 0)

    # ------------------------------------------------------------ segments
    def summary_arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for k, parts in self.summaries.items():
            out[k] = np.concatenate(parts) if parts else np.zeros(0)
            self.summaries[k] = [out[k]]
        return out

    def summary_frame(self) -> pd.DataFrame:
        s = self.summary_arrays()
        return pd.DataFrame({
            "episode": s["episode"].astype(np.int64), "xi": s["xi"].astype(np.float64),
            "return": s["return"].astype(np.float64),
            "avg_secrecy_rate": s["avg_secrecy_rate"].astype(np.float64),
            "landed": s["landed"].astype(bool),
            "landing_slot": s["landing_slot"].astype(np.int64),
            "steps": s["steps"].astype(np.int64)})

    def _end_segment(self) -> None:
        """Close the segment: its summary blocks, evaluations, Q snapshot (if due) and the
        checkpoint of the training state at its end.

        With a writer thread, it works on a copy of Q; for a Q larger than 8 MiB (the 88 MB
        time-aware one) the training thread waits for the writer instead and saves Q itself,
        which is cheaper than copying it.
        """
        state = self.state
        end = state.episode
        snap = {"episode": end, "xi": state.xi, "rng": state.rng.bit_generator.state,
                "eval_seq": self.eval_seq}
        evals, self.eval_msgs = self.eval_msgs, []
        args = (self.seg_start, end, self.summary_arrays(), evals, snap)
        self.seg_start = end
        if self.thread is None:  # in-line writes: Q as it is
            self._submit(self._write_segment, *args, state.q)
            return
        if state.q.nbytes <= SYNC_CHECKPOINT_Q_BYTES:
            self._submit(self._write_segment, *args, state.q.copy())
            return
        self._submit(self._write_segment, *args, None)
        self.drain()
        t0 = time.perf_counter()
        self._write_q_and_checkpoint(end, state.q, args[2], snap)
        self.write_s += time.perf_counter() - t0

    def _write_segment(self, start: int, end: int, s: dict, evals: list, snap: dict,
                       q: np.ndarray | None) -> None:
        w = self.writer
        w.flush()
        cls = schema.message_class(schema.EPISODE_SUMMARIES)
        ch = self.channels[TOPIC_SUMMARY]
        first = start
        seq = first // SUMMARY_BLOCK
        while first < end:
            last = min(end, (first // SUMMARY_BLOCK + 1) * SUMMARY_BLOCK)
            sl = slice(first, last)
            msg = cls(first_episode=first, xi=s["xi"][sl], episode_return=s["return"][sl],
                      avg_secrecy_rate=s["avg_secrecy_rate"][sl],
                      landed=s["landed"][sl].tolist(),
                      landing_slot=s["landing_slot"][sl].tolist(), steps=s["steps"][sl].tolist())
            t = first * NS_PER_EPISODE
            w.add_message(ch, t, msg.SerializeToString(), t, seq)
            seq += 1
            first = last
        w.flush()
        if evals:
            ch = self.channels[TOPIC_EVALUATION]
            for episode, blob, off in evals:
                add_records(w, ch, blob, off, np.full(len(off) - 1, episode * NS_PER_EPISODE),
                            self.bulk)
            w.flush()
        if q is not None:
            self._write_q_and_checkpoint(end, q, s, snap)

    def _write_q_and_checkpoint(self, end: int, q: np.ndarray, s: dict, snap: dict) -> None:
        if self.snap_every and end % self.snap_every == 0 and end < self.total:
            suffix, media, data = qtable_bytes(q)
            self.writer.add_attachment(0, end * NS_PER_EPISODE, snapshot_name(end) + suffix,
                                       media, data)
        if end < self.total:
            self._checkpoint(s, snap, q)

    def _checkpoint(self, summaries: dict, snap: dict, q: np.ndarray) -> None:
        self.stream.sync()
        ck = {
            "checkpoint_format": CHECKPOINT_FORMAT,
            "mcap": _mcap_version(),
            "config": self.cfg.to_json(),
            "log_steps": self.log_steps,
            **snap,
            "q": q,
            "offset": self.stream.pos,
            "crc": self.stream.crc,
            "writer": _writer_state(self.writer),
            "channels": self.channels,
            "summaries": summaries,
        }
        with atomic_open(self.part / "checkpoint.pkl") as f:
            pickle.dump(ck, f, protocol=5)

    def finish(self, q: np.ndarray, metrics: dict, steps: int) -> None:
        self.drain()
        self.close()
        t0 = time.perf_counter()
        w = self.writer
        suffix, media, data = qtable_bytes(q)
        w.add_attachment(0, self.total * NS_PER_EPISODE, QTABLE_FINAL + suffix, media, data)
        w.add_metadata("result", {
            "episodes": str(metrics["episodes"]), "steps": str(steps),
            "final_window": str(metrics["final_window"]),
            **{k: repr(float(metrics[k])) for k in ("mean_return", "landing_rate",
                                                    "avg_secrecy_rate", "mean_landing_slot")}})
        w.finish()
        self.stream.sync()
        self.write_s += time.perf_counter() - t0


def _mcap_version() -> str:
    import mcap

    return mcap.__version__


def _load_checkpoint(part: Path, cfg: RunConfig, log_steps: str) -> dict | None:
    path = part / "checkpoint.pkl"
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
    if ck["mcap"] != _mcap_version():
        raise DatasetError(f"{path}: checkpoint was written with mcap {ck['mcap']}, this is "
                           f"{_mcap_version()}; use --force to start over")
    return ck


def _open_partial_prefix(path: Path, offset: int, crc: int):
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


def _rerun_writer():
    """``replication.rerun_log.write_run_recording`` if that module exists, else None."""
    try:
        spec = importlib.util.find_spec("replication.rerun_log")
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    from . import rerun_log

    return getattr(rerun_log, "write_run_recording", None)


def record_run(cfg: RunConfig, out_dir: str | Path, *, log_steps: str = "all",
               force: bool = False, resume: bool = False, progress: bool = False,
               rrd_every: int | None = None, rrd: bool = True, _bulk: bool = True) -> dict:
    """Train one run and write its MCAP dataset ``<out_dir>/<run>.mcap`` (and ``<run>.rrd`` via
    :mod:`replication.rerun_log` when that module exists and ``rrd``).

    ``force`` replaces existing outputs and discards a leftover interrupted run; ``resume``
    continues an interrupted run from its last checkpoint (from scratch if there is none).
    Returns :func:`replication.train.final_metrics` plus ``steps``, ``wall_s``, ``kernel_s``,
    ``encode_s`` / ``write_s`` (time encoding messages / in MCAP writes, which overlap training
    in the writer thread), ``path`` and ``rrd`` (path or None). ``_bulk=False`` writes every
    message through ``Writer.add_message`` (slow; for the equivalence test of
    :func:`add_records`). With ``force``, a stale ``<run>.rrd`` of the replaced run is removed when no
    new one is written.
    """
    t0 = time.perf_counter()
    parse_log_steps(log_steps)
    tables = build_tables(cfg)
    _metre_tables(cfg, tables)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputExistsError(f"{out_dir} exists and is not a folder")
    final = mcap_path(cfg, out_dir)
    check_writable(final, force)
    rrd_fn = _rerun_writer() if rrd else None
    rrd_path = final.with_suffix(".rrd") if rrd_fn else None
    if rrd_path is not None:
        check_writable(rrd_path, force)
    part = partial_dir(cfg, out_dir)
    ck = None
    if part.exists():
        if resume:
            ck = _load_checkpoint(part, cfg, log_steps)
        elif not force:
            raise OutputExistsError(f"{part} holds an interrupted run (use --resume to continue "
                                    "it or --force to start over)")
        if ck is None:
            shutil.rmtree(part)
    part.mkdir(parents=True, exist_ok=True)
    part_mcap = part / final.name
    if ck is None:
        f = open(part_mcap, "wb")
        stream = _TrackedFile(f)
    else:
        f = _open_partial_prefix(part_mcap, ck["offset"], ck["crc"])
        stream = _TrackedFile(f, ck["offset"], ck["crc"])
    rec = _Recorder(cfg, tables, log_steps, stream, part, _bulk)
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
    except BaseException:
        rec.close()
        raise
    finally:
        f.close()
    os.replace(part_mcap, final)
    shutil.rmtree(part, ignore_errors=True)
    stale = final.with_suffix(".rrd")
    if force and rrd_fn is None and stale.exists():
        stale.unlink()
    out = {**metrics, "steps": steps, "kernel_s": result.kernel_s, "encode_s": rec.encode_s,
           "write_s": rec.write_s, "path": str(final), "rrd": None}
    if rrd_fn is not None:
        if rrd_every is None:
            rrd_fn(final, rrd_path)
        else:
            rrd_fn(final, rrd_path, every=rrd_every)
        out["rrd"] = str(rrd_path)
    out["wall_s"] = time.perf_counter() - t0
    return out


SAMPLE_EPISODES = 2_000


def sample_config() -> RunConfig:
    """The committed sample run: default config, 2,000 episodes, experiment/run ``sample``."""
    return RunConfig().replace(learning={"episodes": SAMPLE_EPISODES},
                               experiment={"name": "sample", "run": "sample"})


def make_sample(out_dir: str | Path = "data/sample", **kw) -> dict:
    """(Re)write the sample dataset ``<out_dir>/sample.mcap`` (+ ``.rrd``), all steps logged."""
    return record_run(sample_config(), out_dir, log_steps="all", force=True, **kw)
