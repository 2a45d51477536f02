"""Borrowed arrays (auvtrack.sim.borrow): the same memory, shape and strides, and a null
reference-count pointer, for arrays alone and inside nested tuples."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from auvtrack.sim.borrow import borrow


@intrinsic
def _counted(typingctx: Any, arr: types.Array) -> Any:
    """True when the array carries a reference-count pointer (numba's meminfo)."""

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.not_(cgutils.is_null(builder, ary.meminfo))

    return types.boolean(arr), codegen


@njit
def _probe(a: np.ndarray, nested: Any) -> tuple[bool, bool, bool, bool, float, int]:
    b = borrow(a)
    (c, (d, k)) = borrow(nested)
    # writes through the borrowed views land in the owners' memory
    b[1, 2] = -7.5
    d[3] = 42.0
    return _counted(a), _counted(b), _counted(c), _counted(d), c[0, 1] + b[0, 0], k


def test_borrowed_arrays_share_memory_and_carry_no_count() -> None:
    a = np.arange(12.0).reshape(3, 4)
    c = np.ones((2, 2))
    d = np.zeros(5)
    owned, *borrowed, total, k = _probe(a, (c, (d, 3)))
    assert owned  # an argument from Python is counted
    assert borrowed == [False, False, False]  # borrowed: alone and in nested tuples
    assert a[1, 2] == -7.5 and d[3] == 42.0
    assert total == 1.0 + 0.0 and k == 3  # other tuple members pass through


@njit
def _views(a: np.ndarray) -> tuple[float, float, int, int]:
    b = borrow(a)
    s = 0.0
    for i in range(b.shape[0]):
        for j in range(b.shape[1]):
            s += b[i, j] * (i + 1)
    return s, b[-1, -1], b.strides[0], b.strides[1]


def test_a_borrowed_view_keeps_shape_and_strides() -> None:
    base = np.arange(30.0).reshape(5, 6)
    a = base[1::2, ::3]  # non-contiguous
    s, last, s0, s1 = _views(a)
    assert s == float(np.sum(a * np.arange(1, a.shape[0] + 1)[:, None]))
    assert last == a[-1, -1]
    assert (s0, s1) == a.strides
