"""The MCAP writer of one training run: receives :func:`replication.learning.train.train`'s
callbacks, encodes every chunk of episodes in numba, and closes segments (summary blocks,
evaluations, Q snapshots, checkpoints). File layout: :mod:`.write`."""

from __future__ import annotations

import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import pandas as pd

from replication.config import RunConfig
from replication.errors import DatasetError
from replication.io.dataset import codec, schema
from replication.io.dataset.checkpoint import TrackedFile, save_checkpoint
from replication.io.dataset.format import (CHUNK_BYTES, CONFIG_ATTACHMENT, COMPRESS_Q_BYTES,
                                           LIBRARY, NS_PER_EPISODE, PROFILE, QTABLE_FINAL,
                                           SEGMENT_EPISODES, SNAPSHOT_EPISODES, SUMMARY_BLOCK,
                                           TOPIC_EPISODE, TOPIC_EVALUATION, TOPIC_SUMMARY,
                                           parse_eval_steps, parse_log_steps, snapshot_name)
from replication.io.dataset.metadata import metre_tables, qtable_bytes, run_metadata
from replication.io.mcap.writer import McapWriter
from replication.learning.train import SUMMARY_FIELDS, EpisodeChunk, Rollouts, TrainState, q_shape
from replication.model.mdp import Tables


def segment_episodes(cfg: RunConfig, tables: Tables) -> int:
    """Checkpoint cadence: ~10,000 episodes (5x that for a Q-table over 8 MiB, such as the
    88 MB time-aware one, whose fsync'd checkpoints would otherwise cost as much as the
    training), a multiple of the evaluation cadence."""
    target = SEGMENT_EPISODES
    if 8 * int(np.prod(q_shape(cfg, tables))) > COMPRESS_Q_BYTES:
        target *= 5
    every = cfg.experiment.eval_every
    if not every:
        return target
    return every * max(1, round(target / every))


def snapshot_every(cfg: RunConfig, tables: Tables) -> int:
    """Q snapshot cadence (0: none, for the 88 MB time-aware Q): ~20,000 episodes, a multiple of
    the segment length."""
    if cfg.learning.time_aware:
        return 0
    seg = segment_episodes(cfg, tables)
    return seg * max(1, round(SNAPSHOT_EPISODES / seg))


def _logged_rows(episodes: np.ndarray, every: int) -> np.ndarray:
    """Rows of a chunk whose episodes keep their step arrays (``log_steps`` cadence K)."""
    if not every:
        return np.zeros(0, np.int64)
    return np.flatnonzero(episodes % every == 0)


def _rows(chunk: EpisodeChunk, rows: np.ndarray) -> EpisodeChunk:
    """The chunk's episodes at ``rows`` (copies)."""
    return EpisodeChunk(**{f.name: (v[rows] if isinstance(v := getattr(chunk, f.name),
                                                          np.ndarray) else v)
                           for f in fields(chunk)})


class Recorder:
    """Receives train() callbacks and writes the MCAP; owns the segment/checkpoint logic.

    Every write happens in the training thread, in call order, so the bytes depend only on the
    config and seed.
    """

    def __init__(self, cfg: RunConfig, tables: Tables, log_steps: str, stream: TrackedFile,
                 part: Path, eval_steps: str = "all", checkpoints: bool = True):
        self.cfg, self.tables, self.log_steps, self.eval_steps = cfg, tables, log_steps, eval_steps
        self.checkpoints = checkpoints  # False: segments end without a checkpoint
        self.keep_every = parse_log_steps(log_steps)
        self.eval_with_steps = parse_eval_steps(eval_steps)
        self.luts = metre_tables(cfg, tables)
        self.stream, self.part = stream, part
        self.writer = McapWriter(stream, chunk_size=CHUNK_BYTES, compression="zstd")
        self.n_slots = tables.n_slots
        self.n_eaves = tables.eave_count
        self.total = cfg.learning.episodes
        self.every = cfg.experiment.eval_every
        self.segment = segment_episodes(cfg, tables)
        # Q snapshots only speed up the replay of evaluations: a run that stores no evaluation
        # step arrays (eval_steps = none) stores no snapshots either (format 2)
        self.snap_every = snapshot_every(cfg, tables) if eval_steps == "all" else 0
        self.state: TrainState | None = None
        self.seg_start = 0
        self.summaries: dict[str, list[np.ndarray]] = {k: [] for k in SUMMARY_FIELDS}
        self.eval_msgs: list[tuple[int, memoryview, np.ndarray]] = []
        self.eval_seq = 0
        self.channels: dict[str, int] = {}
        self.encode_s = 0.0  # time in the numba encoder
        self.write_s = 0.0  # time in MCAP writes (chunking, zstd, CRCs, checkpoints)

    # ------------------------------------------------------------ file start / resume
    def start(self) -> None:
        w = self.writer
        w.start(profile=PROFILE, library=LIBRARY)
        # two eaves (format 3): the step messages of the second schema file, which one-eave
        # runs never embed (their bytes stay those of format 2)
        fds = schema.file_descriptor_set_bytes(self.n_eaves)
        episode, evaluation = (schema.episode_schema(self.n_eaves),
                               schema.evaluation_schema(self.n_eaves))
        ids = {name: w.register_schema(name=name, encoding="protobuf", data=fds)
               for name in (episode, schema.EPISODE_SUMMARIES, evaluation)}
        meta = {"n_slots": str(self.n_slots)}
        self.channels = {
            TOPIC_EPISODE: w.register_channel(
                TOPIC_EPISODE, "protobuf", ids[episode],
                {**meta, "log_steps": self.log_steps}),
            TOPIC_SUMMARY: w.register_channel(
                TOPIC_SUMMARY, "protobuf", ids[schema.EPISODE_SUMMARIES], {}),
            TOPIC_EVALUATION: w.register_channel(
                TOPIC_EVALUATION, "protobuf", ids[evaluation],
                {**meta, "eval_paths": str(self.cfg.experiment.eval_paths),
                 "eval_steps": self.eval_steps}),
        }
        meta = run_metadata(self.cfg, self.log_steps, self.segment, self.snap_every,
                            self.eval_steps)
        w.add_metadata("run", meta)
        # metadata records carry no CRC; an attachment does: readers compare the two copies
        w.add_attachment(0, 0, CONFIG_ATTACHMENT, "application/json", meta["config"].encode())

    def restore(self, ck: dict) -> TrainState:
        """Continue from a checkpoint validated by :func:`.checkpoint.load_checkpoint`."""
        info = ck["info"]
        try:
            self.writer = McapWriter.restore(self.stream, ck["writer"], chunk_size=CHUNK_BYTES,
                                             compression="zstd")
        except ValueError as exc:
            raise DatasetError(f"{self.part}: checkpoint: {exc}; use --force to start "
                               "over") from None
        self.channels = dict(info["channels"])
        self.summaries = {k: [v] for k, v in ck["summaries"].items()}
        self.eval_seq = info["eval_seq"]
        self.seg_start = info["episode"]
        bg = np.random.PCG64()
        bg.state = info["rng"]
        return TrainState(q=np.array(ck["q"]), rng=np.random.Generator(bg),
                          episode=info["episode"], xi=info["xi"])

    # ------------------------------------------------------------ train() callbacks
    def _encode(self, key1, key2, key2_double, batch, landed, landing_slot, steps,
                with_steps, channel_id, sequence, log_time) -> tuple[memoryview, np.ndarray]:
        """MCAP Message records of Episode (key2_double: field 2 is ξ) or Evaluation messages
        (field 2 is the eave path's index); ``batch`` (an EpisodeChunk or Rollouts) holds
        their outcomes and step arrays."""
        t0 = time.perf_counter()
        n = len(key1)
        buf = np.empty(n * codec.max_message_bytes(self.n_slots, self.n_eaves), np.uint8)
        offsets = np.zeros(n + 1, np.int64)
        f64 = np.float64
        k2 = np.ascontiguousarray(key2, dtype=f64 if key2_double else np.int64)
        total = codec.encode_rollouts(
            np.ascontiguousarray(key1, np.int64),
            np.zeros(n, np.int64) if key2_double else k2,
            k2.view(np.uint64) if key2_double else np.zeros(n, np.uint64), key2_double,
            np.ascontiguousarray(batch.episode_return, f64).view(np.uint64),
            np.ascontiguousarray(batch.avg_secrecy_rate, f64).view(np.uint64),
            np.ascontiguousarray(landed, np.bool_),
            np.ascontiguousarray(landing_slot, np.int64), np.ascontiguousarray(steps, np.int64),
            np.ascontiguousarray(with_steps, np.bool_),
            np.ascontiguousarray(batch.uav), np.ascontiguousarray(batch.eave), *self.luts,
            np.ascontiguousarray(batch.action),
            np.ascontiguousarray(batch.reward, np.float32).view(np.uint8),
            np.ascontiguousarray(batch.secrecy_rate, np.float32).view(np.uint8), channel_id,
            np.ascontiguousarray(sequence, np.int64), np.ascontiguousarray(log_time, np.int64),
            buf, offsets)
        blob = memoryview(buf[:total])
        self.encode_s += time.perf_counter() - t0
        return blob, offsets

    def _timed(self, fn, *args) -> None:
        t0 = time.perf_counter()
        fn(*args)
        self.write_s += time.perf_counter() - t0

    def on_chunk(self, chunk: EpisodeChunk, state: TrainState) -> None:
        self.state = state
        n, e0 = len(chunk), chunk.first_episode
        episodes = np.arange(e0, e0 + n, dtype=np.int64)
        # Format 2: an /episode message only for an episode with step arrays (the summaries of
        # all are in /episode_summary; the others are replayed exactly, :mod:`.replay`).
        keep = _logged_rows(episodes, self.keep_every)
        if len(keep):
            sub = chunk if len(keep) == n else _rows(chunk, keep)
            eps = episodes[keep]
            ch = self.channels[TOPIC_EPISODE]
            times = eps * NS_PER_EPISODE
            blob, off = self._encode(eps, sub.xi, True, sub, sub.landed, sub.landing_slot,
                                     sub.n_decisions, np.ones(len(eps), bool), ch, eps, times)
            self._timed(self.writer.add_records, ch, blob, off, times)
        for k, v in zip(SUMMARY_FIELDS, (episodes, chunk.xi, chunk.episode_return,
                                         chunk.avg_secrecy_rate, chunk.landed,
                                         chunk.landing_slot, chunk.n_decisions)):
            self.summaries[k].append(np.array(v))
        end = state.episode
        if self._boundary(end) and not self._eval_at(end):
            self._end_segment()

    def on_eval(self, episode: int, ro: Rollouts) -> None:
        p = len(ro.episode_return)
        steps = (ro.action >= 0).sum(axis=1)
        seq = self.eval_seq + np.arange(p)
        self.eval_seq += p
        blob, off = self._encode(np.full(p, episode), np.arange(p), False, ro, ro.landed,
                                 ro.landing_slot, steps, np.full(p, self.eval_with_steps),
                                 self.channels[TOPIC_EVALUATION], seq,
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
            "episode_return": s["episode_return"].astype(np.float64),
            "avg_secrecy_rate": s["avg_secrecy_rate"].astype(np.float64),
            "landed": s["landed"].astype(bool),
            "landing_slot": s["landing_slot"].astype(np.int64),
            "steps": s["steps"].astype(np.int64)})

    def _end_segment(self) -> None:
        """Close the segment: its summary blocks, evaluations, Q snapshot (if due) and (unless
        the run writes none) the checkpoint of the training state at its end; the MCAP bytes do
        not depend on whether checkpoints are written."""
        t0 = time.perf_counter()
        state = self.state
        end = state.episode
        snap = {"episode": end, "xi": state.xi, "rng": state.rng.bit_generator.state,
                "eval_seq": self.eval_seq}
        evals, self.eval_msgs = self.eval_msgs, []
        start, self.seg_start = self.seg_start, end
        s = self.summary_arrays()
        w = self.writer
        w.flush()
        cls = schema.message_class(schema.EPISODE_SUMMARIES)
        ch = self.channels[TOPIC_SUMMARY]
        first = start
        seq = first // SUMMARY_BLOCK
        while first < end:
            last = min(end, (first // SUMMARY_BLOCK + 1) * SUMMARY_BLOCK)
            sl = slice(first, last)
            msg = cls(first_episode=first, xi=s["xi"][sl], episode_return=s["episode_return"][sl],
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
                w.add_records(ch, blob, off, np.full(len(off) - 1, episode * NS_PER_EPISODE))
            w.flush()
        if self.snap_every and end % self.snap_every == 0 and end < self.total:
            suffix, media, data = qtable_bytes(state.q)
            w.add_attachment(0, end * NS_PER_EPISODE, snapshot_name(end) + suffix, media, data)
        if end < self.total and self.checkpoints:
            self.stream.sync()
            save_checkpoint(self.part, {
                "config": self.cfg.to_dict(), "log_steps": self.log_steps,
                "eval_steps": self.eval_steps, **snap,
                "offset": self.stream.pos, "crc": self.stream.crc, "channels": self.channels},
                state.q, s, w.state(), self.segment, self.stream.sha.hexdigest())
        self.write_s += time.perf_counter() - t0

    def finish(self, q: np.ndarray, metrics: dict, steps: int) -> None:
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
