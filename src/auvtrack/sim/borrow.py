"""Borrowed arrays: the same data, shape and strides without a reference count.

Numba counts the references to every array it holds in a variable: each assignment,
argument and extraction from a tuple increments the count of the array's memory block, and
each variable's death decrements it, with an atomic instruction each (``lock inc`` /
``lock dec``: 10-20 ns on this project's 2-core x86 machine). LLVM's reference-count
pruning removes pairs only within simple control flow, so the right-hand side of the case
study (77 context arrays, calls to compiled kernels) kept about 80 increments and 110
decrements per evaluation; a sampling profile of a whole engine run found 28 % of the
process's time in them (``perf record`` on a warm ``simulate`` of the case study, the two
instructions after ``lock`` in ``NRT_incref`` / ``NRT_decref``).

:func:`borrow` returns an array (or a tuple of them, nested to any depth, with other members
passed through) whose memory-block pointer is null. Numba's ``NRT_incref`` and
``NRT_decref`` return at once on a null pointer, so every count update on it is a test and a
return. The type is unchanged, so a kernel that receives borrowed arrays is the same
compiled specialization as one that receives owned ones.

The contract, which the kernels keep: a borrowed array must not outlive its owner. It is
made at the top of a compiled function from that function's arguments (which its caller
owns for the length of the call), passed down to callees, and never returned, stored in a
container that outlives the call, or kept across calls.
"""

from __future__ import annotations

from typing import Any

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _borrowed(context: Any, builder: Any, ty: types.Type, value: Any) -> Any:
    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, value)
        dst = context.make_array(ty)(context, builder)
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        dst.itemsize = src.itemsize
        dst.nitems = src.nitems
        dst.meminfo = cgutils.get_null_value(src.meminfo.type)
        dst.parent = cgutils.get_null_value(src.parent.type)
        return dst._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [
            _borrowed(context, builder, t, builder.extract_value(value, i))
            for i, t in enumerate(ty.types)
        ]
        return context.make_tuple(builder, ty, items)
    return value


@intrinsic
def borrow(typingctx: Any, obj: types.Type) -> Any:
    """``obj`` (an array, or a tuple of arrays and other values) with every array's
    reference count pointer set to null (see the module docstring for the contract)."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return _borrowed(context, builder, sig.args[0], args[0])

    return obj(obj), codegen
