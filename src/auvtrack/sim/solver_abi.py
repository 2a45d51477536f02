"""The constrained allocator behind a C function pointer, for the compiled loop.

numba links a copy of every kernel a kernel calls into its own machine code, and the loop
has about fifteen kernels that reach the allocation (the right-hand side, each step
function, the fixed-step driver, the segment drivers, the monitors). Called directly, the
active-set solver of :func:`auvtrack.actuators.constrained.allocate_constrained` was
compiled into each of them, and into a second variant of the whole loop kept apart for the
runs that use it: about two minutes of compilation from an empty cache. Called through a
pointer it is compiled once, as one C-callable function (:func:`solver_address`, built
on the first run that needs it and cached on disk like every kernel), and the loop is one
variant for every run: the loop holds the address in its context
(:class:`auvtrack.sim.loop.AllocationWork` ``solver``) and :func:`call_solver` calls it.

The C signature is 17 64-bit integers in, one out: the addresses of the arrays of
:func:`allocate_constrained` (each C-contiguous, float64 or int64 as that function takes
them), the warm-start flag (0 or 1), the iteration limit, the number of thrusters and the
lengths of the two workspaces (:func:`auvtrack.actuators.constrained.work_sizes`); it
returns the solver's status. The address is of this process: a context is built where it
runs (``ClosedLoop.build``) and never sent to another one.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import carray, cfunc, types
from numba.extending import intrinsic

from auvtrack.actuators.constrained import allocate_constrained

#: Number of integer arguments of the solver's C function.
N_ARGS = 17
SIGNATURE = types.int64(*([types.int64] * N_ARGS))


@intrinsic
def _f64_ptr(typingctx: Any, addr: Any) -> Any:
    """A float64 pointer from an address (an integer)."""
    if not isinstance(addr, types.Integer):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], ir.PointerType(ir.DoubleType()))

    return types.CPointer(types.float64)(addr), codegen


@intrinsic
def _i64_ptr(typingctx: Any, addr: Any) -> Any:
    """An int64 pointer from an address (an integer)."""
    if not isinstance(addr, types.Integer):
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], ir.PointerType(ir.IntType(64)))

    return types.CPointer(types.int64)(addr), codegen


@intrinsic
def call_solver(
    typingctx: Any,
    addr: Any,
    tau: Any,
    b_mat: Any,
    wrench_w: Any,
    levels: Any,
    effort_w: Any,
    lo: Any,
    hi: Any,
    warm: Any,
    max_iter: Any,
    f_out: Any,
    state: Any,
    fwork: Any,
    iwork: Any,
    info: Any,
    n: Any,
    nf: Any,
    ni: Any,
) -> Any:
    """Call the solver at ``addr`` (:func:`solver_address`) with the 17 integers of the
    module docstring; its status (int64). Every argument is a 64-bit integer (array
    addresses: ``a.ctypes.data``)."""
    args: tuple[Any, ...] = (tau, b_mat, wrench_w, levels, effort_w, lo, hi, warm, max_iter)
    args += (f_out, state, fwork, iwork, info, n, nf, ni)
    if not all(isinstance(a, types.Integer) and a.bitwidth == 64 for a in (addr, *args)):
        return None

    def codegen(context: Any, builder: Any, sig: Any, llargs: Any) -> Any:
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(i64, [i64] * N_ARGS)
        fptr = builder.inttoptr(llargs[0], fnty.as_pointer())
        return builder.call(fptr, list(llargs[1:]))

    return types.int64(addr, *args), codegen


def _solve(
    tau_a: int,
    b_a: int,
    wrench_w_a: int,
    levels_a: int,
    effort_w_a: int,
    lo_a: int,
    hi_a: int,
    warm: int,
    max_iter: int,
    f_a: int,
    state_a: int,
    fwork_a: int,
    iwork_a: int,
    info_a: int,
    n: int,
    nf: int,
    ni: int,
) -> int:
    """:func:`allocate_constrained` on the arrays at these addresses (module docstring)."""
    return allocate_constrained(
        carray(_f64_ptr(tau_a), (6,)),
        carray(_f64_ptr(b_a), (6, n)),
        carray(_f64_ptr(wrench_w_a), (6,)),
        carray(_i64_ptr(levels_a), (6,)),
        carray(_f64_ptr(effort_w_a), (n,)),
        carray(_f64_ptr(lo_a), (n,)),
        carray(_f64_ptr(hi_a), (n,)),
        warm != 0,
        max_iter,
        carray(_f64_ptr(f_a), (n,)),
        carray(_i64_ptr(state_a), (n,)),
        carray(_f64_ptr(fwork_a), (nf,)),
        carray(_i64_ptr(iwork_a), (ni,)),
        carray(_i64_ptr(info_a), (4,)),
    )


_COMPILED: list[Any] = []


def solver_address() -> int:
    """The address of the solver's C function, compiled (or loaded from numba's cache) on
    the first call in this process; the loop of a run without the constrained allocation
    never asks for it."""
    if not _COMPILED:
        _COMPILED.append(cfunc(SIGNATURE, cache=True, error_model="numpy")(_solve))
    return int(_COMPILED[0].address)
