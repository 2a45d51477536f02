"""The segment driver of a sampled plain-Python controller (issue 18, items 3-4).

Between two instants at which something sampled happens the compiled engine integrates the
whole continuous system (plant, thruster chains, observer) with the command held constant:
the command is the constant of the thrust schedule, which the loop reads as ``tau_cmd``
with its controller code :data:`~auvtrack.sim.loop.EXTERNAL`. At each such instant, in this
order (docs/python-controllers.md, "Time"):

1. at a sample instant t_k = t0 + k T the measurement is taken: the state, the reference and
   the loop's signals as they arrive at t_k (under the command held until then);
2. a delayed command whose time has come takes effect (the held wrench changes);
3. at a sample instant, the user's ``update`` is called with that measurement, and its
   command is held from t_k (no delay) or queued for t_k + delay.

Sample instants and effect instants are whole numbers of the engine's steps from t0, so they
are points of its grid (:func:`auvtrack.sim.integrators.rk4_run` is called once per segment
on the run's own grid, with the mass jumps and other breakpoints inside a segment as in a
continuous run). What the result records is what was applied: the held command at every log
point (right-continuous: at an instant where the command changes, the new one) and the
controller's own channels as it last reported them.

The loop over segments is compiled (:func:`run_segments`): it stays in compiled code from
segment to segment and calls back into Python at each sampled instant, through a C function
pointer (a ``ctypes`` callback handed in as a numba first-class function), so the loop's
context is unboxed once per chunk of log points instead of once per sample. The callback
runs the Python part: the delayed commands, the user's ``update``, the checks of its
command, the hold. The per-segment driver in Python (:func:`drive_per_segment`) is kept as
the reference that the compiled one reproduces bit for bit (tests/sim/test_compiled_driver.py).
"""

from __future__ import annotations

import ctypes
import itertools
import math
import time
import zlib
from collections import deque
from typing import Any

import numba.experimental.function_type  # noqa: F401  (typeof of a WrapperAddressProtocol)
import numpy as np
from numba import njit, types

from auvtrack.control.base import (
    Command,
    ControllerSetup,
    Measurement,
    PythonController,
    Sampled,
    user_traceback,
)
from auvtrack.control.speed_gradient import R_PROJECTION, project_matrices
from auvtrack.errors import ConfigError
from auvtrack.sim.integrators import OK, rk4_run
from auvtrack.sim.loop import (
    B_F,
    B_SAT,
    F_N_CTRL,
    F_SAMPLED,
    F_THRUST_CMD,
    SIG_F,
    SIG_SCALE,
    SIG_TAU_CMD,
    SIG_TAU_T,
    U_OFFSET,
    control_signals,
)
from auvtrack.sim.sensing_loop import SensingSuite, sensed_segment

#: Status of a run stopped by its Python controller (raised, or returned a bad command).
CONTROLLER_FAILED = "controller_failed"

#: numpy's float64 (native byte order): a command of this dtype is held without conversion.
_FLOAT64 = np.dtype(np.float64)

#: Tolerance, relative to the step, on whole numbers of steps (sample period, delay).
_WHOLE = 1e-9

#: Layout of the flat measurement buffer :func:`segment` fills (per-thruster blocks after
#: M_F, each n_thr long: thrust, then the voltage-saturation flags; then, for a sampled
#: compiled law, its command (6) and the derivative of its state at the last sample).
M_ETA, M_NU, M_ETA_R, M_DETA_R, M_DDETA_R, M_TAU_CMD, M_TAU_T = (6 * i for i in range(7))
M_SCALE = 42
M_F = 43


def measurement_size(n_thrusters: int, n_ctrl: int = 0) -> int:
    return M_F + 2 * n_thrusters + 6 + n_ctrl


@njit(cache=True, inline="always")
def _law_advance(x: np.ndarray, ctx: Any, period: float, meas: np.ndarray) -> None:
    """U_k = U_{k-1} + T U'_{k-1}, the derivative kept in ``meas`` at the last sample (zero
    before the first); with the speed-gradient law's projection on, U_k is put back into
    its balls (:func:`auvtrack.control.speed_gradient.project_matrices`)."""
    nc = ctx.flags[F_N_CTRL]
    base = meas.shape[0] - 6 - nc
    for i in range(nc):
        x[U_OFFSET + i] += period * meas[base + 6 + i]
    robust = ctx.gains
    if robust[7][R_PROJECTION] != 0.0:
        project_matrices(x[U_OFFSET : U_OFFSET + nc], robust[6], robust[8])


@njit(cache=True, inline="always")
def _law_evaluate(
    t: float, xl: np.ndarray, ctx: Any, scratch: np.ndarray, meas: np.ndarray
) -> None:
    """The law at (t, xl), the loop's ``sampled`` flag cleared for that evaluation only:
    its command into ``meas`` (after the thruster blocks) and its state derivative kept
    there for the next sample."""
    flags = ctx.flags
    nc = flags[F_N_CTRL]
    base = meas.shape[0] - 6 - nc
    flags[F_SAMPLED] = 0
    control_signals(t, t, xl, ctx, scratch)
    flags[F_SAMPLED] = 1
    sig = ctx.signals
    for i in range(6):
        meas[base + i] = sig[SIG_TAU_CMD + i]
    for i in range(nc):
        meas[base + 6 + i] = scratch[U_OFFSET + i]


@njit(cache=True)
def law_sample(
    t: float, x: np.ndarray, ctx: Any, period: float, scratch: np.ndarray, meas: np.ndarray
) -> None:
    """A compiled law at a sample instant t_k (:class:`auvtrack.control.base.Sampled`): its
    state advances by the derivative found at the last sample held over the period
    (:func:`_law_advance`), then the law is evaluated at (t_k, x) with U_k
    (:func:`_law_evaluate`)."""
    _law_advance(x, ctx, period, meas)
    _law_evaluate(t, x, ctx, scratch, meas)


@njit(cache=True)
def law_sample_at(
    t: float, x: np.ndarray, est: np.ndarray, ctx: Any, period: float, scratch: np.ndarray,
    meas: np.ndarray, xl: np.ndarray,
) -> None:  # fmt: skip
    """:func:`law_sample` with the law reading the estimate: its state advances in ``x``
    as there, then the law is evaluated at (t, xl), xl = x with the pose and velocity
    replaced by ``est`` (12,) (the filter's eta_n, nu_b; :mod:`auvtrack.sim.sensing_loop`).
    Called from Python at each sample instant, after the estimator."""
    _law_advance(x, ctx, period, meas)
    for i in range(x.shape[0]):
        xl[i] = x[i]
    for i in range(12):
        xl[i] = est[i]
    _law_evaluate(t, xl, ctx, scratch, meas)


@njit(cache=True)
def segment(
    x0: np.ndarray,
    t0: float,
    dt: float,
    begin: int,
    end: int,
    n_steps: int,
    t_final: float,
    breaks: np.ndarray,
    log_every: int,
    ctx: Any,
    t_log: np.ndarray,
    x_log: np.ndarray,
    chain_substeps: int,
    hist: np.ndarray,
    etd: Any,
    counts: np.ndarray,
    work: Any,
    measure: bool,
    meas: np.ndarray,
    law_period: float,
    inst: np.ndarray,
    sp: np.ndarray,
    tbuf: np.ndarray,
    knots: np.ndarray,
    kt: np.ndarray,
    sw: np.ndarray,
) -> tuple[int, int, float, int, int]:
    """One segment between sampled instants: :func:`~auvtrack.sim.integrators.rk4_run` for
    the grid steps ``begin <= k < end``, then (``measure``) the measurement at the segment's
    end into ``meas`` (layout ``M_*``): the state, the reference and its two derivatives, and
    the loop's signals under the command held over the segment (the left limits at the
    sample instant); with ``law_period`` > 0 (a sampled compiled law) then
    :func:`law_sample`. One compiled call per segment: the context is unboxed once.

    With sensor instants (``inst`` not empty) the steps are those of
    :func:`~auvtrack.sim.sensing_loop.sensed_segment`, which also takes the truth at the
    instants inside the segment into ``tbuf`` (``sp``, ``knots``, ``kt``, ``sw``: its
    arguments)."""
    if inst.shape[0] > 0:
        st, n_new, t_stop, bad, sub = sensed_segment(
            x0, t0, dt, begin, end, n_steps, t_final, breaks, log_every, ctx, t_log, x_log,
            chain_substeps, hist, etd, counts, work, inst, sp, tbuf, knots, kt, sw,
        )
    else:
        st, n_new, t_stop, bad, sub = rk4_run(
            x0, t0, dt, begin, end, n_steps, t_final, breaks, log_every, ctx, t_log, x_log,
            chain_substeps, hist, etd, counts, work,
        )
    if st == OK and measure:
        x = work[0]
        t = t_final if end == n_steps else t0 + end * dt
        control_signals(t, t, x, ctx, work[3])
        sig = ctx.signals
        eta_r = ctx.ctrl.ref
        held = ctx.thrust[0]
        n_thr = (meas.shape[0] - M_F - 6 - ctx.flags[F_N_CTRL]) // 2
        for i in range(6):
            meas[M_ETA + i] = x[i]
            meas[M_NU + i] = x[6 + i]
            meas[M_ETA_R + i] = eta_r[0, i]
            meas[M_DETA_R + i] = eta_r[1, i]
            meas[M_DDETA_R + i] = eta_r[2, i]
            meas[M_TAU_CMD + i] = held[i]
            meas[M_TAU_T + i] = sig[SIG_TAU_T + i]
        meas[M_SCALE] = sig[SIG_SCALE]
        for j in range(n_thr):
            meas[M_F + j] = sig[SIG_F + B_F * n_thr + j]
            meas[M_F + n_thr + j] = sig[SIG_F + B_SAT * n_thr + j]
        if law_period > 0.0:
            law_sample(t, x, ctx, law_period, work[3], meas)
    return st, n_new, t_stop, bad, sub


#: The compiled driver's state between its entries (:func:`run_segments`, int64 slots):
#: the index of the segment's start in the boundaries, log points in the chunk, whether the
#: last one is at a boundary (to be re-recorded after what happens there), whether to resume
#: at the segment (after an emit), points logged, sub-steps, the last segment's status, its
#: bad index.
S_I, S_N_ACC, S_PENDING, S_RESUME, S_N_LOG, S_SUBSTEPS, S_STATUS, S_BAD = range(8)
#: Why :func:`run_segments` returned: the run's end (or a segment's failure), a chunk to
#: emit, a progress report due, the controller failed.
R_DONE, R_EMIT, R_PROGRESS, R_FAILED = 0, 1, 2, 3
#: What the callback returns at a boundary: the controller failed, nothing changed, the
#: held command changed (the chain inputs jump: no extrapolation across).
CB_FAILED, CB_SAME, CB_CHANGED = 0, 1, 2

#: The callback's signature, int64(step), as a numba first-class function type.
CALLBACK_SIG = types.int64(types.int64)
_CALLBACK_PROTO = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)


class Callback(types.WrapperAddressProtocol):
    """A Python function ``f(step: int) -> int`` as a C function pointer that compiled code
    calls (numba's wrapper address protocol, typed :data:`CALLBACK_SIG`). A crossing costs
    0.16-0.22 us, against 1.1-1.8 us for an ``objmode`` block calling the same function
    (benchmarks/README.md, "Plain-Python controllers"). An exception must not leave ``f``: ctypes
    would print it and go on; :meth:`SampledDriver.at_boundary` catches every one."""

    def __init__(self, f: Any) -> None:
        self._cfunc = _CALLBACK_PROTO(f)  # kept alive as long as the pointer is used
        self._address = ctypes.cast(self._cfunc, ctypes.c_void_p).value

    def __wrapper_address__(self) -> int:
        return int(self._address or 0)

    def signature(self) -> Any:
        return CALLBACK_SIG


@njit(cache=True, inline="always")
def _record_held(
    j0: int, j1: int, held: np.ndarray, flags: np.ndarray, f_cmd: np.ndarray, gen: int,
    held_acc: np.ndarray, gen_acc: np.ndarray,
) -> None:
    """The rows ``j0 <= j < j1`` of the log's ``held`` (:meth:`SampledDriver.held_row`)
    and the channels' generation (``gen``) in effect there."""
    wide = held_acc.shape[1] > 6
    for j in range(j0, j1):
        for i in range(6):
            held_acc[j, i] = held[i]
        if wide:
            held_acc[j, 6] = float(flags[F_THRUST_CMD])
            for i in range(held_acc.shape[1] - 7):
                held_acc[j, 7 + i] = f_cmd[i]
        gen_acc[j] = gen


@njit(cache=True)
def run_segments(
    t0: float,
    dt: float,
    n_steps: int,
    t_final: float,
    breaks: np.ndarray,
    log_every: int,
    ctx: Any,
    chain_substeps: int,
    hist: np.ndarray,
    etd: Any,
    counts: np.ndarray,
    work: Any,
    meas: np.ndarray,
    law_period: float,
    bounds: np.ndarray,
    sample_every: int,
    t_acc: np.ndarray,
    x_acc: np.ndarray,
    held_acc: np.ndarray,
    gen_acc: np.ndarray,
    gen: np.ndarray,
    state: np.ndarray,
    t_stop: np.ndarray,
    chunk_logs: int,
    progress_every: int,
    progress_on: bool,
    callback: Any,
    inst: np.ndarray,
    sp: np.ndarray,
    tbuf: np.ndarray,
    knots: np.ndarray,
    kt: np.ndarray,
    sw: np.ndarray,
) -> int:
    """The loop of :func:`drive_per_segment` in compiled code: segment after segment
    (:func:`segment`, on the state ``work[0]``), calling ``callback(step)`` at every
    boundary after t0 (what is due, the controller's update, the hold: in Python) and
    recording the held command (and the channels' generation ``gen[0]``) at every log
    point, right-continuous as that loop does. It returns to Python, its place kept in
    ``state`` (``S_*``) and ``t_stop[0]``, when the chunk of ``chunk_logs`` points is full
    (R_EMIT: the caller emits it and empties the chunk), when a progress report is due
    (R_PROGRESS), when the controller failed (R_FAILED) and at the end or at a segment
    that failed (R_DONE): the same points of the loop, in the same order, as the Python
    driver."""
    x = work[0]
    held = ctx.thrust[0]
    f_cmd = ctx.ctrl.f_cmd
    flags = ctx.flags
    i = state[S_I]
    n_acc = state[S_N_ACC]
    pending = state[S_PENDING] != 0
    resume = state[S_RESUME] != 0
    n_log = state[S_N_LOG]
    substeps = state[S_SUBSTEPS]
    status = state[S_STATUS]
    bad = state[S_BAD]
    code = R_DONE
    last = bounds.shape[0] - 1
    while i < last:
        b = bounds[i]
        if not resume:
            if b > 0:
                got = callback(b)
                if got == CB_FAILED:
                    code = R_FAILED
                    break
                if got == CB_CHANGED:
                    hist[2, 0, 0] = 0.0
            if pending:
                # the point logged at b takes the command and the state from b on
                _record_held(n_acc - 1, n_acc, held, flags, f_cmd, gen[0], held_acc, gen_acc)
                for c in range(x.shape[0]):
                    x_acc[n_acc - 1, c] = x[c]
                pending = False
            if n_acc >= chunk_logs:
                resume = True
                code = R_EMIT
                break
        resume = False
        end = bounds[i + 1]
        measure = end % sample_every == 0 and end < n_steps
        status, n_new, t_s, bad, sub = segment(
            x, t0, dt, b, end, n_steps, t_final, breaks, log_every, ctx, t_acc[n_acc:],
            x_acc[n_acc:], chain_substeps, hist, etd, counts, work, measure, meas, law_period,
            inst, sp, tbuf, knots, kt, sw,
        )
        t_stop[0] = t_s
        substeps += sub
        if n_new:
            _record_held(n_acc, n_acc + n_new, held, flags, f_cmd, gen[0], held_acc, gen_acc)
            if end < n_steps and t_acc[n_acc + n_new - 1] == t0 + end * dt:
                pending = True
        n_acc += n_new
        n_log += n_new
        i += 1
        if status != OK:
            break
        if progress_on and ((i - 1) % progress_every == 0 or end == n_steps):
            code = R_PROGRESS
            break
    state[S_I] = i
    state[S_N_ACC] = n_acc
    state[S_PENDING] = 1 if pending else 0
    state[S_RESUME] = 1 if resume else 0
    state[S_N_LOG] = n_log
    state[S_SUBSTEPS] = substeps
    state[S_STATUS] = status
    state[S_BAD] = bad
    return code


#: What :func:`drive` passes as the measurement buffer to ask the engine's ``run_segment``
#: for the arguments of its segment call (:class:`SegmentCall`) instead of running it.
_CAPTURE = np.empty(0)


class SegmentCall:
    """The compiled entry of :func:`segment` that the engine's ``run_segment`` calls, which
    also hands its whole argument tuple back when asked (the measurement argument
    :data:`_CAPTURE`): so the compiled driver receives the run's segment arguments through
    the engine's ``run_segment`` unchanged."""

    __slots__ = ("entry",)

    def __init__(self, entry: Any) -> None:
        self.entry = entry

    def __call__(self, *args: Any) -> Any:
        if args[18] is _CAPTURE:
            return args
        return self.entry(*args)


def entry_point(dispatcher: Any, args: tuple[Any, ...]) -> Any:
    """The compiled overload of ``dispatcher`` for ``args``, as a callable that skips the
    dispatcher's type resolution on every call (about 3.5 us of the 9 us that entering
    :func:`segment` with the loop's context costs; benchmarks/bench_python_controller.py).
    Compiles (or loads from the cache) through the dispatcher first. The caller must pass
    arguments of these same types on every call: the segment driver does. For
    :func:`segment`, a :class:`SegmentCall`."""
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    dispatcher.compile(sig)
    overload = dispatcher.overloads.get(sig)
    entry = dispatcher if overload is None else overload.entry_point
    return SegmentCall(entry) if dispatcher is segment else entry


def steps_of(value: float, dt: float, key: str, what: str, given: float) -> int:
    """``value`` [s] as a whole number of engine steps ``dt``; a ConfigError naming ``key``
    and the value ``given`` there otherwise."""
    n = round(value / dt)
    if abs(n * dt - value) > _WHOLE * max(dt, value):
        k = max(1, math.ceil(value / dt))
        raise ConfigError(
            f"{what} {value:g} s must be a whole number of the engine's steps dt = {dt:g} s "
            f"(the engine lands on every sample and effect instant); e.g. integrator.dt = "
            f"{value / k:g}",
            key=key,
            value=given,
        )
    return n


class _LawOutput:
    """The "controller object" of a sampled compiled law: its command was computed in the
    compiled segment (:func:`law_sample`) and is read from the measurement buffer."""

    def __init__(self, driver: SampledDriver) -> None:
        self.driver = driver

    def reset(self, setup: ControllerSetup) -> None:
        pass

    def update(self, t: float, m: Measurement) -> np.ndarray:
        d = self.driver
        return d.buf[d.law_at : d.law_at + 6].copy()


class SampledDriver:
    """The held command and the controller's bookkeeping for one run.

    Parameters
    ----------
    ctrl : PythonController
    ctx : tuple
        The loop's context; its thrust schedule must be a constant (its ``p0`` is the held
        wrench).
    vehicle, reference, t0, dt, n_steps, seed, f_max :
        The run's.
    """

    def __init__(
        self,
        ctrl: PythonController | Sampled,
        ctx: Any,
        vehicle: Any,
        reference: Any,
        t0: float,
        dt: float,
        n_steps: int,
        seed: int,
        f_max: np.ndarray,
    ) -> None:
        ts = ctx.thrust
        if ts[1].shape[0] != 0:
            raise ConfigError(
                "a sampled controller and an open-loop thrust schedule cannot be combined",
                key="thrust",
            )
        self.ctrl, self.ctx, self.reference = ctrl, ctx, reference
        self.held = ts[0]  # the constant the loop reads as tau_cmd (written in place)
        self.held[:] = 0.0
        # per-thruster commands: the thrusts the loop reads instead of allocating, and the
        # flag that says they are in effect (tau_cmd is then their wrench B f)
        self.held_f = ctx.ctrl.f_cmd
        self.held_f[:] = 0.0
        self.flags = ctx.flags
        self.flags[F_THRUST_CMD] = 0
        self.thrust_cmd = False  # flags[F_THRUST_CMD] as a bool (written only when it changes)
        self.b = ctx.actuators.b
        self.t0, self.dt, self.n_steps = t0, dt, n_steps
        self.m = steps_of(
            ctrl.period, dt, "controller.rate_hz", "the sample period 1 / rate_hz =", ctrl.rate_hz
        )
        self.d = 0
        if ctrl.delay:
            self.d = steps_of(ctrl.delay, dt, "controller.delay", "the delay", ctrl.delay)
        if ctrl.delay >= n_steps * dt:
            raise ConfigError(
                f"longer than the run ({n_steps * dt:g} s): no command would take effect",
                key="controller.delay",
                value=ctrl.delay,
            )
        self.queue: deque[tuple[int, np.ndarray, np.ndarray | None]] = deque()
        n_thr = f_max.shape[0]
        self.n_thr = n_thr
        # the measurement: read-only views on one flat buffer that segment() refills
        self.law = isinstance(ctrl, Sampled)
        n_ctrl = int(ctx.flags[F_N_CTRL]) if self.law else 0
        self.buf = np.zeros(measurement_size(n_thr, n_ctrl))
        self.law_at = M_F + 2 * n_thr  # the sampled law's command in buf
        self.obj: Any = _LawOutput(self) if self.law else ctrl.obj  # type: ignore[union-attr]

        def view(a: int, n: int) -> np.ndarray:
            v = self.buf[a : a + n]
            v.flags.writeable = False
            return v

        self.meas = Measurement(
            t=t0,
            eta_n=view(M_ETA, 6),
            nu_b=view(M_NU, 6),
            eta_r_n=view(M_ETA_R, 6),
            eta_r_dot_n=view(M_DETA_R, 6),
            eta_r_ddot_n=view(M_DDETA_R, 6),
            tau_cmd_b=view(M_TAU_CMD, 6),
            tau_t_b=view(M_TAU_T, 6),
            f_thr=view(M_F, n_thr),
            alloc_scale=1.0,
            voltage_saturated=view(M_F + n_thr, n_thr),
        )
        name = ctrl.name.encode()
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name),)))
        self.setup = ControllerSetup(
            vehicle=vehicle,
            period=ctrl.period,
            delay=ctrl.delay,
            rng=rng,
            t0=t0,
            n_thrusters=n_thr,
            f_max=np.array(f_max, dtype=float),
            b_matrix=np.array(self.b, dtype=float),
        )
        self.channels: dict[str, np.ndarray] = {}
        self.channel_shapes: dict[str, tuple[int, ...]] = {}
        # the channels as of each report (a generation), for the compiled driver, which
        # records at each log point the generation in effect there (gen[0])
        self.gen = np.zeros(1, dtype=np.int64)
        self.snapshots: dict[int, dict[str, np.ndarray]] = {0: {}}
        self.callback_s = 0.0
        self.n_samples = 0
        self.failure: str | None = None
        self.error: BaseException | None = None  # raised in the callback, not the user's
        # sensors and the estimator (set by the assembly; auvtrack.sim.sensing_loop)
        self.sensing: SensingSuite | None = None
        self.x: np.ndarray | None = None  # the engine's state while it drives
        self._est = np.zeros(12)
        self._law_at: Any = None
        self._xl: np.ndarray | None = None
        self._scratch: np.ndarray | None = None

    def attach(self, sensing: SensingSuite) -> None:
        """Sense and estimate at every sample instant, before the controller's update
        (closed-loop.md's order: sensors, estimator, controller, hold)."""
        self.sensing = sensing
        self.meas.readings = sensing.last

    @property
    def reads_estimate(self) -> bool:
        """Whether the controller reads the filter's estimate instead of the truth."""
        return self.sensing is not None and self.sensing.spec.controller_reads == "estimate"

    def sensing_arrays(self, n: int) -> tuple[np.ndarray, ...]:
        """The sensing arguments of :func:`segment` for a state of n: the instants, the
        pointer, the truth buffer, the knots (a segment's steps + 2 rows), their instants
        and the scratch (empty arrays when nothing is sensed)."""
        su = self.sensing
        if su is None:
            return (np.zeros(0), np.zeros(2, dtype=np.int64), np.zeros((1, 1)),
                    np.zeros((1, n)), np.zeros(1), np.zeros((4, n)))  # fmt: skip
        steps = max(b - a for a, b in itertools.pairwise(self.boundaries()))
        return (su.inst, su.sp, su.tbuf, np.zeros((steps + 2, n)), np.zeros(steps + 2),
                np.zeros((4, n)))  # fmt: skip

    def _sense(self, t: float, x: np.ndarray) -> None:
        """The sensors and the filter to t; with the estimate read, the measurement's pose
        and velocity become the estimate's, and a compiled law is evaluated on it."""
        su = self.sensing
        assert su is not None
        w0 = time.perf_counter()
        su.consume()
        if self.reads_estimate:
            b = self.buf
            b[M_ETA : M_ETA + 6] = su.eta_hat
            b[M_NU : M_NU + 6] = su.nu_hat
            if self.law:
                self._est[0:6], self._est[6:12] = su.eta_hat, su.nu_hat
                if self._xl is None:
                    self._xl = np.empty(x.shape[0])
                    self._scratch = np.empty(x.shape[0])
                    args = (t, x, self._est, self.ctx, self.ctrl.period, self._scratch, b,
                            self._xl)  # fmt: skip
                    self._law_at = entry_point(law_sample_at, args)
                self._law_at(t, x, self._est, self.ctx, self.ctrl.period, self._scratch, b,
                             self._xl)  # fmt: skip
        su.wall_s += time.perf_counter() - w0

    def finish(self) -> None:
        """At the run's end: the sensor instants after the last sample."""
        if self.sensing is not None:
            w0 = time.perf_counter()
            self.sensing.finish()
            self.sensing.wall_s += time.perf_counter() - w0

    # ------------------------------------------------------------------------------------
    def boundaries(self) -> list[int]:
        """Grid indices where something sampled happens, in order (the run's end last)."""
        samples = range(0, self.n_steps, self.m)
        pts = set(samples)
        if self.d:
            pts |= {k + self.d for k in samples if k + self.d < self.n_steps}
        return [*sorted(pts), self.n_steps]

    def is_sample(self, step: int) -> bool:
        return step % self.m == 0 and step < self.n_steps

    def start(self, x0: np.ndarray) -> None:
        """``reset``, then the first sample at t0, where nothing has been applied yet (the
        signals of the measurement are zero)."""
        self.obj.reset(self.setup)
        b = self.buf
        b[M_ETA : M_ETA + 6] = x0[0:6]
        b[M_NU : M_NU + 6] = x0[6:12]
        eta_r, deta_r, ddeta_r = self.reference.evaluate(self.t0)
        b[M_ETA_R : M_ETA_R + 6] = eta_r
        b[M_DETA_R : M_DETA_R + 6] = deta_r
        b[M_DDETA_R : M_DDETA_R + 6] = ddeta_r
        if self.sensing is not None:
            self.sensing.start(x0, self.ctx)
            self.meas.estimate = self.sensing.estimate_view()
            self._sense(self.t0, x0)
        if self.law and not self.reads_estimate:
            law_sample(self.t0, x0, self.ctx, self.ctrl.period, np.empty(x0.shape[0]), b)
        self.update(0)

    def apply_due(self, step: int) -> bool:
        """The queued commands due at ``step`` take effect (the last one wins); True when the
        held wrench changed."""
        changed = False
        while self.queue and self.queue[0][0] <= step:
            _, tau, f = self.queue.popleft()
            self._hold(tau, f)
            changed = True
        return changed

    def _hold(self, tau: np.ndarray, f: np.ndarray | None) -> None:
        self.held[:] = tau
        if f is None:
            if self.thrust_cmd:
                self.flags[F_THRUST_CMD] = 0
                self.thrust_cmd = False
        else:
            self.held_f[:] = f
            self.flags[F_THRUST_CMD] = 1
            self.thrust_cmd = True

    def held_row(self, out: np.ndarray) -> None:
        """What is in effect, as a row of the monitors' ``held`` ((6,) with ideal actuators,
        else (7 + n,): the wrench, 1.0 when the thrusters are commanded directly, the
        thrusts)."""
        out[..., :6] = self.held
        if out.shape[-1] > 6:
            out[..., 6] = float(self.flags[F_THRUST_CMD])
            out[..., 7:] = self.held_f

    def at_boundary(self, step: int) -> int:
        """The callback of the compiled driver at a boundary ``step`` > 0, the measurement
        taken (when it is a sample instant): what is due takes effect, then the controller's
        update (:meth:`update`). CB_CHANGED when the held command changed, CB_SAME when not,
        CB_FAILED when the controller failed (``failure``) or anything raised here
        (``error``, raised again by :func:`drive` once out of compiled code: an exception
        must not cross the C callback)."""
        try:
            changed = self.apply_due(step) if self.queue else False
            if step % self.m == 0:
                if not self.update(step):
                    return CB_FAILED
                changed = changed or self.d == 0
            return CB_CHANGED if changed else CB_SAME
        except BaseException as exc:  # handed back to drive(), raised there
            self.error = exc
            return CB_FAILED

    def update(self, step: int) -> bool:
        """At a sample instant, the measurement in ``buf`` taken: call ``update``, hold its
        command (no delay) or queue it. False when the controller failed (``failure``)."""
        t = self.t0 + step * self.dt
        if step and self.sensing is not None:
            assert self.x is not None
            self._sense(t, self.x)
        self.meas.t = t
        self.meas.alloc_scale = float(self.buf[M_SCALE]) if step else 1.0
        w0 = time.perf_counter()
        try:
            out = self.obj.update(t, self.meas)
        except Exception as exc:
            self.callback_s += time.perf_counter() - w0
            tb = user_traceback(exc)
            self.failure = (
                f"controller {self.ctrl.label} raised at t = {t:.6g} s: "
                f"{type(exc).__name__}: {exc}" + (f"\n{tb}" if tb else "")
            )
            return False
        self.callback_s += time.perf_counter() - w0
        f = None
        if type(out) is Command:
            if out.channels:
                if not self._channels(out.channels, t):
                    return False
                g = int(self.gen[0]) + 1
                self.snapshots[g] = dict(self.channels)
                self.gen[0] = g
            if out.thrust is not None:
                f = self._thrusts(out, t)
                if f is None:
                    return False
            out = out.tau_b
        if (
            f is None
            and type(out) is np.ndarray
            and out.dtype is _FLOAT64
            and out.shape == (6,)
            and math.isfinite(sum(out.tolist()))  # a sum is finite when every entry is
        ):
            # the common case, a finite float64 wrench: held (copied) or queued at once
            self.n_samples += 1
            if self.d == 0:
                self.held[:] = out
                if self.thrust_cmd:
                    self.flags[F_THRUST_CMD] = 0
                    self.thrust_cmd = False
            else:
                self.queue.append((step + self.d, out.copy(), None))
            return True
        tau = self.b @ f if f is not None else self._command(out, t)
        if tau is None:
            return False
        self.n_samples += 1
        if self.d == 0:
            self._hold(tau, f)
        else:
            self.queue.append((step + self.d, tau, f))
        return True

    def _thrusts(self, out: Command, t: float) -> np.ndarray | None:
        """The per-thruster command of ``out`` checked: thrusters to command, a wrench not
        given beside it, the shape (n_thrusters,), finite."""
        who = f"controller {self.ctrl.label} at t = {t:.6g} s"
        if out.tau_b is not None:
            self.failure = (
                f"{who} returned a Command with both tau_b and thrust; give one: the wrench "
                "(allocated to the thrusters) or the thrust of each thruster"
            )
            return None
        if self.n_thr == 0:
            self.failure = (
                f"{who} commanded thrust per thruster, but the run has ideal actuators (no "
                "thrusters); set actuators.mode to 'allocated', 'static' or 'full'"
            )
            return None
        try:
            f = np.array(out.thrust, dtype=float)
        except (TypeError, ValueError) as exc:
            self.failure = f"{who} returned thrust {type(out.thrust).__name__}: {exc}"
            return None
        if f.shape != (self.n_thr,):
            self.failure = (
                f"{who} returned thrust of shape {f.shape}; the vehicle has {self.n_thr} "
                f"thrusters, so shape ({self.n_thr},) [N]"
            )
            return None
        if not np.isfinite(f).all():
            self.failure = f"{who} returned a non-finite thrust {f.tolist()}"
            return None
        return f

    def _command(self, out: Any, t: float) -> np.ndarray | None:
        if out is None:
            self.failure = (
                f"controller {self.ctrl.label} at t = {t:.6g} s returned no command (None, "
                "or a Command with neither tau_b nor thrust)"
            )
            return None
        if type(out) is np.ndarray and out.shape == (6,) and out.dtype == np.float64:
            tau = out.copy()  # the fast path of the common case (a float64 6-vector)
            if math.isfinite(sum(tau.tolist())):  # a sum is finite when every entry is
                return tau
        else:
            try:
                tau = np.array(out, dtype=float)
            except (TypeError, ValueError) as exc:
                self.failure = (
                    f"controller {self.ctrl.label} at t = {t:.6g} s returned "
                    f"{type(out).__name__}, not a wrench: {exc}"
                )
                return None
            if tau.shape != (6,):
                self.failure = (
                    f"controller {self.ctrl.label} at t = {t:.6g} s returned a command of "
                    f"shape {tau.shape}; a wrench has shape (6,) [N, N, N, N m, N m, N m]"
                )
                return None
        if not np.isfinite(tau).all():
            self.failure = (
                f"controller {self.ctrl.label} at t = {t:.6g} s returned a non-finite "
                f"command {tau.tolist()}"
            )
            return None
        return tau

    def _channels(self, chans: dict[str, Any], t: float) -> bool:
        for name, value in chans.items():
            arr = np.asarray(value, dtype=float)
            shape = self.channel_shapes.setdefault(str(name), arr.shape)
            if arr.shape != shape or arr.shape not in ((), (6,)):
                self.failure = (
                    f"controller {self.ctrl.label} at t = {t:.6g} s reported channel "
                    f"{name!r} of shape {arr.shape}; a channel is a number or a 6-vector, "
                    f"the same at every call (first: {shape})"
                )
                return False
            self.channels[str(name)] = arr.copy()
        return True


#: Whether :func:`drive` runs the compiled driver (:func:`run_segments`); False: the
#: per-segment driver in Python (:func:`drive_per_segment`), for comparisons.
COMPILED_DRIVER = True


def drive(
    driver: SampledDriver,
    x0: np.ndarray,
    run_segment: Any,
    work: tuple[np.ndarray, ...],
    hist: np.ndarray,
    log_every: int,
    chunk_logs: int,
    flush: Any,
    progress: Any,
    t_end: float,
) -> tuple[int, int, float, int, int]:
    """Integrate segment by segment between the driver's boundaries, the first sample (at
    t0) taken already (:meth:`SampledDriver.start`): :func:`drive_compiled` when
    ``run_segment`` calls a :class:`SegmentCall` (the engine's does) and
    :data:`COMPILED_DRIVER` is set, else :func:`drive_per_segment`; the two give the same
    bits. The arguments and what it returns are those of :func:`drive_per_segment`."""
    if COMPILED_DRIVER and driver.failure is None:
        n = x0.shape[0]
        args = run_segment(work[0], -1, -1, np.empty(0), np.empty((0, n)), False, _CAPTURE)
        if isinstance(args, tuple) and len(args) == 26:
            return drive_compiled(
                driver, x0, args, work, hist, log_every, chunk_logs, flush, progress, t_end
            )
    return drive_per_segment(
        driver, x0, run_segment, work, hist, log_every, chunk_logs, flush, progress, t_end
    )


def _channel_block(driver: SampledDriver, gens: np.ndarray) -> dict[str, np.ndarray]:
    """The controller's channels at log points whose generations are ``gens``
    (nondecreasing): each channel from the report in effect at each point, NaN before its
    first report; the channels the last of them knows, in the order of their first
    reports (as :func:`drive_per_segment` records them)."""
    if gens.shape[0] == 0:
        return {}
    lo, hi = int(gens[0]), int(gens[-1])
    if hi == 0:
        return {}
    snaps = driver.snapshots
    index = gens - lo
    out: dict[str, np.ndarray] = {}
    for name, last in snaps[hi].items():
        table = np.full((hi - lo + 1, *last.shape), np.nan)
        for g in range(lo, hi + 1):
            value = snaps[g].get(name)
            if value is not None:
                table[g - lo] = value
        out[name] = table[index]
    return out


def drive_compiled(
    driver: SampledDriver,
    x0: np.ndarray,
    seg_args: tuple[Any, ...],
    work: tuple[np.ndarray, ...],
    hist: np.ndarray,
    log_every: int,
    chunk_logs: int,
    flush: Any,
    progress: Any,
    t_end: float,
) -> tuple[int, int, float, int, int]:
    """:func:`drive_per_segment` with its loop compiled (:func:`run_segments`), given the
    arguments of the run's segment call (``seg_args``, from its :class:`SegmentCall`):
    the same calls of the controller, segments, log points, chunks, progress reports and
    result, bit for bit. It returns to Python once per chunk of ``chunk_logs`` log points
    and per progress report."""
    # the run's own arguments; the state, the steps, the log buffers, ``measure`` and the
    # measurement buffer in seg_args are those of drive()'s asking call
    (
        _, t0, dt, _, _, n_steps, t_final, breaks, _, ctx, _, _, chain_substeps, _, etd,
        counts, _, _, _, law_period, inst, sp, tbuf, knots, kt, sw,
    ) = seg_args
    meas = driver.buf
    bounds = np.array(driver.boundaries(), dtype=np.int64)
    seg_max = int(np.max(np.diff(bounds)))
    cap = chunk_logs + seg_max // log_every + 3
    n = x0.shape[0]
    t_acc, x_acc = np.empty(cap), np.empty((cap, n))
    held_acc = np.empty((cap, 6 if driver.n_thr == 0 else 7 + driver.n_thr))
    gen_acc = np.zeros(cap, dtype=np.int64)
    work[0][:] = x0
    state = np.zeros(8, dtype=np.int64)
    state[S_STATUS], state[S_BAD] = OK, -1
    t_stop = np.array([driver.t0])
    every = max(1, (bounds.shape[0] - 1) // 100)
    callback = Callback(driver.at_boundary)
    args = (
        t0, dt, n_steps, t_final, breaks, log_every, ctx, chain_substeps, hist, etd, counts,
        work, meas, law_period, bounds, driver.m, t_acc, x_acc, held_acc, gen_acc, driver.gen,
        state, t_stop, chunk_logs, every, progress is not None, callback, inst, sp, tbuf,
        knots, kt, sw,
    )
    driver.x = work[0]
    kernel = entry_point(run_segments, args)

    def emit(upto: int) -> None:
        if upto:
            flush(
                t_acc[:upto],
                x_acc[:upto],
                held_acc[:upto],
                _channel_block(driver, gen_acc[:upto]),
                int(state[S_STATUS]),
            )
            # what the next chunk can still refer to: the generation in effect now
            keep = int(gen_acc[upto - 1])
            for g in [g for g in driver.snapshots if g < keep]:
                del driver.snapshots[g]

    while True:
        code = kernel(*args)
        if driver.error is not None:
            raise driver.error
        if code == R_EMIT:
            emit(int(state[S_N_ACC]))
            state[S_N_ACC] = 0
        elif code == R_PROGRESS:
            progress(float(t_stop[0]), t_end)
        else:
            break
    driver.finish()
    emit(int(state[S_N_ACC]))
    return (
        int(state[S_STATUS]), int(state[S_N_LOG]), float(t_stop[0]), int(state[S_BAD]),
        int(state[S_SUBSTEPS]),
    )


def drive_per_segment(
    driver: SampledDriver,
    x0: np.ndarray,
    run_segment: Any,
    work: tuple[np.ndarray, ...],
    hist: np.ndarray,
    log_every: int,
    chunk_logs: int,
    flush: Any,
    progress: Any,
    t_end: float,
) -> tuple[int, int, float, int, int]:
    """Integrate segment by segment between the driver's boundaries, the first sample (at
    t0) taken already (:meth:`SampledDriver.start`), entering the compiled segment from
    Python at every boundary (the reference :func:`drive_compiled` reproduces).

    ``run_segment(x, begin, end, t_buf, x_buf, measure, meas)`` is the engine's compiled
    call for the grid steps ``begin <= k < end`` (:func:`segment`, logging into the buffers
    it is given from their start); ``work[0]`` holds the state after it. ``flush(t, x,
    held, channels, status)`` receives the log points in chunks of about ``chunk_logs``,
    each with the command in effect there (right-continuous) and the controller's channels
    as last reported.

    Returns (status, n_logged, t_stop, bad_index, n_substeps) as the compiled loop does;
    ``driver.failure`` is set when the controller stopped the run.
    """
    bounds = driver.boundaries()
    seg_max = max(b - a for a, b in itertools.pairwise(bounds))
    cap = chunk_logs + seg_max // log_every + 3
    n = x0.shape[0]
    t_acc, x_acc = np.empty(cap), np.empty((cap, n))
    held_acc = np.empty((cap, 6 if driver.n_thr == 0 else 7 + driver.n_thr))
    ch_acc: dict[str, np.ndarray] = {}
    x = work[0]
    x[:] = x0
    driver.x = x
    status, n_log, t_stop, bad, substeps = OK, 0, driver.t0, -1, 0
    n_acc, pending = 0, False
    every = max(1, len(bounds) // 100)

    def record(a: int, b: int) -> None:
        driver.held_row(held_acc[a:b])
        for name, value in driver.channels.items():
            if name not in ch_acc:
                ch_acc[name] = np.full((cap, *value.shape), np.nan)
            ch_acc[name][a:b] = value

    def emit(upto: int) -> None:
        if upto:
            flush(
                t_acc[:upto],
                x_acc[:upto],
                held_acc[:upto],
                {k: v[:upto] for k, v in ch_acc.items()},
                status,
            )

    if driver.failure is not None:  # the controller failed at t0: the start alone
        t_acc[0], x_acc[0] = driver.t0, x0
        record(0, 1)
        driver.finish()
        emit(1)
        return status, 1, driver.t0, bad, 0
    for i, b in enumerate(bounds[:-1]):
        if b > 0:
            # the measurement was taken at the end of the last segment; then what is due
            # takes effect, then the controller's new command is held (or queued)
            changed = driver.apply_due(b)
            if driver.is_sample(b):
                if not driver.update(b):
                    break
                changed = changed or driver.d == 0
            if changed:
                hist[2, 0, 0] = 0.0  # the chain inputs jump: no extrapolation across
        if pending:
            # the point logged at b takes the command in effect from b on, and the state
            # from b on (a sampled law's state has just taken its step: right-continuous)
            record(n_acc - 1, n_acc)
            x_acc[n_acc - 1] = x
            pending = False
        if n_acc >= chunk_logs:
            emit(n_acc)
            n_acc = 0
        end = bounds[i + 1]
        status, n_new, t_stop, bad, sub = run_segment(
            x, b, end, t_acc[n_acc:], x_acc[n_acc:], driver.is_sample(end), driver.buf
        )
        substeps += sub
        if n_new:
            record(n_acc, n_acc + n_new)
            if end < driver.n_steps and t_acc[n_acc + n_new - 1] == driver.t0 + end * driver.dt:
                pending = True
        n_acc += n_new
        n_log += n_new
        if status != OK:
            break
        if progress is not None and (i % every == 0 or end == driver.n_steps):
            progress(t_stop, t_end)
    driver.finish()
    emit(n_acc)
    return status, n_log, t_stop, bad, substeps
