"""The paper's law run digitally (issue 18): how much of the case study survives sampling.

Run:  .venv/bin/python benchmarks/bench_sampled_law.py [--duration S] [--figure PATH]

The paper's case study (RexROV, sampling mission, paper gains, U(0) = 0, allocation, full
thruster chains with the observer; exponential RK4, 10 ms or the sample period when that is
shorter) with the speed-gradient law sampled at 10, 20, 50, 100 and 200 Hz, each without
delay and with one sample of delay, beside the continuous law. Each sampled run logs twice
a period (at each sample instant, right-continuous, and half-way), the continuous one every
0.05 s. Per run: the status, RMS and peak position and attitude error, the peak thrust; the
share of the log intervals between events in which V rises, split for a sampled run into
the half-periods that start at a sample (V between samples: no jump inside) and those that
end at one (they hold its jump: U_k takes its step); and the sampling term of the V'
identity, v~^T (tau_held - tau_law(x)), integrated over the run (trapezoid on the half-
period log), against the dissipation -e^T K_p e - v~^T K_v v~ integrated likewise.
``--figure`` writes the position error against time for each rate (no delay).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy.integrate import trapezoid

from auvtrack.control.base import Sampled
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import ExponentialRK4
from auvtrack.sim.monitors import VDOT_TERMS

RATES = (10.0, 20.0, 50.0, 100.0, 200.0)


def _run(parts: dict[str, Any], rate: float | None, delay_samples: int, duration: float) -> Any:
    kw = dict(parts["kwargs"])
    kw["duration"] = duration
    kw["log_interval"] = 0.05
    kw["adaptive_log_interval"] = None
    law = parts["controller"]
    ctrl: Any = law
    dt = 0.01
    if rate is not None:
        period = 1.0 / rate
        dt = period / max(2, 2 * math.ceil(period / 0.02 - 1e-9))  # two log points a period
        kw["log_interval"] = period / 2
        ctrl = Sampled(law, rate_hz=rate, delay=delay_samples * period)
    kw["integrator"] = ExponentialRK4(dt=dt)
    return simulate(parts["vehicle"], parts["mission"], ctrl, **kw)


def _row(r: Any, events: list[float], rate: float | None) -> dict[str, Any]:
    t = r.time
    e = r["eta_err"]
    pos = np.linalg.norm(e[:, :3], axis=1)
    att = np.degrees(np.abs(e[:, 3:]).max(axis=1))
    v = r["V"]
    rises = np.diff(v) > 1e-9 * np.maximum(np.abs(v[1:]), 1e-300)
    span = np.array([not any(a < ev <= b for ev in events) for a, b in itertools.pairwise(t)])
    if rate is None:
        at_sample = np.ones(t.shape[0] - 1, dtype=bool)
    else:  # the half-periods that start at a sample instant
        phase = np.round((t[:-1] - t[0]) * rate * 2.0).astype(int) % 2
        at_sample = phase == 0
    terms = r["vdot_terms"]
    diss = terms[:, VDOT_TERMS.index("position")] + terms[:, VDOT_TERMS.index("velocity")]
    samp = terms[:, VDOT_TERMS.index("sampling")]
    return {
        "status": r.status,
        "t_end": float(t[-1]),
        "rms_pos": float(np.sqrt(trapezoid(pos**2, t) / max(t[-1] - t[0], 1e-12))),
        "peak_pos": float(pos.max()),
        "peak_att": float(att.max()),
        "peak_f": float(np.abs(r["f_thr"]).max()),
        "v_rises": float(rises[span & at_sample].mean()),
        "v_rises_across": float(rises[span & ~at_sample].mean()) if rate else math.nan,
        "sampling_vs_diss": float(abs(trapezoid(samp, t)) / max(abs(trapezoid(diss, t)), 1e-300)),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=None, help="default: whole mission")
    parser.add_argument("--figure", type=Path, default=None)
    args = parser.parse_args()
    spec, _ = load_scenario("paper-case-study", ["output.figures=false"])
    parts = build(spec)
    mission = parts["mission"]
    duration = args.duration or float(mission.reference.t_end - mission.reference.t_start)
    events = [float(ev.time) for ev in mission.events]
    cases: list[tuple[str, float | None, int]] = [("continuous", None, 0)]
    for rate in RATES:
        cases += [(f"{rate:g} Hz", rate, 0), (f"{rate:g} Hz + 1 sample", rate, 1)]
    _run(parts, 100.0, 0, 1.0)  # compile
    rows, curves = [], {}
    for name, rate, delay in cases:
        w0 = time.perf_counter()
        r = _run(parts, rate, delay, duration)
        row = _row(r, events, rate) | {"name": name, "wall": time.perf_counter() - w0}
        rows.append(row)
        if delay == 0:
            curves[name] = (r.time, np.linalg.norm(r["eta_err"][:, :3], axis=1))
    table = Table(
        title=f"the paper's law sampled: {duration:g} s of the case study (benchmarks/"
        f"bench_sampled_law.py, {time.strftime('%Y-%m-%d')})"
    )
    for col in ("law", "status", "until [s]", "pos RMS [mm]", "pos peak [mm]",
                "att peak [deg]", "peak f [N]", "V rises between samples",
                "V rises across a sample", "|int sampling| / |int diss|"):
        table.add_column(col, justify="left" if col == "law" else "right")
    for r in rows:
        table.add_row(
            r["name"], r["status"], f"{r['t_end']:.1f}", f"{1e3 * r['rms_pos']:.3g}",
            f"{1e3 * r['peak_pos']:.3g}", f"{r['peak_att']:.3g}", f"{r['peak_f']:.0f}",
            f"{100 * r['v_rises']:.1f} %",
            "" if math.isnan(r["v_rises_across"]) else f"{100 * r['v_rises_across']:.1f} %",
            f"{r['sampling_vs_diss']:.3g}",
        )
    Console(width=160).print(table)
    if args.figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
        for name, (t, pos) in curves.items():
            ax.semilogy(t, np.maximum(pos * 1e3, 1e-4), lw=0.8, label=name)
        for ev in events:
            ax.axvline(ev, color="0.7", lw=0.6, ls=":")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("position error [mm]")
        ax.set_title("The paper's law sampled at its rate, no delay (case study)")
        ax.legend(fontsize=8, ncol=3)
        fig.savefig(args.figure, dpi=120)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
