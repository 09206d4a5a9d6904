"""The kernels' inlined PCG64 draw (replication.learning.pcg) against numpy's Generator.random(),
and the visit-count dtype (replication.learning.qrow.visit_dtype)."""

import numba
import numpy as np
import pytest

from replication.learning import pcg, qrow


@numba.njit
def _draws(rng, out):
    for i in range(out.shape[0]):
        out[i] = pcg.uniform(rng)


@pytest.mark.parametrize("seed", [0, 7, 2**63 + 5])
def test_inlined_draws_are_numpys(seed):
    """The same doubles and the same generator state after them, and the stream continues."""
    ours, numpys = np.random.default_rng(seed), np.random.default_rng(seed)
    numpys.random()  # a 32-bit draw buffered in the state is left alone by both
    ours.random()
    ours.integers(0, 2**31, dtype=np.int32), numpys.integers(0, 2**31, dtype=np.int32)
    out = np.empty(200_000)
    _draws(ours, out)
    np.testing.assert_array_equal(out, numpys.random(200_000))
    assert ours.bit_generator.state == numpys.bit_generator.state
    assert ours.random() == numpys.random()


def test_uniform_in_cpython_is_generator_random():
    assert pcg.uniform(np.random.default_rng(3)) == np.random.default_rng(3).random()


def test_multiplier_is_pcg64s():
    """One LCG step by hand: numpy's state after one draw is state * M + inc (mod 2^128)."""
    rng = np.random.default_rng(11)
    before = rng.bit_generator.state["state"]
    rng.random()
    after = rng.bit_generator.state["state"]
    assert after["state"] == (before["state"] * pcg.MULTIPLIER + before["inc"]) % 2**128


def test_only_pcg64_is_accepted():
    pcg.check_generator(np.random.default_rng(0))
    with pytest.raises(TypeError, match="PCG64, not Philox"):
        pcg.check_generator(np.random.Generator(np.random.Philox(0)))


@pytest.mark.parametrize("size, dtype", [(1, np.uint16), (10_003, np.uint16),
                                         (65_536, np.uint16), (65_537, np.int32),
                                         (10_000_001, np.int32)])
def test_visit_dtype_holds_the_last_index(size, dtype):
    assert qrow.visit_dtype(np.zeros(size)) == np.dtype(dtype)
