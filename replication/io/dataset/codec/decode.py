"""The numba decoder of Episode / Evaluation messages (wire format: :mod:`.codec`).

:func:`decode_rollouts` accepts any valid encoding of the same fields (packed or not, any order,
unknown fields skipped) and reports malformed input through a negative return code
(:data:`ERROR_TEXT`); it never reads or writes outside its arrays, whatever the input.
"""

from __future__ import annotations

import numba
import numpy as np

WT_VARINT, WT_FIXED64, WT_LEN, WT_FIXED32 = 0, 1, 2, 5  #: protobuf wire types
N_SCALARS = 8  #: scalar field numbers 1..7 (index 0 unused)
LAST_SCALAR_FIELD = 7
N_STEP_ARRAYS = 7  #: step arrays, field numbers 8..14; 8..12 sint32, 13..14 float
FIRST_ARRAY_FIELD = 8
FIRST_FLOAT_FIELD = 13
END_ARRAY_FIELD = FIRST_ARRAY_FIELD + N_STEP_ARRAYS
#: Two eaves (D35): eave 2's x, y are sint32 fields 15, 16, decoded into out_int rows 5, 6.
FIRST_EAVE2_FIELD = 15
END_EAVE2_FIELD = 17
N_EAVE2_ARRAYS = 2
EAVE2_ROW_SHIFT = FIRST_EAVE2_FIELD - 5  #: field - shift = the out_int row

# decoder error codes
ERR_TRUNCATED = -1
ERR_WIRE_TYPE = -2
ERR_LENGTH = -3
ERR_VARINT = -4
ERR_OUTPUT = -5
ERR_SECOND_EAVE = -6

ERROR_TEXT = {
    ERR_TRUNCATED: "message truncated",
    ERR_WIRE_TYPE: "unexpected protobuf wire type",
    ERR_LENGTH: "step array length differs from the scenario's slot count",
    ERR_VARINT: "malformed varint",
    ERR_OUTPUT: "output arrays too small for the rows requested",
    ERR_SECOND_EAVE: "a second eave's positions (fields 15-16) in a one-eave dataset",
}


# --------------------------------------------------------------------------- primitives
@numba.njit(cache=True, inline="always")
def _get_varint(data, pos, end):
    """(value, new pos); new pos < 0 on error."""
    v = np.uint64(0)
    shift = np.uint64(0)
    while True:
        if pos >= end:
            return np.uint64(0), ERR_TRUNCATED
        b = np.uint64(data[pos])
        pos += 1
        if shift >= np.uint64(64):
            return np.uint64(0), ERR_VARINT
        v |= (b & np.uint64(0x7F)) << shift
        if b < np.uint64(0x80):
            return v, pos
        shift += np.uint64(7)


@numba.njit(cache=True, inline="always")
def _get_fixed64(data, pos):
    v = np.uint64(0)
    for k in range(8):
        v |= np.uint64(data[pos + k]) << np.uint64(8 * k)
    return v


@numba.njit(cache=True, inline="always")
def _unzigzag(z):
    return np.int64(z >> np.uint64(1)) ^ -np.int64(z & np.uint64(1))


@numba.njit(cache=True, inline="always")
def _get_length(data, pos, end):
    """(byte length of a length-delimited field, new pos); new pos < 0 on error, also for a
    length past ``end`` (checked unsigned: a varint >= 2**63 must not turn negative)."""
    usize, pos = _get_varint(data, pos, end)
    if pos < 0:
        return np.int64(0), pos
    if usize > np.uint64(end - pos):
        return np.int64(0), ERR_TRUNCATED
    return np.int64(usize), pos


# --------------------------------------------------------------------------- fields
# Each reads one field's value at ``pos`` (after its tag) and returns the new pos, or an error
# code (< 0).

@numba.njit(cache=True, inline="always")
def _scalar(data, pos, end, wt, field, r, ints, bits):
    """Scalar field 1..7 into ints[r, field] (varint) or bits[r, field] (fixed64)."""
    if wt == WT_VARINT:
        v, pos = _get_varint(data, pos, end)
        if pos >= 0:
            ints[r, field] = np.int64(v)
        return pos
    if wt == WT_FIXED64:
        if end - pos < 8:
            return ERR_TRUNCATED
        bits[r, field] = _get_fixed64(data, pos)
        return pos + 8
    return ERR_WIRE_TYPE


@numba.njit(cache=True, inline="always")
def _sint32_array(data, pos, end, wt, j, row, r, n_slots, counts, out):
    """Values of step array j (a sint32 field, packed or not) appended to out[row, r]."""
    if wt == WT_LEN:
        size, pos = _get_length(data, pos, end)
        if pos < 0:
            return pos
        stop = pos + size
        c = counts[j]
        while pos < stop:
            if c >= n_slots:
                return ERR_LENGTH
            b = np.int64(data[pos])
            if b < 0x80:  # one-byte zigzag value
                out[row, r, c] = (b >> 1) ^ -(b & 1)
                pos += 1
            else:
                z, pos = _get_varint(data, pos, stop)
                if pos < 0:
                    return pos
                out[row, r, c] = _unzigzag(z)
            c += 1
        counts[j] = c
        return pos
    if wt == WT_VARINT:
        z, pos = _get_varint(data, pos, end)
        if pos < 0:
            return pos
        if counts[j] >= n_slots:
            return ERR_LENGTH
        out[row, r, counts[j]] = _unzigzag(z)
        counts[j] += 1
        return pos
    return ERR_WIRE_TYPE


@numba.njit(cache=True, inline="always")
def _float_array(data, pos, end, wt, j, r, n_slots, counts, out):
    """Raw bytes of step array j (a float field, packed or not) appended to out[j - 5, r]."""
    jf = j - (FIRST_FLOAT_FIELD - FIRST_ARRAY_FIELD)
    if wt == WT_LEN:
        size, pos = _get_length(data, pos, end)
        if pos < 0:
            return pos
        if size % 4 != 0:
            return ERR_TRUNCATED
        if counts[j] + size // 4 > n_slots:
            return ERR_LENGTH
        c4 = 4 * counts[j]
        out[jf, r, c4:c4 + size] = data[pos:pos + size]
        counts[j] += size // 4
        return pos + size
    if wt == WT_FIXED32:
        if end - pos < 4:
            return ERR_TRUNCATED
        if counts[j] >= n_slots:
            return ERR_LENGTH
        c4 = 4 * counts[j]
        out[jf, r, c4:c4 + 4] = data[pos:pos + 4]
        counts[j] += 1
        return pos + 4
    return ERR_WIRE_TYPE


@numba.njit(cache=True, inline="always")
def _skip(data, pos, end, wt):
    """Past a field that is not read (unknown, or a step array not wanted)."""
    if wt == WT_VARINT:
        _, pos = _get_varint(data, pos, end)
        return pos
    if wt == WT_FIXED64:
        return ERR_TRUNCATED if end - pos < 8 else pos + 8
    if wt == WT_FIXED32:
        return ERR_TRUNCATED if end - pos < 4 else pos + 4
    if wt == WT_LEN:
        size, pos = _get_length(data, pos, end)
        return pos if pos < 0 else pos + size
    return ERR_WIRE_TYPE


# --------------------------------------------------------------------------- messages
@numba.njit(cache=True, nogil=True)
def decode_rollouts(data, starts, lengths, rows, n_slots, n_eaves, want_steps, ints, bits,
                    has_steps, out_int, out_float):
    """Decode Episode/Evaluation messages ``data[starts[i]:starts[i]+lengths[i]]`` into row
    ``rows[i]`` of the outputs (rows < 0 are skipped), of a run with ``n_eaves`` eaves.

    ints[r, k] / bits[r, k]: scalar field k (1..7) as a varint / fixed64 bit pattern;
    out_int[j, r, :] the sint32 array of field 8 + j (j < 5), and with two eaves of field
    10 + j (j = 5, 6: eave 2's x, y); out_float[j, r, :] the raw bytes (float32 arrays viewed as
    uint8, 4 N per row) of field 13 + j (j < 2); has_steps[r] whether the step arrays were
    present (each array must then hold exactly n_slots values). With ``want_steps`` false the
    arrays are skipped (outputs may then be size 0 in every axis). A one-eave run's message
    holding field 15 or 16 is refused (:data:`ERR_SECOND_EAVE`), with or without ``want_steps``.
    Returns (0, 0), or (error code, message index) on failure.
    """
    counts = np.zeros(N_STEP_ARRAYS + N_EAVE2_ARRAYS, np.int64)  # values read of each array
    n_arrays = N_STEP_ARRAYS + (N_EAVE2_ARRAYS if n_eaves == 2 else 0)
    n_int = 5 + (N_EAVE2_ARRAYS if n_eaves == 2 else 0)
    n_data = data.shape[0]
    n_rows = ints.shape[0]
    if want_steps and (out_int.shape[0] < n_int or out_int.shape[1] < n_rows
                       or out_int.shape[2] < n_slots or out_float.shape[0] < 2
                       or out_float.shape[1] < n_rows or out_float.shape[2] < 4 * n_slots):
        return ERR_OUTPUT, 0
    for i in range(starts.shape[0]):
        r = rows[i]
        if r < 0:
            continue
        if r >= n_rows or r >= bits.shape[0] or r >= has_steps.shape[0]:
            return ERR_OUTPUT, i
        pos = starts[i]
        if pos < 0 or lengths[i] < 0 or lengths[i] > n_data - pos:
            return ERR_TRUNCATED, i
        end = pos + lengths[i]
        counts[:] = 0
        seen_arrays = False
        while pos < end:  # one field per pass (the field helpers are inlined)
            tag, pos = _get_varint(data, pos, end)
            if pos < 0:
                return pos, i
            field = np.int64(tag >> np.uint64(3))
            wt = np.int64(tag & np.uint64(7))
            j = field - FIRST_ARRAY_FIELD
            eave2 = FIRST_EAVE2_FIELD <= field < END_EAVE2_FIELD
            if eave2 and n_eaves != 2:
                return ERR_SECOND_EAVE, i
            if 1 <= field <= LAST_SCALAR_FIELD:
                pos = _scalar(data, pos, end, wt, field, r, ints, bits)
            elif want_steps and FIRST_ARRAY_FIELD <= field < FIRST_FLOAT_FIELD:
                pos = _sint32_array(data, pos, end, wt, j, j, r, n_slots, counts, out_int)
            elif want_steps and FIRST_FLOAT_FIELD <= field < END_ARRAY_FIELD:
                pos = _float_array(data, pos, end, wt, j, r, n_slots, counts, out_float)
            elif want_steps and eave2:
                pos = _sint32_array(data, pos, end, wt, j, field - EAVE2_ROW_SHIFT, r, n_slots,
                                    counts, out_int)
            else:
                if FIRST_ARRAY_FIELD <= field < END_ARRAY_FIELD or eave2:
                    seen_arrays = True
                pos = _skip(data, pos, end, wt)
            if pos < 0:
                return pos, i
        if not want_steps:
            has_steps[r] = seen_arrays
        elif not _step_arrays_complete(counts, n_arrays, n_slots):
            return ERR_LENGTH, i
        else:
            has_steps[r] = counts.sum() != 0
    return 0, 0


@numba.njit(cache=True, inline="always")
def _step_arrays_complete(counts, n_arrays, n_slots):
    """No step array at all, or every one of the first n_arrays with exactly n_slots values."""
    if counts.sum() == 0:
        return True
    for j in range(n_arrays):
        if counts[j] != n_slots:
            return False
    return True
