"""Cost of the error-state Kalman filter (auvtrack.sensing.eskf, issue 19 item 2): per IMU
step (prediction: mechanisation, F, Phi, Q_d, Phi P Phi^T) and per aiding update of each
kind, and the extra cost of a delayed USBL fix (the replay from its stamp).

Run:  .venv/bin/python benchmarks/bench_eskf.py [--duration 120] [--repeat 5]

The shipped tactical set (stim300 at its 125 Hz, workhorse-600, ms5837-30ba, hmr3200,
evologics-s2cr-18-34) on a level helix generated here in closed form. Each kind's update
cost is measured with a record of that kind at the IMU's rate (one update per step, on the
IMU's instants, latency 0), minus the IMU-only run, divided by the number of updates. The
delayed fix is the shipped USBL at 1 Hz with its latency (0.3 s + travel time) against the
same fixes delivered at their stamps. CPU time of the process (time.process_time), the best
of --repeat runs, after one warm-up run (numba compilation excluded).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from auvtrack.sensing import (
    Compass,
    Dvl,
    Imu,
    PressureSensor,
    Usbl,
    load_compass_spec,
    load_dvl_spec,
    load_imu_spec,
    load_pressure_spec,
    load_usbl_spec,
)
from auvtrack.sensing import eskf as ek
from auvtrack.sensing.eskf_spec import EskfSpec

G = 9.81


def helix(t: np.ndarray) -> dict[str, np.ndarray]:
    """Level helix, radius 20 m, yaw rate 0.05 rad/s, climbing 0.05 m/s, heading along it."""
    w, r = 0.05, 20.0
    c, s, one, zero = np.cos(w * t), np.sin(w * t), np.ones_like(t), np.zeros_like(t)
    return {
        "p": np.stack([r * c, r * s, 15.0 + 0.05 * t], axis=1),
        "v_b": np.stack([r * w * one, zero, 0.05 * one], axis=1),
        "a": np.stack([-r * w**2 * c, -r * w**2 * s, zero], axis=1),
        "rpy": np.stack([zero, zero, np.angle(np.exp(1j * (w * t + np.pi / 2)))], axis=1),
        "w": np.stack([zero, zero, w * one], axis=1),
    }


def best(fn: Callable[[], Any], repeat: int) -> float:
    fn()
    out = np.inf
    for _ in range(repeat):
        c = time.process_time()
        fn()
        out = min(out, time.process_time() - c)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    imu_spec = load_imu_spec("stim300")
    rate = imu_spec.rate_hz
    n = round(args.duration * rate) + 1
    t = np.arange(n) / rate
    m = helix(t)
    rows = np.hstack([m["rpy"], m["w"], np.zeros((n, 3)), m["a"]])
    imu = Imu.from_spec(imu_spec, G).record(rows, seed=1)
    at_rate = {"rate_hz": rate, "latency_s": 0.0}

    def upd(spec: Any, **kw: Any) -> Any:
        return type(spec).model_validate({**spec.model_dump(), **kw})

    dvl = upd(load_dvl_spec("workhorse-600"), dropout_probability=0.0, **at_rate)
    pressure = upd(load_pressure_spec("ms5837-30ba"), **at_rate)
    compass = upd(load_compass_spec("hmr3200"), **at_rate)
    usbl_fast = upd(load_usbl_spec("evologics-s2cr-18-34"), dropout_probability=0.0,
                    travel_time=False, **at_rate)  # fmt: skip
    usbl = upd(load_usbl_spec("evologics-s2cr-18-34"), dropout_probability=0.0)
    spec = EskfSpec(rate_hz=rate)
    eskf = ek.Eskf.from_specs(spec, imu_spec, dvl=dvl, pressure=pressure, compass=compass,
                              usbl=usbl_fast)  # fmt: skip
    eskf_1hz = ek.Eskf.from_specs(spec, imu_spec, usbl=usbl)
    pos = m["p"]
    records = {
        "dvl": Dvl.from_spec(dvl).record(
            np.hstack([m["rpy"], m["v_b"], m["w"], pos[:, 2:]]), 60.0, seed=1),
        "depth": PressureSensor.from_spec(pressure, G).record(
            np.hstack([m["rpy"], pos[:, 2:]]), seed=1),
        "heading": Compass.from_spec(compass).record(m["rpy"][:, 2], seed=1),
        "usbl": Usbl.from_spec(usbl_fast).record(np.hstack([m["rpy"], pos]), seed=1),
    }  # fmt: skip
    x0 = ek.nominal_state(pos[0], [1.0, 0.0, 0.05], m["rpy"][0])

    base = best(lambda: ek.run_filter(eskf, imu, x0), args.repeat)
    table = Table(title=f"ESKF cost, {args.duration:g} s at {rate:g} Hz ({n} IMU steps)")
    table.add_column("what")
    table.add_column("count", justify="right")
    table.add_column("us each", justify="right")
    table.add_row("IMU step (prediction)", str(n), f"{base / n * 1e6:.2f}")
    each: dict[str, float] = {}
    for kind, rec in records.items():
        tk = best(lambda k=kind, r=rec: ek.run_filter(eskf, imu, x0, **{k: r}), args.repeat)
        each[kind] = (tk - base) / n
        table.add_row(f"{kind} update (m = {ek.KIND_DIM[ek.KINDS.index(kind)]})", str(n),
                      f"{each[kind] * 1e6:.2f}")  # fmt: skip

    ts = np.arange(0.0, args.duration + 1e-9, 1.0 / usbl.rate_hz)
    ms = helix(ts)
    fixes = Usbl.from_spec(usbl).record(np.hstack([ms["rpy"], ms["p"]]), seed=1)
    on_time = dataclasses.replace(fixes, t_delivered=fixes.t.copy())
    t_late = best(lambda: ek.run_filter(eskf_1hz, imu, x0, usbl=fixes), args.repeat)
    t_on = best(lambda: ek.run_filter(eskf_1hz, imu, x0, usbl=on_time), args.repeat)
    n_fix = len(fixes.t) - 1
    steps_back = float(np.mean(np.ceil((fixes.t_delivered - fixes.t) * rate - 1e-6)))
    table.add_row(f"delayed USBL fix, replay ({steps_back:.1f} steps back on average)",
                  str(n_fix), f"{(t_late - t_on) / n_fix * 1e6:.2f}")  # fmt: skip
    table.add_row("  the same per replayed step", "",
                  f"{(t_late - t_on) / n_fix / steps_back * 1e6:.2f}")  # fmt: skip
    shipped = {"dvl": 5.0, "depth": 20.0, "heading": 8.0}  # the shipped files' rates [Hz]
    per_second = base / args.duration + sum(each[k] * r for k, r in shipped.items())
    per_second += (t_late - base) / args.duration  # the 1 Hz USBL with its latency
    console = Console()
    console.print(table)
    console.print(
        f"shipped rates (IMU 125 Hz, DVL 5 Hz, depth 20 Hz, compass 8 Hz, USBL 1 Hz): about "
        f"{per_second * 1e3:.2f} ms of CPU per simulated "
        f"second; {platform.processor() or platform.machine()}, numpy {np.__version__}"
    )


if __name__ == "__main__":
    main()
