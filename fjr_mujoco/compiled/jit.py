"""numba pieces every compiled module uses: a raw address as a pointer, and a call through a raw address."""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def ptr(typingctx, addr):
    """An int64 address as a void pointer (for numba.carray)."""
    sig = types.voidptr(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return sig, codegen


@intrinsic
def call_law(typingctx, addr, bp, t):
    """Call the C function ``void law(void *buffer, double t)`` at the int64 address ``addr`` with the int64
    address ``bp`` and the float64 ``t``: how the control callback, compiled once, runs a law compiled on its own
    (:func:`fjr_mujoco.compiled.codegen.law_entry`)."""
    sig = types.void(addr, bp, t)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [cgutils.voidptr_t, ir.DoubleType()])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [builder.inttoptr(args[1], cgutils.voidptr_t), args[2]])
        return context.get_dummy_value()
    return sig, codegen
