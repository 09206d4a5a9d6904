"""The training kernels' uniform draws: ``Generator.random()`` of numpy's PCG64, inlined.

numba's ``Generator.random()`` calls numpy's C function through a pointer on every draw: a call
that also makes the kernel save and restore its registers around it. :func:`uniform` computes
the same double in the kernel itself from the generator's state, which it reads and writes in
place (numpy's ``pcg64_random_t``: the 128-bit state, then the 128-bit increment): the state
advances by the LCG step ``state * M + inc`` (mod 2^128), the output is the XSL-RR of the new
state (the xor of its halves rotated right by its top 6 bits), and the double is its top 53 bits
times 2^-53, as numpy's ``pcg64_next_double`` computes it. The generator's 32-bit buffer is not
touched (a double never uses it). In CPython, :func:`uniform` is ``rng.random()`` itself, so the
pure-Python twin of a kernel checks the inlined stream against numpy's.

Only a ``PCG64`` bit generator has that state: :func:`check_generator` is the guard that the
chunk driver (:func:`replication.learning.train.drive`) runs before it calls a kernel.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic, overload

#: the multiplier of PCG64's 128-bit LCG (numpy's ``PCG_DEFAULT_MULTIPLIER_128``)
MULTIPLIER = (0x2360ED051FC65DA4 << 64) | 0x4385DF649FCCF645


def check_generator(rng: np.random.Generator) -> None:
    """TypeError unless ``rng`` draws from numpy's PCG64 (the state :func:`uniform` reads)."""
    if type(rng.bit_generator) is not np.random.PCG64:
        raise TypeError(f"the training kernels draw from PCG64, not "
                        f"{type(rng.bit_generator).__name__}")


def uniform(rng):
    """One uniform double in [0, 1) of ``rng`` (a PCG64 Generator): ``rng.random()``."""
    return rng.random()


@intrinsic
def _pcg64_double(typingctx, bitgen):
    """Advance the PCG64 state behind ``bitgen`` (numba's model of a bit generator: ``state``
    is the address of numpy's ``pcg64_state``, whose first member points to the 128-bit state
    and increment) by one step and return ``pcg64_next_double`` of it."""
    if not isinstance(bitgen, types.NumPyRandomBitGeneratorType):
        return None

    def codegen(context, builder, signature, args):
        proxy = cgutils.create_struct_proxy(signature.args[0])(context, builder, value=args[0])
        i64, i128 = ir.IntType(64), ir.IntType(128)
        holder = builder.inttoptr(proxy.state, i128.as_pointer().as_pointer())
        ptr = builder.load(holder)
        inc_ptr = builder.gep(ptr, [ir.Constant(ir.IntType(32), 1)])
        state = builder.load(ptr, align=8)
        inc = builder.load(inc_ptr, align=8)
        state = builder.add(builder.mul(state, ir.Constant(i128, MULTIPLIER)), inc)
        builder.store(state, ptr, align=8)
        high = builder.trunc(builder.lshr(state, ir.Constant(i128, 64)), i64)
        low = builder.trunc(state, i64)
        rot = builder.trunc(builder.lshr(state, ir.Constant(i128, 122)), i64)
        fshr = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i64, [i64, i64, i64]), "llvm.fshr.i64")
        word = builder.xor(high, low)
        out = builder.call(fshr, [word, word, rot])  # rotate right by rot
        top = builder.uitofp(builder.lshr(out, ir.Constant(i64, 11)), ir.DoubleType())
        return builder.fmul(top, ir.Constant(ir.DoubleType(), 1.0 / 9007199254740992.0))

    return types.float64(bitgen), codegen


@overload(uniform, inline="always")
def _uniform_jit(rng):
    if isinstance(rng, types.NumPyRandomGeneratorType):
        def impl(rng):
            return _pcg64_double(rng.bit_generator)
        return impl
    return None
