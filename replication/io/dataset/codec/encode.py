"""The numba encoder of Episode / Evaluation messages (wire format: :mod:`.codec`).

Writes, for a whole batch of messages, the bytes of ``SerializeToString`` of
:mod:`replication.io.dataset.schema`'s messages (ascending field numbers, proto3 defaults
omitted, repeated scalars packed) into one ``uint8`` buffer plus offsets, each message optionally
framed as a complete MCAP Message record (the Python protobuf API would take ~11 s for a
paper-scale run of 200,000 episodes x 200 slots; ``benchmarks/bench_logging.py`` reports the
time this takes).
"""

from __future__ import annotations

import numba
import numpy as np

WT_VARINT, WT_FIXED64, WT_LEN = 0, 1, 2  #: protobuf wire types used here
OP_MESSAGE = 0x05  #: MCAP Message record opcode
#: MCAP Message record header: opcode u8, length u64, channel u16, sequence u32, log/publish u64
MESSAGE_HEADER_BYTES = 1 + 8 + 2 + 4 + 8 + 8


@numba.njit(cache=True, inline="always")
def _put_varint(buf, pos, v):
    while v >= 0x80:
        buf[pos] = (v & 0x7F) | 0x80
        v >>= 7
        pos += 1
    buf[pos] = v
    return pos + 1


@numba.njit(cache=True, inline="always")
def _varint_size(v):
    n = 1
    while v >= 0x80:
        v >>= 7
        n += 1
    return n


@numba.njit(cache=True, inline="always")
def _put_fixed64(buf, pos, bits):
    for k in range(8):
        buf[pos + k] = (bits >> np.uint64(8 * k)) & np.uint64(0xFF)
    return pos + 8


@numba.njit(cache=True, inline="always")
def _zigzag(v):
    return (v << 1) ^ (v >> 63)


@numba.njit(cache=True)
def _put_packed_sint32(buf, pos, field, idx_row, lut, n):
    """Packed sint32 of ``lut[idx_row[s]]`` (or ``idx_row[s]`` when lut is empty), s < n."""
    use_lut = lut.shape[0] > 0
    small = True  # every zigzag value < 128: one byte each (grid metres, actions)
    for s in range(n):
        v = np.int64(lut[idx_row[s]]) if use_lut else np.int64(idx_row[s])
        if v < -64 or v > 63:
            small = False
            break
    pos = _put_varint(buf, pos, (field << 3) | WT_LEN)
    if small:
        pos = _put_varint(buf, pos, n)
        for s in range(n):
            v = np.int64(lut[idx_row[s]]) if use_lut else np.int64(idx_row[s])
            buf[pos + s] = _zigzag(v)
        return pos + n
    size = 0
    for s in range(n):
        v = np.int64(lut[idx_row[s]]) if use_lut else np.int64(idx_row[s])
        size += _varint_size(_zigzag(v))
    pos = _put_varint(buf, pos, size)
    for s in range(n):
        v = np.int64(lut[idx_row[s]]) if use_lut else np.int64(idx_row[s])
        pos = _put_varint(buf, pos, _zigzag(v))
    return pos


@numba.njit(cache=True)
def _put_packed_float(buf, pos, field, bytes_row, n):
    """Packed float from the raw little-endian bytes of n float32 values."""
    pos = _put_varint(buf, pos, (field << 3) | WT_LEN)
    pos = _put_varint(buf, pos, 4 * n)
    buf[pos:pos + 4 * n] = bytes_row[:4 * n]
    return pos + 4 * n


@numba.njit(cache=True, nogil=True)
def encode_rollouts(key1, key2_int, key2_bits, key2_double, ret_bits, avg_bits, landed,
                    landing_slot, steps, with_steps, uav, eave, uav_xm, uav_ym, eave_xm,
                    eave_ym, eave2_xm, eave2_ym, action, reward_bytes, secrecy_bytes,
                    channel_id, sequence, log_time, buf, offsets):
    """Encode n ``Episode`` (``key2_double``: field 2 is ξ as double bits) or ``Evaluation``
    (field 2 is the eave path index, a varint) messages into ``buf``; ``offsets[i]:offsets[i+1]``
    is message i. Returns the number of bytes written.

    uav/eave are (n, N) grid point indices, converted to metres by the ``*_xm``/``*_ym``
    lookup tables; with non-empty ``eave2_xm``/``eave2_ym`` (two eaves: ``eave`` is the joint
    index, D35) the second eave's position is written too, as fields 15 and 16 of
    ``EpisodeTwoEaves`` / ``EvaluationTwoEaves``; action is (n, N) int; reward/secrecy are the
    float32 arrays viewed as (n, 4 N) uint8 (little-endian machine).
    Step arrays are written only where ``with_steps[i]``.

    With ``channel_id > 0`` each message is framed as a complete MCAP Message record (opcode
    0x05, u64 record length, u16 channel_id, u32 ``sequence[i]``, u64 ``log_time[i]`` as log
    and publish time, then the protobuf bytes), exactly as ``mcap.writer.Writer.add_message``
    writes it, and ``offsets`` delimit records.
    """
    n = key1.shape[0]
    n_slots = uav.shape[1]
    empty = np.zeros(0, np.int32)
    two_eaves = eave2_xm.shape[0] > 0
    pos = 0
    framed = channel_id > 0
    for i in range(n):
        offsets[i] = pos
        if framed:
            pos += MESSAGE_HEADER_BYTES
        if key1[i] != 0:
            pos = _put_varint(buf, pos, (1 << 3) | WT_VARINT)
            pos = _put_varint(buf, pos, key1[i])
        if key2_double:
            if key2_bits[i] != 0:
                pos = _put_varint(buf, pos, (2 << 3) | WT_FIXED64)
                pos = _put_fixed64(buf, pos, key2_bits[i])
        elif key2_int[i] != 0:
            pos = _put_varint(buf, pos, (2 << 3) | WT_VARINT)
            pos = _put_varint(buf, pos, key2_int[i])
        if ret_bits[i] != 0:
            pos = _put_varint(buf, pos, (3 << 3) | WT_FIXED64)
            pos = _put_fixed64(buf, pos, ret_bits[i])
        if avg_bits[i] != 0:
            pos = _put_varint(buf, pos, (4 << 3) | WT_FIXED64)
            pos = _put_fixed64(buf, pos, avg_bits[i])
        if landed[i]:
            pos = _put_varint(buf, pos, (5 << 3) | WT_VARINT)
            pos = _put_varint(buf, pos, 1)
        if landing_slot[i] != 0:
            pos = _put_varint(buf, pos, (6 << 3) | WT_VARINT)
            pos = _put_varint(buf, pos, landing_slot[i])
        if steps[i] != 0:
            pos = _put_varint(buf, pos, (7 << 3) | WT_VARINT)
            pos = _put_varint(buf, pos, steps[i])
        # the field numbers as int64 values, not literal constants: numba would compile each
        # helper once per literal argument, i.e. once per field
        if with_steps[i] and n_slots > 0:
            pos = _put_packed_sint32(buf, pos, np.int64(8), uav[i], uav_xm, n_slots)
            pos = _put_packed_sint32(buf, pos, np.int64(9), uav[i], uav_ym, n_slots)
            pos = _put_packed_sint32(buf, pos, np.int64(10), eave[i], eave_xm, n_slots)
            pos = _put_packed_sint32(buf, pos, np.int64(11), eave[i], eave_ym, n_slots)
            pos = _put_packed_sint32(buf, pos, np.int64(12), action[i], empty, n_slots)
            pos = _put_packed_float(buf, pos, np.int64(13), reward_bytes[i], n_slots)
            pos = _put_packed_float(buf, pos, np.int64(14), secrecy_bytes[i], n_slots)
            if two_eaves:
                pos = _put_packed_sint32(buf, pos, np.int64(15), eave[i], eave2_xm, n_slots)
                pos = _put_packed_sint32(buf, pos, np.int64(16), eave[i], eave2_ym, n_slots)
        if framed:
            _put_message_header(buf, offsets[i], pos - offsets[i] - 9, channel_id, sequence[i],
                                log_time[i])
    offsets[n] = pos
    return pos


@numba.njit(cache=True, inline="always")
def _put_uint(buf, pos, v, nbytes):
    for k in range(nbytes):
        buf[pos + k] = (v >> (8 * k)) & 0xFF


@numba.njit(cache=True)
def _put_message_header(buf, pos, length, channel_id, sequence, log_time):
    buf[pos] = OP_MESSAGE
    _put_uint(buf, pos + 1, np.int64(length), 8)
    _put_uint(buf, pos + 9, np.int64(channel_id), 2)
    _put_uint(buf, pos + 11, np.int64(sequence), 4)
    _put_uint(buf, pos + 15, np.int64(log_time), 8)
    _put_uint(buf, pos + 23, np.int64(log_time), 8)


def max_message_bytes(n_slots: int, eave_count: int = 1) -> int:
    """Upper bound of one encoded Episode/Evaluation message (of ``eave_count`` eaves), with its
    MCAP record header."""
    scalars = 7 * (1 + 10)
    n_int = 5 if eave_count == 1 else 7
    arrays = n_int * (1 + 5 + 5 * n_slots) + 2 * (1 + 5 + 4 * n_slots)
    return MESSAGE_HEADER_BYTES + scalars + arrays
