"""Bulk appends of pre-framed MCAP Message records into ``mcap.writer.Writer``.

:func:`add_records` keeps the writer's statistics, message index and chunk-size rule itself, so
200,000 messages cost a few hundred Python calls; it uses private attributes of mcap 1.6's
``Writer`` and falls back to ``add_message`` when they are missing.
"""

from __future__ import annotations

import pickle

import numpy as np
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from . import wire
from .format import CHUNK_BYTES


def new_writer(stream):
    return Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)


_WRITER_TRANSIENT = ("_Writer__stream", "_Writer__record_builder", "_Writer__chunk_builder")


def writer_state(w) -> bytes:
    """The MCAP writer's bookkeeping (indexes, statistics, channels) after a flush."""
    cb = w._Writer__chunk_builder
    if cb.num_messages or cb.count:
        raise RuntimeError("writer state taken with a chunk in progress")  # pragma: no cover
    return pickle.dumps({k: v for k, v in vars(w).items() if k not in _WRITER_TRANSIENT},
                        protocol=5)


def bulk_capable(w) -> bool:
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
    if not (bulk and bulk_capable(w)):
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
            cb.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
        rel = (off[i:j] - off[i] + c0).tolist()
        cb.message_indices[channel_id].records.extend(zip(t.tolist(), rel))
        cb.num_messages += j - i
        cb.record_writer.write(mv[off[i]:off[j]])
        if cb.count > limit:
            w._Writer__finalize_chunk()
        i = j
