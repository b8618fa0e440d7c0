"""Two float64 lanes as one LLVM ``<2 x double>`` value in numba: for code that evaluates one function at two points.

Numba has no vector type, and LLVM's SLP vectoriser leaves two interleaved copies of a long straight-line function
scalar (checked: the feedback-linearisation law's two ends of the central difference on panda_flex, 630 ns as two
calls or as one interleaved function). Written with this type, each operation is one packed SSE2 instruction
(``addpd``, ``mulpd``, ...) on both lanes: 348 ns for both ends, this machine. Each lane's arithmetic is the IEEE
operation of the scalar code (packed add, subtract, multiply, divide and negate round as their scalar forms), so a
lane's results are the scalar function's bit for bit (``tests/test_sx_numba.py``); sine, cosine and square root
are taken lane by lane with ``math``'s functions.

Used only by the code :func:`fjr_mujoco.compiled.sx_numba.numba_source` writes with ``paired=...``.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic, models, register_model


class F64x2Type(types.Type):
    """numba type of a pair of float64 lanes."""

    def __init__(self):
        super().__init__(name="F64x2")


f64x2 = F64x2Type()
_VEC = ir.VectorType(ir.DoubleType(), 2)
_I32 = ir.IntType(32)


@register_model(F64x2Type)
class _F64x2Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VEC)


def _insert(builder, lo, hi):
    v = ir.Constant(_VEC, ir.Undefined)
    v = builder.insert_element(v, lo, ir.Constant(_I32, 0))
    return builder.insert_element(v, hi, ir.Constant(_I32, 1))


@intrinsic
def pair(typingctx, lo, hi):
    """(lo, hi) as one vector."""
    def codegen(context, builder, signature, args):
        return _insert(builder, args[0], args[1])
    return f64x2(types.float64, types.float64), codegen


@intrinsic
def splat(typingctx, x):
    """(x, x)."""
    def codegen(context, builder, signature, args):
        return _insert(builder, args[0], args[0])
    return f64x2(types.float64), codegen


def _lane(k: int):
    @intrinsic
    def lane(typingctx, v):
        def codegen(context, builder, signature, args):
            return builder.extract_element(args[0], ir.Constant(_I32, k))
        return types.float64(f64x2), codegen
    lane.__doc__ = f"lane {k} of a vector"
    return lane


lo, hi = _lane(0), _lane(1)


def _binary(op: str):
    @intrinsic
    def f(typingctx, a, b):
        def codegen(context, builder, signature, args):
            return getattr(builder, op)(args[0], args[1])
        return f64x2(f64x2, f64x2), codegen
    f.__doc__ = f"lane-wise IEEE {op[1:]}"
    return f


add, sub, mul, div = (_binary(op) for op in ("fadd", "fsub", "fmul", "fdiv"))


@intrinsic
def neg(typingctx, a):
    """lane-wise negation (the sign bit, as scalar -x)."""
    def codegen(context, builder, signature, args):
        return builder.fneg(args[0])
    return f64x2(f64x2), codegen
