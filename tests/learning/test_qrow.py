"""The kernels' per-step helpers (replication.learning.qrow): the set-bit tables by hand, the
k-th action against the scan it replaces, and the row statistics under a mask."""

import numpy as np
import pytest

from replication.learning import qrow


def scan_nth(actions, frac):
    """The definition: the floor(n frac)-th (at most the last) of the n set bits, 0 if none."""
    set_bits = [a for a in range(5) if (actions >> a) & 1]
    if not set_bits:
        return 0
    return set_bits[min(int(frac * len(set_bits)), len(set_bits) - 1)]


def test_set_bit_tables_by_hand():
    assert qrow.ALL_ACTIONS == 0b11111
    assert qrow.COUNT[0] == 0 and qrow.COUNT[0b10110] == 3 and qrow.COUNT[0b11111] == 5
    np.testing.assert_array_equal(qrow.NTH[0b10110], [1, 2, 4, 0, 0])
    np.testing.assert_array_equal(qrow.NTH[0b00001], [0, 0, 0, 0, 0])
    np.testing.assert_array_equal(qrow.NTH[0b11111], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(qrow.NTH[0], [0, 0, 0, 0, 0])


@pytest.mark.parametrize("fn", [qrow.nth_action, qrow.nth_action.py_func], ids=["jit", "python"])
def test_nth_action_is_the_scan(fn):
    """Every action set, fractions at the bucket edges, 0 and 1 (x / ξ can round to 1)."""
    fracs = [0.0, 0.2, 0.25, 1 / 3, 0.5, np.nextafter(0.5, 0), 0.75, 0.8, 0.999999, 1.0]
    for actions in range(32):
        for frac in fracs:
            assert fn(actions, frac) == scan_nth(actions, frac), (actions, frac)
    assert fn(0b10110, 0.5) == 2 and fn(0b10110, 0.7) == 4 and fn(0b10110, 0.1) == 1


@pytest.mark.parametrize("fn", [qrow.row_stats, qrow.row_stats.py_func], ids=["jit", "python"])
def test_row_stats_under_a_mask(fn):
    q = np.zeros((1, 1, 1, 5))
    q[0, 0, 0] = [3.0, 7.0, 7.0, 1.0, 9.0]
    assert fn(q, 0, 0, 0, qrow.ALL_ACTIONS) == (9.0, 4, 1, 0b10000)
    assert fn(q, 0, 0, 0, 0b01111) == (7.0, 1, 2, 0b00110)  # action 4 masked: a tie of 1, 2
    assert fn(q, 0, 0, 0, 0b01001) == (3.0, 0, 1, 0b00001)


def test_prefetch_row_is_only_a_hint():
    """In CPython nothing; jitted, it compiles (llvm.prefetch of the row's first and last
    element) and changes nothing."""
    import numba

    @numba.njit
    def touch(a, r):
        qrow.prefetch_row(a, r)
        return a[r + np.uint64(4)]

    a = np.arange(2 * 3 * 4 * 5, dtype=np.int32)
    before = a.copy()
    r = qrow.row_start.py_func(1, np.uint32(2), np.uint32(3), np.uint64(60), np.uint64(20))
    assert r == np.ravel_multi_index((1, 2, 3, 0), (2, 3, 4, 5)) and r.dtype == np.uint64
    assert qrow.row_start(1, np.uint32(2), np.uint32(3), np.uint64(60), np.uint64(20)) == r
    assert qrow.prefetch_row(a, r) is None
    assert touch(a, r) == a[r + np.uint64(4)] == 119
    np.testing.assert_array_equal(a, before)


@pytest.mark.parametrize("fn", [qrow.row_stats_at, qrow.row_stats_at.py_func],
                         ids=["jit", "python"])
def test_row_stats_at_an_offset_is_row_stats(fn):
    q = np.zeros((2, 3, 4, 5))
    q[1, 2, 3] = [3.0, 7.0, 7.0, 1.0, 9.0]
    r = qrow.row_start.py_func(1, np.uint32(2), np.uint32(3), np.uint64(60), np.uint64(20))
    for b in (qrow.ALL_ACTIONS, 0b01111, 0b01001):
        assert fn(q.reshape(q.size), r, b) == qrow.row_stats.py_func(q, 1, 2, 3, b)
