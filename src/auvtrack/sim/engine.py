"""The simulation engine: wires a vehicle, its inputs and environment to an integrator and
returns one labelled :class:`~auvtrack.sim.result.SimulationResult`.

This module is the open-loop plant (paper eqs. (1)-(2) with a given thrust wrench); the
closed loops of the controllers reuse the same right-hand side kernels.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from auvtrack.control.base import LoopLaw, PythonController, Sampled
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.environment import Current, Wrench
from auvtrack.dynamics.kinematics import (
    euler_from_quaternion,
)
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.sim.actuation import detection_report
from auvtrack.sim.attainable import attainable_report
from auvtrack.sim.closed_loop import PITCH_MARGIN, ClosedLoop, InitialState
from auvtrack.sim.integrators import (
    OK,
    RK4,
    SINGULAR_ATTITUDE,
    STATUS,
    ExponentialRK4,
    Integrator,
    MultirateRK4,
    ScipyReference,
    exponential_arrays,
    no_exponential,
    rk4_run,
    rk4_workspace,
    solve_ivp_run,
)
from auvtrack.sim.loop import (
    AC_MAX_ITER,
    AC_REUSED,
    AC_SOLVES,
    F_PEAK,
    IDEAL,
    PID,
    PK_ABS,
    PK_TIME,
    SPEED_GRADIENT,
)
from auvtrack.sim.monitors import (
    WRENCH_UNITS,
    actuator_channels,
    chain_channels,
    pid_channels,
    sampled_channels,
    speed_gradient_channels,
)
from auvtrack.sim.result import Channel, ResultWriter, SimulationResult
from auvtrack.sim.sampled import (
    CONTROLLER_FAILED,
    drive,
    entry_point,
    segment,
)

Controller = LoopLaw | PythonController | Sampled

#: Default logging interval of the adaptive matrices U when the log is faster [s].
ADAPTIVE_LOG_INTERVAL = 0.1
#: Log points per chunk of the monitors (the full state is kept for one chunk at a time).
MONITOR_CHUNK = 2000


#: Where the fixed-step engines measure the thrust error's running maximum (the result's
#: ``solver["thrust_error_peak"]``, full thrusters only).
THRUST_PEAK_RESOLUTION = (
    "every step's start and every chain sub-step's start of the multirate corrector "
    "sweeps (the points a step computes to its full order), and the log points"
)

#: Accuracy verified by the test suite for each integrator at its default settings.
VERIFIED_ACCURACY = {
    "rk4": (
        "RK4 at dt = 0.01 s against solve_ivp DOP853 (rtol = atol = 1e-10) on a 60 s open-loop "
        "RexROV manoeuvre with time-varying parameters: position and attitude error < 1e-6 "
        "(measured 1.1e-7 m); observed order 3 with quadratic drag (C^1 right-hand side), 4 "
        "without (tests/sim/test_integrators.py, docs/numerics.md)"
    ),
    "solve_ivp": "reference: local error controlled by rtol/atol as stated",
    "rk4+closed_loop": (
        "closed loop (speed-gradient law, computed torque or PID; ideal actuators, or "
        "allocation while it saturates), RK4 at dt = 0.005 s against solve_ivp DOP853 "
        "(rtol = atol = 1e-10) over 40 s of the sampling mission through a sample pickup: "
        "position and attitude error < 1e-6 (measured <= 2.6e-10 m with ideal actuators, "
        "<= 6.2e-7 m saturating) (tests/control/test_closed_loop.py)"
    ),
    "multirate_rk4+full": (
        "closed loop with full thruster dynamics and observer, multirate RK4 (dt = 0.005 s, "
        "20 chain sub-steps) against solve_ivp DOP853 (rtol = atol = 1e-10) over 3 s of the "
        "sampling mission through a 60 kg sample pickup: position and attitude error < 1e-6 "
        "(tests/sim/test_full_thrusters.py; whole mission vs RK4 at 1.25e-4 s: 4.0e-7 m, "
        "benchmarks/README.md)"
    ),
    "sampled": (
        "sampled plain-Python controller (zero-order hold, delay in whole steps) on the "
        "fixed-step engine: the held commands and delays reproduce the exact discrete closed "
        "loop of a double integrator (scipy.signal.cont2discrete with delay states) to "
        "1e-10; between samples the plant and thrusters integrate as in a continuous run "
        "with that engine (tests/sim/test_sampled.py)"
    ),
    "exponential_rk4+full": (
        "closed loop with full thruster dynamics and observer, exponential RK4 (Krogstad) at "
        "dt = 0.01 s, saturated steps by multirate RK4 steps of 5 ms, against solve_ivp "
        "DOP853 (rtol = atol = 1e-10): 3 s through a 60 kg pickup 3.8e-7 m, 4.1e-7 rad; 2 s "
        "with saturating allocation and voltages 3.3e-6 m, 1.0e-6 rad "
        "(tests/sim/test_exponential.py, docs/numerics.md)"
    ),
}


def simulate(
    vehicle: Vehicle,
    mission: Any = None,
    controller: Controller | None = None,
    *,
    actuators: Any = None,
    duration: float | None = None,
    initial_state: InitialState | None = None,
    thrust: Wrench | tuple[float, ...] | np.ndarray | None = None,
    cable: Wrench | tuple[float, ...] | np.ndarray | None = None,
    current: Current | None = None,
    integrator: Integrator | None = None,
    log_interval: float = 0.1,
    adaptive_log_interval: float | None = None,
    attitude: Literal["euler", "quaternion"] = "euler",
    pitch_margin: float = PITCH_MARGIN,
    seed: int = 0,
    scenario: dict[str, Any] | None = None,
    t0: float = 0.0,
    progress: Any = None,
    progress_every: float = 10.0,
    stream: str | Path | None = None,
    faults: Any = (),
    sensing: Any = None,
    sensing_base: Any = None,
) -> SimulationResult:
    """Simulate the vehicle (paper eqs. (1)-(2)) under a given thrust wrench.

    Parameters
    ----------
    vehicle : Vehicle
        Description with its parameter variations. Random variations and the random
        current are re-seeded from ``seed``, so a run depends only on its inputs and seed.
    mission : Mission or Reference, optional
        The reference path eta_r(t) for a controller. A Mission's events are applied:
        sample pickups and sloshing are added to the vehicle's variations, current and
        cable events to ``current`` and ``cable``.
    controller : SpeedGradient, ComputedTorque or PID, optional
        Closed loop with this controller (then ``mission`` is required and ``thrust``
        must not be given); open loop under ``thrust`` otherwise.
    actuators : ActuatorSetup, optional
        Thrust allocation with saturation and optionally the static thruster
        characteristic (:class:`auvtrack.actuators.ActuatorSetup`); ideal actuators (the
        vehicle receives the commanded wrench) by default.
    duration : float, optional
        Simulated time [s], > 0; defaults to the mission's duration.
    initial_state : InitialState, optional
        Defaults to rest at the origin.
    thrust, cable : Wrench or (6,) array, optional
        Thrust wrench tau_t(t) and cable wrench tau_c(t), body frame [N, N m].
    current : Current, optional
        Ocean current (NED).
    integrator : ExponentialRK4, RK4, MultirateRK4 or ScipyReference, optional
        Defaults to ``ExponentialRK4(dt=0.01)`` (the fast engine; classical RK4 at the same
        step when there are no thruster chains).
    log_interval : float
        Logging interval [s]; for RK4 a whole multiple of its step.
    adaptive_log_interval : float, optional
        Logging interval of the adaptive matrices U [s], a whole multiple of
        ``log_interval``; by default every log point, or when the log is faster than
        :data:`ADAPTIVE_LOG_INTERVAL` the fewest log intervals spanning it (612 numbers a
        point: at 100 Hz they would be most of a run's memory). Every other channel is
        logged at ``log_interval``.
    attitude : {"euler", "quaternion"}
        Attitude representation of the plant state. With Euler angles the run stops with
        status ``failed`` when |theta| comes within ``pitch_margin`` [rad] of 90 deg.
    seed : int
    scenario : dict, optional
        Provenance recorded in the result.
    progress : callable, optional
        ``progress(t, t_end)`` called after every ``progress_every`` simulated seconds (RK4).
    stream : str or Path, optional
        Write the channels to this netCDF file chunk by chunk as the run advances, instead
        of keeping them in memory: the run's memory then does not grow with its length or
        log rate. The returned result holds the instants, status and solver statistics and
        reads a channel from the file when it is asked for; the file is unfinished (no
        ``status`` attribute) until the run returns, and is deleted if it raises. It must
        not exist yet (ConfigError otherwise). Give it a name that says it is unfinished
        and its final one with :meth:`SimulationResult.save`, which moves it.
    faults : sequence of ThrusterFault, optional
        Physical thruster faults (:mod:`auvtrack.actuators.faults`, docs/faults.md), added
        to a Mission's ``thruster_fault`` events; they need thrusters (``actuators``).
    sensing : SensingSpec, optional
        Sensors and an estimator (:class:`auvtrack.sensing.setup.SensingSpec`,
        docs/estimation.md, "In the closed loop"); they need a sampled controller.
        ``sensing_base``: the folder relative sensor files are read against.

    Returns
    -------
    SimulationResult
        Channels ``eta_n``, ``nu_b``, ``tau_t_b``, ``tau_c_b``, ``vc_n``, ``mass``, ``r_g_b``,
        ``r_b_b`` (and ``q_nb`` with quaternions); status and message say whether and why
        the run stopped early.
    """
    if not log_interval > 0.0:
        raise ConfigError("must be > 0", key="log_interval", value=log_interval)
    loop = ClosedLoop.build(
        vehicle,
        mission,
        controller,
        actuators=actuators,
        duration=duration,
        initial_state=initial_state,
        thrust=thrust,
        cable=cable,
        current=current,
        integrator=integrator,
        attitude=attitude,
        pitch_margin=pitch_margin,
        seed=seed,
        t0=t0,
        faults=tuple(faults),
        sensing=sensing,
        sensing_base=sensing_base,
    )
    return run_loop(
        loop,
        log_interval=log_interval,
        adaptive_log_interval=adaptive_log_interval,
        scenario=scenario,
        progress=progress,
        progress_every=progress_every,
        stream=stream,
    )


def run_loop(
    loop: ClosedLoop,
    *,
    log_interval: float = 0.1,
    adaptive_log_interval: float | None = None,
    scenario: dict[str, Any] | None = None,
    progress: Any = None,
    progress_every: float = 10.0,
    stream: str | Path | None = None,
) -> SimulationResult:
    """Drive a built :class:`ClosedLoop` (integrate it, the monitors chunk by chunk) and
    record its result; the parameters are those of :func:`simulate`."""
    if not log_interval > 0.0:
        raise ConfigError("must be > 0", key="log_interval", value=log_interval)
    # the assembly's parts, by the names the drive and the record below use
    vehicle, reference = loop.vehicle, loop.reference
    digital, law, ctrl_kind = loop.controller, loop.law, loop.controller_code
    controller = law if law is not None else digital
    law_fields, actuators, chain, ctx = loop.context_fields, loop.actuators, loop.chain, loop.ctx
    x0, breaks, t0, t_end = loop.x0, loop.breaks, loop.t0, loop.t_end
    duration, attitude, seed, integ = loop.duration, loop.attitude, loop.seed, loop.integrator
    cos_limit, pitch_margin, driver = loop.cos_pitch_limit, loop.pitch_margin, loop.driver
    act_mode = IDEAL if actuators is None else actuators.mode_code

    # the adaptive matrices (612 numbers a point) at a coarser rate when the log is fast
    if adaptive_log_interval is None:
        # every log point, or the fewest whole log intervals spanning ADAPTIVE_LOG_INTERVAL
        u_every = max(1, math.ceil(ADAPTIVE_LOG_INTERVAL / log_interval - 1e-9))
    else:
        u_every = round(adaptive_log_interval / log_interval)
        if u_every < 1 or abs(u_every * log_interval - adaptive_log_interval) > 1e-9 * (
            adaptive_log_interval
        ):
            raise ConfigError(
                f"must be a whole multiple of log_interval {log_interval:g} s",
                key="adaptive_log_interval",
                value=adaptive_log_interval,
            )
    coords: dict[str, list[str]] = {}
    if actuators is not None:
        coords["thruster"] = [str(i) for i in range(actuators.n_thrusters)]
    if law is not None:
        coords.update(law.coords())
    if driver is not None:
        coords["dof"] = ["surge", "sway", "heave", "roll", "pitch", "yaw"]
        if driver.sensing is not None:
            coords.update(driver.sensing.coords())
    gains = law_fields.get("gains") if ctrl_kind == SPEED_GRADIENT else None
    monitor_s = [0.0]

    def monitors(
        t_log: np.ndarray,
        x_log: np.ndarray,
        index0: int,
        st: int,
        held: np.ndarray | None = None,
        ctrl_channels: dict[str, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, dict[str, Channel]]:
        """Every channel at the log points (t_log, x_log), the ``index0``-th of the run on;
        ``held``, ``ctrl_channels``: a sampled controller's command in effect at each point
        and its own channels (:mod:`auvtrack.sim.sampled`)."""
        w0 = _time.perf_counter()
        # a run that diverged logged huge (finite) states before it stopped: the monitors
        # of those instants overflow to inf, which is what they are
        quiet = np.errstate(over="ignore", invalid="ignore") if st != OK else nullcontext()
        with quiet:
            channels = _channels(vehicle, t_log, x_log, attitude)
            act_ch, sig = actuator_channels(
                ctx,
                t_log,
                x_log,
                None if actuators is None else actuators.f_max,
                act_mode != IDEAL and getattr(actuators, "static", False),
                held,
                actuators is not None and actuators.detector.active,
            )
            channels.update(act_ch)
            if chain is not None:
                channels.update(chain_channels(chain, x_log, sig, actuators.f_max))
            channels["tau_c_b"] = Channel(sig["tau_c"], WRENCH_UNITS, ("wrench",), "cable wrench")
            channels["vc_n"] = Channel(
                sig["vc_n"], "m/s", ("xyz",), "ocean current velocity in NED"
            )
            if ctrl_kind == SPEED_GRADIENT and reference is not None:
                channels.update(
                    speed_gradient_channels(
                        vehicle, reference, law, t_log, x_log, sig, u_every, index0, gains,
                        sampled=loop.sampled,
                    )
                )
            elif ctrl_kind == PID and reference is not None:
                channels.update(pid_channels(reference, t_log, x_log))
            elif driver is not None:
                channels.update(sampled_channels(reference, t_log, x_log, ctrl_channels or {}))
        monitor_s[0] += _time.perf_counter() - w0
        return t_log, channels

    # streamed: the channels go to the file chunk by chunk (ResultWriter)
    writer = None if stream is None else ResultWriter(Path(stream), coords)

    def own(n_points: int) -> dict[str, int]:
        """Points of the channels with their own instants: U at every u_every-th."""
        return {"U": (n_points - 1) // u_every + 1} if u_every > 1 else {}
    joined: _Joined | ResultWriter
    try:
        wall0 = _time.perf_counter()
        integration_s = 0.0
        # the engine's fields were checked by the assembly (Integrator.check)
        solver: dict[str, Any] = {"name": integ.name, "description": integ.describe()}
        if isinstance(integ, RK4 | MultirateRK4 | ExponentialRK4):
            dt = integ.dt
            chain_sub = 0
            if isinstance(integ, MultirateRK4):
                chain_sub = integ.substeps
            elif isinstance(integ, ExponentialRK4):
                chain_sub = integ.chain_substeps
            hist = np.zeros((3, 3, max(1, 0 if chain is None else chain.n)))
            etd = no_exponential()
            if isinstance(integ, ExponentialRK4):
                etd = exponential_arrays(
                    ctx, dt, integ.saturation_margin, integ.fallback_split
                )
            counts = np.zeros(4, dtype=np.int64)
            # the last step is shortened when the duration is not a whole number of steps
            n_steps = max(1, math.ceil(duration / dt - 1e-9))
            log_every = round(log_interval / dt)
            if log_every < 1 or abs(log_every * dt - log_interval) > 1e-9:
                raise ConfigError(
                    f"log_interval must be a whole multiple of the RK4 step {dt:g} s",
                    key="log_interval",
                    value=log_interval,
                )
            # chunks of whole log intervals, so a progress callback can follow the run and the
            # monitors are computed chunk by chunk (the full state is not kept for the whole
            # run); the result is the same bit for bit as one call
            # x0, every log_every-th grid point and the last one
            n_points = 1 + n_steps // log_every + (1 if n_steps % log_every else 0)
            joined = _Joined(n_points) if writer is None else writer.sized(n_points, own(n_points))
            every = max(log_every, (round(progress_every / dt) // log_every) * log_every)
            chunk = max(log_every, min(every, MONITOR_CHUNK * log_every, n_steps + log_every))
            next_progress = every
            t_buf = np.empty(chunk // log_every + 2)
            x_buf = np.empty((chunk // log_every + 2, x0.shape[0]))
            status, n_log, t_stop, bad, substeps = OK, 0, t0, -1, 0
            x_start = x0
            if driver is not None:
                work = rk4_workspace(x0.shape[0], 0 if chain is None else chain.n)
                n_log_seen = [0]
                # a compiled law reading the estimate is evaluated after the estimator, in
                # the driver's callback (SampledDriver._sense), not in the segment
                law_period = driver.ctrl.period if driver.law and not driver.reads_estimate else 0.0
                sensing_args = driver.sensing_arrays(x0.shape[0])

                seg = entry_point(
                    segment,
                    (
                        work[0], t0, dt, 0, 0, n_steps, t_end, breaks, log_every, ctx, t_buf,
                        x_buf, chain_sub, hist, etd, counts, work, True, driver.buf, law_period,
                        *sensing_args,
                    ),
                )

                def run_segment(
                    x: np.ndarray,
                    begin: int,
                    end: int,
                    tb: np.ndarray,
                    xb: np.ndarray,
                    measure: bool,
                    meas: np.ndarray,
                ) -> tuple[int, int, float, int, int]:
                    return seg(
                        x, t0, dt, begin, end, n_steps, t_end, breaks, log_every, ctx, tb, xb,
                        chain_sub, hist, etd, counts, work, measure, meas, law_period,
                        *sensing_args,
                    )

                def flush(
                    tl: np.ndarray, xl: np.ndarray, hl: np.ndarray, cl: dict[str, np.ndarray],
                    st: int,
                ) -> None:
                    t_c, chans = monitors(tl, xl, n_log_seen[0], st, hl, cl)
                    if driver.sensing is not None:
                        chans.update(driver.sensing.flush_channels())
                    joined.add(t_c, chans)
                    n_log_seen[0] += tl.shape[0]

                w0 = _time.perf_counter()
                status, n_log, t_stop, bad, substeps = drive(
                    driver, x0, run_segment, work, hist, log_every, MONITOR_CHUNK, flush,
                    progress, t_end,
                )
                integration_s += _time.perf_counter() - w0 - monitor_s[0]
                n_steps_done = n_steps
            else:
                n_steps_done = 0
            for begin in range(n_steps_done, n_steps, chunk):
                end = min(n_steps, begin + chunk)
                w0 = _time.perf_counter()
                status, n_new, t_stop, bad, sub = rk4_run(
                    x_start,
                    t0,
                    dt,
                    begin,
                    end,
                    n_steps,
                    t_end,
                    breaks,
                    log_every,
                    ctx,
                    t_buf,
                    x_buf,
                    chain_sub,
                    hist,
                    etd,
                    counts,
                    rk4_workspace(x0.shape[0], 0 if chain is None else chain.n),
                )
                integration_s += _time.perf_counter() - w0
                substeps += sub
                if n_new:
                    joined.add(*monitors(t_buf[:n_new], x_buf[:n_new], n_log, status))
                    x_start = x_buf[n_new - 1].copy()
                n_log += n_new
                if status != OK:
                    break
                if progress is not None and (end >= next_progress or end == n_steps):
                    progress(t_stop, t_end)
                    while next_progress <= end:
                        next_progress += every
            solver.update(step=dt, steps=int(substeps), nfev=4 * int(substeps))
            if isinstance(integ, MultirateRK4):
                solver.update(chain_substeps=chain_sub, nfev=7 * int(substeps))
            if isinstance(integ, ExponentialRK4):
                n_exp, n_sat, n_short, n_mr = (int(c) for c in counts)
                solver.update(
                    chain_substeps=chain_sub,
                    fallback_split=integ.fallback_split,
                    exponential_steps=n_exp,
                    multirate_steps_saturation=n_sat,
                    multirate_steps_shortened=n_short,
                    multirate_substeps=n_mr,
                    nfev=4 * n_exp + 7 * n_mr,
                )
        elif isinstance(integ, ScipyReference):
            assert driver is None  # refused above
            n_log = math.floor(duration / log_interval + 1e-9) + 1
            t_eval = t0 + log_interval * np.arange(n_log)
            if t_eval[-1] < t_end - 1e-12:
                t_eval = np.append(t_eval, t_end)
            out = solve_ivp_run(x0, t0, t_end, breaks, t_eval, ctx, integ)
            status, t_stop, bad = out.status, out.t_stop, out.bad_index
            integration_s = _time.perf_counter() - wall0
            keep = np.all(np.isfinite(out.x), axis=1)
            t_log, x_log = out.t[keep], out.x[keep]
            solver.update(
                rtol=integ.rtol,
                atol=integ.atol,
                method=integ.method,
                nfev=out.nfev,
                njev=out.njev,
                nlu=out.nlu,
            )
            if status == OK and attitude == "euler":
                bad_pitch = np.flatnonzero(np.abs(np.cos(x_log[:, 4])) < cos_limit)
                if bad_pitch.size:
                    status, t_stop = SINGULAR_ATTITUDE, float(t_log[bad_pitch[0]])
                    t_log, x_log = t_log[: bad_pitch[0] + 1], x_log[: bad_pitch[0] + 1]
            n_points = t_log.shape[0]
            joined = _Joined(n_points) if writer is None else writer.sized(n_points, own(n_points))
            for a in range(0, t_log.shape[0], MONITOR_CHUNK):
                b = min(t_log.shape[0], a + MONITOR_CHUNK)
                joined.add(*monitors(t_log[a:b], x_log[a:b], a, status))
        else:  # pragma: no cover - typed
            raise ConfigError("unknown integrator", key="integrator", value=integ)
        solver["wall_time_s"] = integration_s
        solver["monitors_s"] = monitor_s[0]
        solver["breakpoints"] = int(breaks.shape[0])
        key: str = integ.name if controller is None or integ.name != "rk4" else "rk4+closed_loop"
        if integ.name in ("multirate_rk4", "exponential_rk4"):
            key = f"{integ.name}+full"
        if driver is not None:
            key = "sampled"
            solver.update(
                controller_rate_hz=driver.ctrl.rate_hz,
                controller_delay_s=driver.ctrl.delay,
                controller_samples=driver.n_samples,
                controller_update_s=driver.callback_s,
            )
            if driver.sensing is not None:
                solver["sensing"] = driver.sensing.summary()
        solver["verified_accuracy"] = VERIFIED_ACCURACY[key]

        message = _status_message(status, t_stop, bad, list(loop.state_names), pitch_margin)
        status_name = STATUS[status]
        if driver is not None and driver.failure is not None:
            status_name, message = CONTROLLER_FAILED, driver.failure
        channels, t_log = joined.result()
        if chain is not None and ctx.flags[F_PEAK] == 1:
            solver["thrust_error_peak"] = _thrust_peak(ctx.chain.peak, t_log, channels)
        if actuators is not None and ctx.faults.times.shape[0] and t_log.size:
            solver["attainable"] = attainable_report(
                actuators.allocator.B,
                actuators.f_max,
                ctx.faults.times,
                ctx.faults.gain,
                t_log,
                np.asarray(channels["tau_cmd_b"].data),
                ctx.faults.offset,
            )
        if ctx.alloc.constrained:
            c = ctx.alloc.counts
            solver["constrained_allocation"] = {
                "solves": int(c[AC_SOLVES]),
                "reused": int(c[AC_REUSED]),
                "stopped_at_max_iter": int(c[AC_MAX_ITER]),
            }
        if ctx.alloc.detector.on[0]:
            solver["detector"] = detection_report(ctx.alloc)
        result = SimulationResult(
            time=t_log,
            channels=channels,
            status=status_name,
            message=message,
            scenario=scenario or loop.provenance(),
            seed=seed,
            solver=solver,
            coords=coords,
        )
        if writer is not None:
            writer.close(result._attrs())
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    return result


def _thrust_peak(
    peak: np.ndarray, t_log: np.ndarray, channels: Mapping[str, Channel]
) -> dict[str, Any]:
    """The running maximum of |f - f_ideal| per thruster [N] and its instant [s], with the
    logged instants folded in (the run's last point is a step's end, not a step's start)."""
    a, tp = peak[PK_ABS].copy(), peak[PK_TIME].copy()
    if "delta_f" in channels and t_log.size:
        logged = np.abs(np.asarray(channels["delta_f"].data, dtype=float))
        logged = np.where(np.isfinite(logged), logged, -1.0)
        rows = np.argmax(logged, axis=0)
        cols = np.arange(logged.shape[1])
        better = logged[rows, cols] > a
        a[better] = logged[rows, cols][better]
        tp[better] = t_log[rows][better]
    return {
        "abs_N": [float(v) for v in a],
        "time_s": [float(v) for v in tp],
        "measured_at": THRUST_PEAK_RESOLUTION,
    }


def _status_message(status: int, t_stop: float, bad: int, names: list[str], margin: float) -> str:
    if status == OK:
        return ""
    if status == SINGULAR_ATTITUDE:
        return (
            f"pitch came within {math.degrees(margin):g} deg of +-90 deg at t = {t_stop:.6g} s, "
            "where Euler-angle kinematics are singular (use attitude='quaternion')"
        )
    if bad >= 0:
        return f"non-finite state '{names[bad]}' at t = {t_stop:.6g} s"
    if STATUS[status] == "diverged":
        return f"integration diverged at t = {t_stop:.6g} s"
    return (
        f"the model could not be evaluated at t = {t_stop:.6g} s "
        "(mass matrix not positive definite)"
    )


class _Joined:
    """The channels of consecutive chunks of log points, written as the chunks come into
    arrays of the whole run's length (``capacity`` log points).

    Concatenating the chunks at the end would hold the run's channels twice for a moment,
    and glibc keeps the chunks' freed memory in the process (they are small allocations,
    not mapped pages): a 100 Hz case-study run then added twice its result to the resident
    set. Channels with their own (coarser) instants are few points a chunk; they are joined
    at the end.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.n = 0
        self.t = np.empty(capacity)
        self.full: dict[str, tuple[Channel, np.ndarray]] = {}
        self.own: dict[str, list[Channel]] = {}
        self.order: list[str] = []

    def add(self, t_log: np.ndarray, channels: dict[str, Channel]) -> None:
        a, b = self.n, self.n + t_log.shape[0]
        if b > self.capacity:  # pragma: no cover - the capacity is exact
            raise RuntimeError(f"{b} log points, more than the {self.capacity} expected")
        self.t[a:b] = t_log
        for name, ch in channels.items():
            if name not in self.full and name not in self.own:
                self.order.append(name)
            if ch.time is not None:
                self.own.setdefault(name, []).append(ch)
                continue
            if name not in self.full:
                shape = (self.capacity, *ch.data.shape[1:])
                self.full[name] = (ch, np.empty(shape, dtype=ch.data.dtype))
            self.full[name][1][a:b] = ch.data
        self.n = b

    def result(self) -> tuple[dict[str, Channel], np.ndarray]:
        """The joined channels and their instants (copied short when the run stopped early)."""

        def cut(a: np.ndarray) -> np.ndarray:
            return a if a.shape[0] == self.n else a[: self.n].copy()

        out = {}
        for name in self.order:
            if name in self.full:
                ch, data = self.full.pop(name)
                out[name] = replace(ch, data=cut(data))
            else:
                parts = self.own.pop(name)
                own = np.concatenate([c.time for c in parts if c.time is not None])
                out[name] = replace(
                    parts[0], data=np.concatenate([c.data for c in parts]), time=own
                )
        return out, cut(self.t)


def _channels(
    vehicle: Vehicle,
    t_log: np.ndarray,
    x_log: np.ndarray,
    attitude: str,
) -> dict[str, Channel]:
    n = t_log.shape[0]
    if attitude == "euler":
        eta = x_log[:, :6]
        nu = x_log[:, 6:12]
    else:
        eta = np.empty((n, 6))
        eta[:, :3] = x_log[:, :3]
        for i in range(n):
            euler_from_quaternion(x_log[i, 3:7], eta[i, 3:6])
        nu = x_log[:, 7:13]
    ps = vehicle.schedule.values(t_log).reshape(n, mdl.N_P)
    mass = ps[:, mdl.P_M]
    r_g = ps[:, mdl.P_H : mdl.P_H + 3] / mass[:, None]
    r_b = ps[:, mdl.P_BR : mdl.P_BR + 3] / ps[:, mdl.P_B][:, None]
    ch = {
        "eta_n": Channel(
            eta.copy(), "m,m,m,rad,rad,rad", ("pose",), "pose in NED: position and Euler angles zyx"
        ),
        "nu_b": Channel(
            nu.copy(),
            "m/s,m/s,m/s,rad/s,rad/s,rad/s",
            ("twist",),
            "body-frame velocity relative to the water",
        ),
        "mass": Channel(mass.copy(), "kg", (), "vehicle mass (with samples taken aboard)"),
        "r_g_b": Channel(r_g, "m", ("xyz",), "centre of gravity, body frame"),
        "r_b_b": Channel(r_b, "m", ("xyz",), "centre of buoyancy, body frame"),
    }
    if attitude == "quaternion":
        ch["q_nb"] = Channel(x_log[:, 3:7].copy(), "1", ("quat",), "unit quaternion body to NED")
    return ch
