"""Cost of the error-state Kalman filter (auvtrack.sensing.eskf, issue 19 item 2): per IMU
step (prediction: mechanisation, F, Phi, Q_d, Phi P Phi^T) and per aiding update of each
kind, and the extra cost of a delayed USBL fix (the replay from its stamp).

Run:  .venv/bin/python benchmarks/bench_eskf.py [--duration 120] [--repeat 5]

The shipped tactical set (stim300 at its 125 Hz, workhorse-600, ms5837-30ba, hmr3200,
evologics-s2cr-18-34) on a level helix generated here in closed form. The per-call costs
are compiled loops of N calls of the kernel's own functions (a prediction; an update of
each kind: measure, Kalman update, injection and reset) on the filter's parameters and a
state of the helix. The whole runs are run_filter over the record: IMU only; all the
shipped aiding at the shipped rates, with the USBL's latency (0.3 s + travel time); and the
same with the USBL fixes delivered at their stamps (the difference is the replay). CPU time
of the process (time.process_time), the best of --repeat, after a warm-up (numba
compilation excluded).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit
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
    dvl_s = load_dvl_spec("workhorse-600")
    pressure_s = load_pressure_spec("ms5837-30ba")
    compass_s = load_compass_spec("hmr3200")
    usbl = load_usbl_spec("evologics-s2cr-18-34")
    spec = EskfSpec(rate_hz=rate)
    eskf = ek.Eskf.from_specs(spec, imu_spec, dvl=dvl_s, pressure=pressure_s,
                              compass=compass_s, usbl=usbl)  # fmt: skip
    pos = m["p"]
    x0 = ek.nominal_state(pos[0], [1.0, 0.0, 0.05], m["rpy"][0])

    calls = 20000
    u = np.concatenate([imu.f_s[0], imu.omega_s[0]])
    p0 = np.diag(np.diag(eskf.initial_covariance()))
    q_diag = np.zeros(ek.N_ERROR)
    q_diag[3:6], q_diag[6:9] = eskf.params[ek.P_NA2], eskf.params[ek.P_NG2]
    q_diag[9:12], q_diag[12:15] = eskf.params[ek.P_QBA], eskf.params[ek.P_QBG]
    table = Table(title=f"ESKF cost (per call: {calls} calls in a compiled loop)")
    table.add_column("what")
    table.add_column("us each", justify="right")
    t_pred = best(lambda: _predict_loop(calls, x0.copy(), p0.copy(), u, eskf.params, q_diag),
                  args.repeat) / calls  # fmt: skip
    table.add_row("IMU step (prediction)", f"{t_pred * 1e6:.2f}")
    z = {"dvl": np.array([1.0, 0.0, 0.05]), "depth": np.array([pos[0, 2], 0.0, 0.0]),
         "heading": np.array([m["rpy"][0, 2], 0.0, 0.0]), "usbl": pos[0].copy()}  # fmt: skip
    for kind, zk in z.items():
        kid = ek.KINDS.index(kind)
        tk = best(lambda k=kid, zz=zk: _update_loop(calls, k, x0.copy(), p0.copy(), u, zz,
                                                    eskf.params), args.repeat) / calls  # fmt: skip
        table.add_row(f"{kind} update (m = {ek.KIND_DIM[kid]})", f"{tk * 1e6:.2f}")
    console = Console()
    console.print(table)

    ts = np.arange(0.0, args.duration + 1e-9, 1.0 / usbl.rate_hz)
    ms = helix(ts)
    fixes = Usbl.from_spec(usbl).record(np.hstack([ms["rpy"], ms["p"]]), seed=1)
    on_time = dataclasses.replace(fixes, t_delivered=fixes.t.copy())
    shipped = {"dvl": dvl_s, "pressure": pressure_s, "compass": compass_s}
    aid = _shipped_records(args.duration, shipped)
    runs = {
        "IMU only": lambda: ek.run_filter(eskf, imu, x0),
        "shipped aiding, USBL on time": lambda: ek.run_filter(eskf, imu, x0, usbl=on_time,
                                                               **aid),
        "shipped aiding, USBL delayed": lambda: ek.run_filter(eskf, imu, x0, usbl=fixes,
                                                               **aid),
    }  # fmt: skip
    whole = Table(title=f"whole runs, {args.duration:g} s at {rate:g} Hz ({n} IMU steps)")
    whole.add_column("run")
    whole.add_column("ms CPU per simulated s", justify="right")
    whole.add_column("us per IMU step", justify="right")
    for name, fn in runs.items():
        tr = best(fn, args.repeat)
        whole.add_row(name, f"{tr / args.duration * 1e3:.3f}", f"{tr / n * 1e6:.2f}")
    steps_back = float(np.mean(np.ceil((fixes.t_delivered - fixes.t) * rate - 1e-6)))
    console.print(whole)
    console.print(
        f"the delayed fixes replay {steps_back:.1f} IMU steps on average; "
        f"{platform.processor() or platform.machine()}, numpy {np.__version__}"
    )


def _shipped_records(duration: float, specs: dict[str, Any]) -> dict[str, Any]:
    """DVL, depth and compass records of the helix at the shipped files' rates."""
    out: dict[str, Any] = {}
    ts = np.arange(0.0, duration + 1e-9, 1.0 / specs["dvl"].rate_hz)
    m = helix(ts)
    out["dvl"] = Dvl.from_spec(specs["dvl"]).record(
        np.hstack([m["rpy"], m["v_b"], m["w"], m["p"][:, 2:]]), 60.0, seed=1)
    ts = np.arange(0.0, duration + 1e-9, 1.0 / specs["pressure"].rate_hz)
    m = helix(ts)
    out["depth"] = PressureSensor.from_spec(specs["pressure"], G).record(
        np.hstack([m["rpy"], m["p"][:, 2:]]), seed=1)
    ts = np.arange(0.0, duration + 1e-9, 1.0 / specs["compass"].rate_hz)
    out["heading"] = Compass.from_spec(specs["compass"]).record(helix(ts)["rpy"][:, 2], seed=1)
    return out  # fmt: skip


@njit
def _predict_loop(calls: int, x: np.ndarray, p: np.ndarray, u: np.ndarray,
                  params: np.ndarray, q_diag: np.ndarray) -> float:  # fmt: skip
    w1, w2 = np.empty((15, 15)), np.empty((15, 15))
    w3, w4 = np.empty((15, 15)), np.empty((15, 15))
    for _ in range(calls):
        ek.predict(x, p, u, params, q_diag, w1, w2, w3, w4)
    return x[0]


@njit
def _update_loop(calls: int, kind: int, x: np.ndarray, p: np.ndarray, u: np.ndarray,
                 z: np.ndarray, params: np.ndarray) -> float:  # fmt: skip
    z_hat, h_mat, r_mat = np.empty(3), np.empty((3, 15)), np.empty((3, 3))
    y, dx = np.empty(3), np.empty(15)
    w1, w2 = np.empty((15, 15)), np.empty((15, 15))
    aux = np.zeros(3)
    for _ in range(calls):
        m = ek.measure(kind, x, u, aux, params, z_hat, h_mat, r_mat)
        for a in range(m):
            y[a] = z[a] - z_hat[a]
        ok, _ = ek.kalman_update(p, y, h_mat, r_mat, m, np.inf, dx, w1, w2)
        if ok:
            ek.inject(x, p, dx)
    return x[0]


if __name__ == "__main__":
    main()
