"""What a plain-Python controller costs (issue 18): the engine's overhead per controller
call, beyond the user's own code, and the whole case study with a Python controller against
the compiled speed-gradient law, side by side in one run.

Run:  .venv/bin/python benchmarks/bench_python_controller.py [--duration S] [--repeat N]

The case study's setting throughout: the RexROV on the sampling mission, allocation, the
full thruster chains with the paper's observer, exponential RK4 at 10 ms, log every 0.1 s.

* ``zero`` controllers (return a zero wrench, so the physics is the same at every rate) at
  1 Hz and at 100 Hz: the difference of their times, less the difference of their users'
  code, divided by the difference of their numbers of calls, is the engine's cost per call
  (the driver in Python, the compiled segment's entry with its context, the hold);
* a proportional-derivative controller in plain Python (a few numpy operations) and the
  sliding-mode example (examples/sliding_mode.py) at 100 Hz: total, user code, engine;
* the compiled speed-gradient law (continuous, the paper's case study) as the baseline;
* the cost of entering a compiled kernel with the loop's context from Python (the
  dispatcher, and the compiled overload's entry point), measured directly.

Each row is the best of ``--repeat`` runs after one warm-up run (compile and caches).
Wall-clock times on these VMs wander by up to 2x within minutes: compare rows of one run.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from auvtrack.actuators.motor import load_thruster_model
from auvtrack.actuators.observer import N_CHAIN
from auvtrack.control.base import PythonController, load_controller_class
from auvtrack.control.speed_gradient import SpeedGradient, paper_gains
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.guidance import load_mission
from auvtrack.sim import engine as eng
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import ExponentialRK4
from auvtrack.sim.loop import F_CHAIN, control_signals

ROOT = Path(__file__).resolve().parents[1]


class Zero:
    def reset(self, setup: Any) -> None:
        pass

    def update(self, t: float, m: Any) -> np.ndarray:
        return np.zeros(6)


class PD:
    """tau = -J^T K_p' e - K_d (nu - J^-1 eta_r'): the paper's gains' bandwidth, no model."""

    def reset(self, setup: Any) -> None:
        g = paper_gains()
        self.kp = np.asarray(g.K_v, float) * np.asarray(g.K_p, float)
        self.kd = np.asarray(g.K_v, float)

    def update(self, t: float, m: Any) -> np.ndarray:
        e = m.eta_n - m.eta_r_n
        e[5] = np.pi - (np.pi - e[5]) % (2.0 * np.pi)
        return -self.kp * e - self.kd * (m.nu_b - m.eta_r_dot_n)


def _case(veh: Any, mis: Any, act: Any, ctrl: Any, duration: float) -> Any:
    return simulate(
        veh, mis, ctrl, actuators=act, integrator=ExponentialRK4(dt=0.01),
        duration=duration, log_interval=0.1,
    )


def _entry_cost(veh: Any, mis: Any, act: Any, n: int = 20000) -> tuple[float, float]:
    grab: dict[str, Any] = {}
    orig = eng.SampledDriver.__init__

    def spy(self: Any, ctrl: Any, ctx: Any, *a: Any, **k: Any) -> None:
        grab["ctx"] = ctx
        orig(self, ctrl, ctx, *a, **k)

    eng.SampledDriver.__init__ = spy  # type: ignore[method-assign]
    try:
        _case(veh, mis, act, PythonController(Zero(), rate_hz=100.0), 0.1)
    finally:
        eng.SampledDriver.__init__ = orig  # type: ignore[method-assign]
    ctx = grab["ctx"]
    x = np.zeros(int(ctx.flags[F_CHAIN]) + act.chain.n * N_CHAIN)  # plant, then the chains
    out = np.empty_like(x)
    w0 = time.perf_counter()
    for _ in range(n):
        control_signals(1.0, 1.0, x, ctx, out)
    dispatch = (time.perf_counter() - w0) / n
    entry = control_signals.overloads[control_signals.signatures[0]].entry_point
    w0 = time.perf_counter()
    for _ in range(n):
        entry(1.0, 1.0, x, ctx, out)
    return dispatch, (time.perf_counter() - w0) / n


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=None, help="default: whole mission")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    veh, mis = load_vehicle("rexrov"), load_mission("sampling")
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))
    duration = args.duration or float(mis.reference.t_end - mis.reference.t_start)
    smc_cls = load_controller_class(str(ROOT / "examples" / "sliding_mode.py") + ":SlidingMode")
    cases: dict[str, Any] = {
        "compiled speed-gradient law (continuous)": lambda: SpeedGradient(),
        "zero, Python, 1 Hz": lambda: PythonController(Zero(), rate_hz=1.0),
        "zero, Python, 100 Hz": lambda: PythonController(Zero(), rate_hz=100.0),
        "PD, Python, 100 Hz": lambda: PythonController(PD(), rate_hz=100.0),
        "sliding mode (examples/), Python, 100 Hz": lambda: PythonController(
            smc_cls(), rate_hz=100.0
        ),
    }
    results: dict[str, tuple[float, float, float, int]] = {}
    for name, make in cases.items():
        _case(veh, mis, act, make(), 1.0)  # warm-up
        best = None
        for _ in range(args.repeat):
            w0 = time.perf_counter()
            r = _case(veh, mis, act, make(), duration)
            wall = time.perf_counter() - w0
            row = (
                wall,
                float(r.solver["wall_time_s"]),
                float(r.solver.get("controller_update_s", 0.0)),
                int(r.solver.get("controller_samples", 0)),
            )
            if r.status != "completed":
                raise SystemExit(f"{name}: {r.status} {r.message}")
            best = row if best is None or row[0] < best[0] else best
        assert best is not None
        results[name] = best
    z1, z100 = results["zero, Python, 1 Hz"], results["zero, Python, 100 Hz"]
    per_call = ((z100[1] - z1[1]) - (z100[2] - z1[2])) / (z100[3] - z1[3])
    dispatch, entry = _entry_cost(veh, mis, act)
    base = results["compiled speed-gradient law (continuous)"][0]
    console = Console(width=150)
    table = Table(
        title=f"{duration:g} s of the case study, full thrusters, exponential RK4 10 ms "
        f"({platform.processor() or platform.machine()}, {time.strftime('%Y-%m-%d')})"
    )
    for col in ("case", "whole call [s]", "vs compiled", "integration [s]", "user code [s]",
                "calls", "engine per call [us]"):
        table.add_column(col, justify="right" if col != "case" else "left")
    for name, (wall, integ, user, n) in results.items():
        engine = "" if n == 0 else f"{1e6 * (integ - user - (z1[1] - z1[2])) / n:.1f}"
        table.add_row(name, f"{wall:.2f}", f"{wall / base:.2f}x", f"{integ:.2f}",
                      f"{user:.3f}", str(n), engine)
    console.print(table)
    console.print(
        f"engine cost per controller call, from the two zero controllers: {1e6 * per_call:.1f} "
        "us (target: 10 us)"
    )
    console.print(
        f"entering a compiled kernel with the loop's context from Python: {1e6 * dispatch:.1f} "
        f"us through the dispatcher, {1e6 * entry:.1f} us through the compiled entry point"
    )
    console.print(
        "'engine per call' of a row: its integration less its user code less the 1 Hz zero "
        "run's integration, per call (the physics differs between controllers, so this is "
        "indicative; the zero pair is the measurement)"
    )


if __name__ == "__main__":
    main()
