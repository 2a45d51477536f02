"""Cost of one evaluation of the closed loop's right-hand side,
:func:`auvtrack.sim.loop.system_rhs`, and of its main parts (issue 7: the integrators call
it several times per step, so its cost sets the speed of the engine).

Run:  .venv/bin/python benchmarks/bench_rhs.py [--calls N]

The ``paper-case-study`` scenario with the static thruster characteristic (Theorem 1's
setting, 624 states) and with the full thruster chains (736 states). The context and a
state are taken from the engine's own kernel call 2 s into the mission (adaptive matrices
and thruster chains in motion). Each part runs in a compiled loop of N calls on the same
arrays the loop uses; the time is CPU time of the thread, the best of 5 repeats, in us per
call. The parts overlap (an indented row is part of the row above it), and the sum of the
parts is below the total: the rest is the wiring (copies into the signals workspace, the
views of the state). Each call is at a new instant, so the total includes the functions of
time, which the integrators' second stage at an instant reuses (loop.py, ``_wiring``).
Every part borrows its arrays as the loop does (auvtrack.sim.borrow: no reference-count
updates).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba import njit
from rich.console import Console
from rich.table import Table

from auvtrack.actuators import observer as obs
from auvtrack.control import speed_gradient as sg
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.environment import current_at
from auvtrack.dynamics.schedules import schedule_value
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.guidance.reference import reference_eval
from auvtrack.sim import engine, loop
from auvtrack.sim.borrow import borrow
from auvtrack.sim.integrators import RK4, MultirateRK4

#: Simulated time [s] after which the state is taken.
T_STATE = 2.0


def capture(mode: str) -> tuple[np.ndarray, Any, float]:
    """(state, ctx, t) of the case study with ``actuators.mode`` = ``mode``, from the
    engine's call of its RK4 kernel (the context is its first tuple argument, the logged
    states its first 2-D array argument)."""
    spec, _ = load_scenario("paper-case-study", [f"actuators.mode='{mode}'"])
    parts = build(spec)
    kw = dict(parts["kwargs"])
    integ = RK4(dt=0.005) if mode != "full" else MultirateRK4(dt=0.005, substeps=20)
    kw.update(duration=T_STATE, integrator=integ, log_interval=0.1)
    seen: dict[str, Any] = {}
    kernel = engine.rk4_run

    def spy(*args: Any) -> Any:
        seen.setdefault("ctx", next(a for a in args if isinstance(a, tuple)))
        seen.setdefault("x_log", next(a for a in args if isinstance(a, np.ndarray) and a.ndim == 2))
        return kernel(*args)

    engine.rk4_run = spy
    try:
        result = engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)
    finally:
        engine.rk4_run = kernel
    n = result.time.size
    return np.ascontiguousarray(seen["x_log"][n - 1]), seen["ctx"], float(result.time[n - 1])


# One compiled loop per part: n calls at (t, x) with the context's own arrays. Not cached on
# disk: numba would not see a change of the auvtrack kernels they call (~30 s to compile).
@njit
def _system_rhs(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    s = 0.0
    for i in range(n):
        loop.system_rhs(t + 1e-9 * i, t, x, ctx, out)
        s += out[7]
    return s


@njit
def _time_inputs(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    vs, cs, p, tau_c, vc_n = ctx.vehicle, ctx.cable, ctx.p, ctx.tau_c, ctx.vc_n
    s = 0.0
    for i in range(n):
        ti = t + 1e-9 * i
        schedule_value(ti, t, cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6], tau_c)
        current_at(ti, ctx.current_grid, ctx.current_values, vc_n)
        schedule_value(ti, t, vs[0], vs[1], vs[2], vs[3], vs[4], vs[5], vs[6], p)
        s += p[0] + tau_c[0] + vc_n[0]
    return s


@njit
def _reference(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    (br, coef, sinp), eta_r = ctx.reference, ctx.ctrl.ref
    s = 0.0
    for i in range(n):
        reference_eval(t + 1e-9 * i, br, coef, sinp, eta_r)
        s += eta_r[0, 0]
    return s


@njit
def _speed_gradient(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    kp, kv, gamma, adapt, sigma, nu_e, radius, robust, centre = ctx.gains
    eta_r, vc_b = ctx.ctrl.ref, ctx.ctrl.vc_b
    tau = ctx.signals[loop.SIG_TAU_CMD : loop.SIG_TAU_CMD + 6]
    nc = ctx.flags[loop.F_N_CTRL]
    u, u_dot = x[loop.U_OFFSET : loop.U_OFFSET + nc], out[loop.U_OFFSET : loop.U_OFFSET + nc]
    s = 0.0
    for _ in range(n):
        x[6] += 1e-15  # a new state each call
        sg.speed_gradient_ws(
            x[0:6], x[6:12], eta_r, u, kp, kv, gamma, ctx.gamma_diag, adapt, sigma, nu_e,
            radius, robust, centre, vc_b, ctx.vec_ws, ctx.mat_ws, tau, u_dot,
        )  # fmt: skip
        s += tau[0]
    return s


@njit
def _static_actuators(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    flags, sig, tau_t = ctx.flags, ctx.signals, ctx.tau_t
    b, b_pinv, f_max, pos, dirs, k1, k2, n_max = ctx.actuators
    s = 0.0
    w0 = np.zeros(6)  # no known thruster offsets: nothing subtracted
    for _ in range(n):
        sig[loop.SIG_TAU_CMD] += 1e-12
        loop._allocation(flags[loop.F_SATURATION], b, b_pinv, f_max, False, f_max, False, w0, sig)
        loop._static_thrusters(flags[loop.F_INFLOW] == 1, x[6:12], pos, dirs, k1, k2, n_max, sig)
        loop._thrust_wrench(flags[loop.F_ACTUATOR], b, sig, tau_t)
        s += tau_t[0]
    return s


@njit
def _chains(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    sig, ch, y = ctx.signals, ctx.chain.arrays, ctx.chain.y
    n_thr = y.shape[1]
    c0 = ctx.flags[loop.F_CHAIN]
    f_id = sig[loop.SIG_F + loop.B_F_IDEAL * n_thr : loop.SIG_F + (loop.B_F_IDEAL + 1) * n_thr]
    v_a = sig[loop.SIG_F + loop.B_VA * n_thr : loop.SIG_F + (loop.B_VA + 1) * n_thr]
    z, z_dot = x[c0 : c0 + n_thr * obs.N_CHAIN], out[c0 : c0 + n_thr * obs.N_CHAIN]
    s = 0.0
    for _ in range(n):
        f_id[0] += 1e-12
        obs.chain_rhs(z, f_id, v_a, v_a, ch, z_dot, y)
        s += y[obs.Y_F, 0]
    return s


@njit
def _plant(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    s = 0.0
    for _ in range(n):
        x[6] += 1e-15
        mdl.plant_rhs_euler_ws(
            x[0:12], ctx.tau_t, ctx.tau_c, ctx.vc_n, ctx.p, ctx.plant_ws, out[0:12]
        )
        s += out[7]
    return s


Part = Callable[[int, float, np.ndarray, Any, np.ndarray], float]
PARTS: list[tuple[str, Part, set[str]]] = [
    ("system_rhs", _system_rhs, {"static", "full"}),
    ("  cable wrench, current, p(t) (schedules)", _time_inputs, {"static", "full"}),
    ("  reference_eval", _reference, {"static", "full"}),
    ("  speed_gradient_ws (law (11)-(12))", _speed_gradient, {"static", "full"}),
    ("  allocation + static characteristic", _static_actuators, {"static"}),
    ("  chain_rhs (8 thruster chains)", _chains, {"full"}),
    ("  plant_rhs_euler_ws (vehicle (1)-(2))", _plant, {"static", "full"}),
]


def cost_us(part: Part, calls: int, t: float, x: np.ndarray, ctx: Any) -> float:
    """Best of 5 repeats of ``calls`` calls, CPU time of this thread [us per call]."""
    out = np.zeros_like(x)
    part(10, t, x.copy(), ctx, out)  # compile
    best = np.inf
    for _ in range(5):
        xi = x.copy()
        t0 = time.thread_time()
        part(calls, t, xi, ctx, out)
        best = min(best, time.thread_time() - t0)
    return best / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--calls", type=int, default=50_000)
    args = parser.parse_args()
    cases = {mode: capture(mode) for mode in ("static", "full")}
    load0 = os.getloadavg()
    table = Table(title="system_rhs: cost per call \\[us], paper-case-study")
    table.add_column("part")
    for mode, (x, _, _) in cases.items():
        table.add_column(f"{mode} ({x.shape[0]} states)", justify="right")
    for name, part, modes in PARTS:
        cells = []
        for mode, (x, ctx, t) in cases.items():
            cells.append(f"{cost_us(part, args.calls, t, x, ctx):.2f}" if mode in modes else "-")
        table.add_row(name, *cells)
    load1 = os.getloadavg()
    console = Console(width=110)
    console.print(table)
    console.print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores "
        f"(one thread used), load {load0[0]:.1f} -> {load1[0]:.1f}; Python "
        f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}; "
        f"{args.calls} calls per repeat, best of 5, state at t = {T_STATE:g} s"
    )


if __name__ == "__main__":
    main()
