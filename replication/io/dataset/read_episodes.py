"""Training episodes as a run file stores them: the per-episode summaries of every episode
(``/episode_summary``, :func:`load_episodes`) and the step arrays of the episodes logged with
them (``/episode``, :func:`read_episode_steps`). Episodes stored without their arrays are
replayed by :func:`replication.io.dataset.read.load_steps`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from replication.io.dataset import schema
from replication.io.dataset.format import (NS_PER_EPISODE, SUMMARY_COLUMNS, TOPIC_EPISODE,
                                           TOPIC_SUMMARY, int_arrays)
from replication.io.dataset.runfile import (RunFile, alloc, check_eave_positions, episode_list,
                                            open_run, run_decoder)
from replication.io.mcap.reader import map_chunks, why

#: Summary column -> (EpisodeSummaries field, dtype).
_SUMMARY_FIELDS = {"xi": ("xi", np.float64), "episode_return": ("episode_return", np.float64),
                   "avg_secrecy_rate": ("avg_secrecy_rate", np.float64),
                   "landed": ("landed", np.bool_), "landing_slot": ("landing_slot", np.int64),
                   "steps": ("steps", np.int64)}


def load_episodes(path: str | Path, fields: Sequence[str] | None = None,
                  episodes: slice | Iterable[int] | None = None) -> pd.DataFrame:
    """Per-episode summary of the training run: one row per episode (in the order requested),
    columns ``episode`` plus ``fields`` (default all of :data:`SUMMARY_COLUMNS`)."""
    cols = list(SUMMARY_COLUMNS[1:] if fields is None else fields)
    unknown = [c for c in cols if c not in SUMMARY_COLUMNS]
    if unknown:
        raise ValueError(f"unknown summary field(s) {unknown}; choose from {SUMMARY_COLUMNS}")
    with open_run(path) as run:
        blocks = _summary_blocks(run)
        sizes = np.array([len(m.episode_return) for m in blocks], np.int64)
        n_total = int(sizes.sum())
        frame = {"episode": np.arange(n_total, dtype=np.int64)}
        for c in cols:
            if c == "episode":
                continue
            name, dt = _SUMMARY_FIELDS[c]
            vals = [np.array(getattr(m, name), dtype=dt) for m in blocks]
            if any(len(v) != k for v, k in zip(vals, sizes)):
                raise run.error(f"{TOPIC_SUMMARY} field {name} has the wrong length")
            frame[c] = np.concatenate(vals) if vals else np.zeros(0, dt)
        sel = episode_list(episodes, n_total, run)
    df = pd.DataFrame({k: v[sel] for k, v in frame.items() if k == "episode" or k in cols})
    return df.reset_index(drop=True)


def _summary_blocks(run: RunFile) -> list:
    """The EpisodeSummaries messages in episode order, checked to be contiguous from 0."""
    cls = schema.message_class(schema.EPISODE_SUMMARIES)
    blocks = []
    for ci in run.chunks(TOPIC_SUMMARY):
        data = run.chunk_data(ci)
        starts, lengths, _ = run.messages(data, TOPIC_SUMMARY)
        buf = data.tobytes()
        for s, n in zip(starts.tolist(), lengths.tolist()):
            try:
                m = cls.FromString(buf[s:s + n])
            except Exception as exc:  # noqa: BLE001 - protobuf DecodeError and friends
                raise run.error(f"corrupt {TOPIC_SUMMARY} message ({why(exc)})") from None
            blocks.append(m)
    blocks.sort(key=lambda m: m.first_episode)
    first = np.array([m.first_episode for m in blocks], np.int64)
    sizes = np.array([len(m.episode_return) for m in blocks], np.int64)
    if sizes.sum() and not np.array_equal(first, np.concatenate([[0], np.cumsum(sizes)[:-1]])):
        raise run.error(f"{TOPIC_SUMMARY} blocks are not contiguous")
    return blocks


def read_episode_steps(run: RunFile, sel: np.ndarray) -> dict:
    """The stored step arrays of training episodes ``sel`` (distinct, each logged with its
    arrays), rows in the order of ``sel``: ``episode`` (n,) and the step arrays (n, N)
    (:func:`.format.step_arrays`: with two eaves also ``eave2_x``, ``eave2_y``).
    Chunks are decompressed and decoded on a thread pool (both release the GIL)."""
    n, n_total = len(sel), run.episodes
    lookup = np.full(max(n_total, 1), -1, np.int64)
    lookup[sel] = np.arange(n)
    if len(np.unique(sel)) != n:
        raise ValueError("episodes must not repeat")
    bufs = alloc(run, n, True)
    found = np.zeros(n, np.bool_)
    times = np.sort(sel) * NS_PER_EPISODE

    def work(ci):
        data = run.chunk_data(ci)
        starts, lengths, ltimes = run.messages(data, TOPIC_EPISODE)
        ep = ltimes // NS_PER_EPISODE
        ok = (ep >= 0) & (ep < n_total)
        rows = np.where(ok, lookup[np.clip(ep, 0, max(n_total - 1, 0))], -1)
        run_decoder(run, data, starts, lengths, rows, True, bufs)
        return rows

    for rows in map_chunks(work, run.chunks(TOPIC_EPISODE, times) if n else []):
        found[rows[rows >= 0]] = True
    ints, bits, has, out_int, out_flt = bufs
    if n and not found.all():
        raise run.error(f"episode {int(sel[~found][0])} is missing from {TOPIC_EPISODE}")
    if n and not has.all():
        raise run.error(f"episode {int(sel[~has][0])} was logged without step arrays "
                        f"(log_steps={run.meta.get('log_steps')})")
    if n and not np.array_equal(ints[:, 1], sel):
        raise run.error(f"{TOPIC_EPISODE} message log times disagree with their episode fields")
    out = {"episode": sel.copy()}
    for j, name in enumerate(int_arrays(run.n_eaves)):
        out[name] = out_int[j]
    out["reward"] = out_flt[0]
    out["secrecy_rate"] = out_flt[1]
    check_eave_positions(run, out, "episode", sel)
    return out
