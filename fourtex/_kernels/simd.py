"""Four-lane float vectors for numba kernels: one RGBA texel per SIMD register.

Numba leaves LLVM's SLP vectoriser off (``NUMBA_SLP_VECTORIZE=0``, numba issue 8705),
so four scalar multiply-adds over a texel's channels stay four scalar instructions.
:class:`Lanes4` is a numba type whose machine form is an LLVM ``<4 x double>`` or
``<4 x float>`` vector: :func:`load4` reads a texel of a ``(P, 4)`` C-contiguous
array (channels zero-padded to 4, :func:`fourtex.sampling.filters.common.pack_levels`)
in one load (``load4(data, 4 * row)``), :func:`splat4` copies a scalar into all
lanes, ``u + v``, ``u - v``, ``u * v`` and ``w * v`` (``w`` a scalar of the lanes'
dtype) work lane by lane, :func:`lane` reads one lane back (lane 0 costs nothing: it
is the scalar register).

Each lane sees exactly the IEEE operations (no fast-math flags, no fused multiply-add)
that the same expression on scalars performs, so a kernel written with these vectors
returns the bits of its scalar, channel-by-channel form.
"""

from __future__ import annotations

import operator

from llvmlite import ir
from numba import types
from numba.extending import intrinsic, models, overload, register_model

__all__ = ["Lanes4", "load4", "lane", "splat4", "zeros4"]


class Lanes4(types.Type):
    """Four lanes of ``dtype`` (float32 or float64) in one SIMD vector."""

    def __init__(self, dtype):
        self.dtype = dtype
        super().__init__(name=f"Lanes4({dtype})")


@register_model(Lanes4)
class _Lanes4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, ir.VectorType(dmm.lookup(fe_type.dtype).get_value_type(), 4))


def _float(ty):
    return isinstance(ty, types.Float)


@intrinsic
def load4(typingctx, data, k):
    """``data[k // 4, 0:4]`` as a :class:`Lanes4`, for ``k = 4 * row``: ``data`` (P, 4)
    C-contiguous float32/64 (4 columns assumed, not checked), ``0 <= row < P`` (not
    checked, no negative-index wrap-around). ``k`` is the texel's first element, so
    loops that step through texels keep their offsets in elements and the load's
    address needs no multiplication."""
    if not (isinstance(data, types.Array) and data.ndim == 2 and data.layout == "C" and _float(data.dtype)
            and isinstance(k, types.Integer)):
        return None
    sig = Lanes4(data.dtype)(data, k)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [context.cast(builder, args[1], signature.args[1], types.intp)])
        vty = context.get_value_type(signature.return_type)
        # alignment of one element: the (P, 4) buffer's start need not be vector-aligned
        return builder.load(builder.bitcast(ptr, vty.as_pointer()), align=context.get_abi_sizeof(ptr.type.pointee))

    return sig, codegen


@intrinsic
def zeros4(typingctx, like):
    """Four zero lanes of the dtype of the float scalar ``like``."""
    if not _float(like):
        return None

    def codegen(context, builder, signature, args):
        return ir.Constant(context.get_value_type(signature.return_type), None)

    return Lanes4(like)(like), codegen


@intrinsic
def lane(typingctx, v, i):
    """Lane ``i`` (0..3) of ``v``."""
    if not (isinstance(v, Lanes4) and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        return builder.extract_element(args[0], args[1])

    return v.dtype(v, i), codegen


@intrinsic
def splat4(typingctx, x):
    """The float scalar ``x`` in all four lanes."""
    if not _float(x):
        return None

    def codegen(context, builder, signature, args):
        vty = context.get_value_type(signature.return_type)
        v = builder.insert_element(ir.Constant(vty, ir.Undefined), args[0], ir.Constant(ir.IntType(32), 0))
        splat = ir.Constant(ir.VectorType(ir.IntType(32), 4), None)
        return builder.shuffle_vector(v, ir.Constant(vty, ir.Undefined), splat)

    return Lanes4(x)(x), codegen


def _lanewise(op):
    @intrinsic
    def impl(typingctx, u, v):
        if not (isinstance(u, Lanes4) and u == v):
            return None

        def codegen(context, builder, signature, args):
            return getattr(builder, op)(args[0], args[1])

        return u(u, v), codegen

    return impl


_add = _lanewise("fadd")
_sub = _lanewise("fsub")
_mul = _lanewise("fmul")


@intrinsic
def _scale(typingctx, w, v):
    if not (isinstance(v, Lanes4) and w == v.dtype):
        return None

    def codegen(context, builder, signature, args):
        vty = context.get_value_type(signature.return_type)
        wv = builder.insert_element(ir.Constant(vty, ir.Undefined), args[0], ir.Constant(ir.IntType(32), 0))
        splat = ir.Constant(ir.VectorType(ir.IntType(32), 4), None)
        wv = builder.shuffle_vector(wv, ir.Constant(vty, ir.Undefined), splat)
        return builder.fmul(wv, args[1])

    return v(w, v), codegen


@overload(operator.add, inline="always")
def _ov_add(u, v):
    if isinstance(u, Lanes4) and u == v:
        return lambda u, v: _add(u, v)
    return None


@overload(operator.iadd, inline="always")
def _ov_iadd(u, v):
    if isinstance(u, Lanes4) and u == v:
        return lambda u, v: _add(u, v)
    return None


@overload(operator.sub, inline="always")
def _ov_sub(u, v):
    if isinstance(u, Lanes4) and u == v:
        return lambda u, v: _sub(u, v)
    return None


@overload(operator.isub, inline="always")
def _ov_isub(u, v):
    if isinstance(u, Lanes4) and u == v:
        return lambda u, v: _sub(u, v)
    return None


@overload(operator.mul, inline="always")
def _ov_mul(w, v):
    if isinstance(v, Lanes4) and w == v.dtype:
        return lambda w, v: _scale(w, v)
    if isinstance(v, Lanes4) and w == v:
        return lambda w, v: _mul(w, v)
    return None

