"""The per-step helpers that the Q-learning kernels of :mod:`replication.learning.kernel` inline:
the statistics of one Q row (the bootstrap max of Eq. (15), the greedy choice of Eq. (14)), the
k-th of a set of actions (exploration under the mask, Eq. (18), and greedy ties, D12), the
update of Eq. (15), and prefetch hints for a row read soon and for the rows of the five
successors of a point (CPython: no-ops, so the pure-Python twin runs the same code).

Action sets are bits (bit a = action a; :data:`ALL_ACTIONS` without the mask). The helpers take
Q and index scalars, never a slice Q[t, u, e] (an array view, whose reference counting costs more
than the rest of a step). The training kernel addresses rows by their unsigned offset in the
flat (C-order) Q, :func:`row_start`: the update of a row then reuses the offset the previous
step's bootstrap computed, the visit counts (of Q's shape) share it, and no index waits for three
dependent multiplications by the array's runtime shape.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic, overload

from replication.model.mdp import N_ACTIONS

# error_model="numpy": no zero-division checks in the hot loop (no divisor in the kernels can be
# zero: x / ξ only runs when x < ξ, and N - 1 - s >= 1); the arithmetic itself is unchanged.
JIT = dict(cache=True, error_model="numpy")
#: every action allowed (no mask)
ALL_ACTIONS = (1 << N_ACTIONS) - 1


def _set_bits_tables() -> tuple[np.ndarray, np.ndarray]:
    """(COUNT, NTH): ``COUNT[b]`` the number of bits set in b, ``NTH[b, k]`` the k-th (0-based)
    set bit of b for k < COUNT[b], else 0, for every action set b."""
    count = np.zeros(ALL_ACTIONS + 1, np.int64)
    nth = np.zeros((ALL_ACTIONS + 1, N_ACTIONS), np.int64)
    for b in range(ALL_ACTIONS + 1):
        set_bits = [a for a in range(N_ACTIONS) if (b >> a) & 1]
        count[b] = len(set_bits)
        nth[b, :len(set_bits)] = set_bits
    return count, nth


COUNT, NTH = _set_bits_tables()
#: the offsets of the five actions in a row, unsigned (uint64 + int64 is float64 in numba)
_OFF = tuple(np.uint64(a) for a in range(N_ACTIONS))


@numba.njit(inline="always", **JIT)
def row_stats(Q, t, u, e, b):
    """(max, first argmax, number of maxima, the maxima as bits) of row (t, u, e) over the
    actions set in the bits ``b`` (:data:`ALL_ACTIONS`: all five; a constant, the selects then
    vanish): the bootstrap term of Eq. (15) and the greedy choice of Eq. (14)
    (:func:`_stats`)."""
    return _stats(Q[t, u, e, 0], Q[t, u, e, 1], Q[t, u, e, 2], Q[t, u, e, 3], Q[t, u, e, 4], b)


@numba.njit(inline="always", **JIT)
def row_stats_at(Qf, r, b):
    """:func:`row_stats` of the row that starts at offset ``r`` of the flat (C-order) Q."""
    return _stats(Qf[r], Qf[r + _OFF[1]], Qf[r + _OFF[2]], Qf[r + _OFF[3]], Qf[r + _OFF[4]], b)


@numba.njit(inline="always", **JIT)
def row_start(t, u, e, plane, line):
    """Offset (unsigned) in the flat Q (T, U, E, 5) of row (t, u, e): ``plane`` = U E 5 and
    ``line`` = E 5 (``np.uint64``). The slot or slack term is added last: the UAV and eave
    terms do not wait for it."""
    return (np.uint64(u) * line + np.uint64(e) * np.uint64(N_ACTIONS)) + np.uint64(t) * plane


@numba.njit(inline="always", **JIT)
def _stats(q0, q1, q2, q3, q4, b):
    """The row statistics of five Q values: branch-free selects (data-dependent branches
    mispredict on learned Q values)."""
    q0 = q0 if b & 1 else -np.inf
    q1 = q1 if b & 2 else -np.inf
    q2 = q2 if b & 4 else -np.inf
    q3 = q3 if b & 8 else -np.inf
    q4 = q4 if b & 16 else -np.inf
    best = max(max(max(q0, q1), max(q2, q3)), q4)
    arg = 4
    arg = 3 if q3 == best else arg
    arg = 2 if q2 == best else arg
    arg = 1 if q1 == best else arg
    arg = 0 if q0 == best else arg
    count = (int(q0 == best) + int(q1 == best) + int(q2 == best) + int(q3 == best)
             + int(q4 == best))
    ties = (int(q0 == best) | (int(q1 == best) << 1) | (int(q2 == best) << 2)
            | (int(q3 == best) << 3) | (int(q4 == best) << 4))
    return best, arg, count, ties


@numba.njit(inline="always", **JIT)
def nth_action(actions, frac):
    """The floor(n frac)-th (0-based, at most the last) of the n actions set in the bits
    ``actions``, 0 if none: the exploring action of Eq. (18) under the mask (frac = x / ξ), or
    a uniform choice among tied greedy actions (D12, frac uniform). Two table reads
    (:data:`COUNT`, :data:`NTH`) instead of a scan whose branches depend on the draw."""
    n = COUNT[actions]
    k = min(int(frac * n), n - 1)
    return NTH[actions, k if k > 0 else 0]


@numba.njit(inline="always", **JIT)
def q_update(Qf, NVf, i, target, alpha, alpha_tab, alpha_mode):
    """Eq. (15): Q(s, a) += α (target - Q(s, a)) at offset ``i`` of the flat Q, α constant or by
    visit count (the flat ``NVf``, of Q's shape, counts the visits, ``alpha_tab`` holds α by
    count: ``Variant.params``)."""
    if alpha_mode == 1:
        nv = min(NVf[i] + 1, alpha_tab.shape[0] - 1)
        NVf[i] = nv
        al = alpha_tab[nv]
    else:
        al = alpha
    Qf[i] += al * (target - Qf[i])


def visit_dtype(alpha_tab: np.ndarray) -> np.dtype:
    """The dtype of the visit counts ``NV`` for the step-size table ``alpha_tab``: counts stop at
    its last index (:func:`q_update`), so uint16 holds them when that is at most 65,535 (half
    the bytes of int32: fewer cache misses on the row the next update reads), else int32."""
    return np.dtype(np.uint16 if alpha_tab.shape[0] - 1 <= np.iinfo(np.uint16).max
                    else np.int32)


@numba.njit(inline="always", **JIT)
def prefetch_successors(Qf, uav_next, u, e, t, plane, line):
    """Hint that the Q row (t, u', e) of one of the five points u' reached from u is read soon
    (none of them depends on a Q value, so the prefetches run ahead of the greedy choice)."""
    for a in range(N_ACTIONS):
        prefetch_row(Qf, row_start(t, np.uint32(uav_next[u, a]), e, plane, line))


def prefetch_row(arr, r):
    """Hint that the row at offset ``r`` of the flat ``arr`` (its five elements) is read soon
    (nothing else; in CPython, nothing at all: the jitted code prefetches its cache lines,
    :func:`_prefetch`)."""


@intrinsic
def _prefetch(typingctx, arr, i):
    """``llvm.prefetch`` (read, high locality, data) of element i of the 1-d ``arr``."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1):
        return None

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        index = context.cast(builder, args[1], signature.args[1], types.intp)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty,
                                            "llvm.prefetch." + i8p.intrinsic_name)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [index], wraparound=False)
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(arr, i), codegen


@overload(prefetch_row, inline="always")
def _prefetch_row_jit(arr, r):
    def impl(arr, r):  # the first and the last element: the row may straddle two cache lines
        _prefetch(arr, r)
        _prefetch(arr, r + _OFF[N_ACTIONS - 1])
    return impl
