"""The shipped sliding-mode example beside the paper's law: the tracking error of
examples/sliding_mode.py (plain Python at 100 Hz) and of the speed-gradient law (in
continuous time, and sampled at 100 Hz like the example) on the example's scenario (the
paper's case study: RexROV, the sampling mission with its two pickups and sloshing, full
thruster chains with the observer, exponential RK4 at 10 ms), the whole mission. Each run
is the example's scenario with that controller table (auvtrack.experiments.compare).
Writes docs/figures/sliding_mode_tracking.png and prints the table quoted in
docs/python-controllers.md ("The sliding-mode example").

Run: python docs/scripts/sliding_mode_figure.py   (about a minute once compiled)
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import auvtrack
from auvtrack.experiments.compare import compare
from auvtrack.experiments.metrics import attitude_error_norm, position_error_norm
from auvtrack.experiments.scenario import read_scenario_file
from auvtrack.guidance.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "sliding-mode.toml"
FIG = ROOT / "docs" / "figures" / "sliding_mode_tracking.png"


def main() -> None:
    data = read_scenario_file(EXAMPLE)
    smc = data.pop("controller")
    base = {k: v for k, v in data.items() if k not in ("name", "description")}
    rows, results = compare(
        base,
        contenders=["adaptive"],
        extra={
            "adaptive-100Hz": (
                "the paper's law sampled at 100 Hz",
                {"kind": "speed_gradient", "rate_hz": 100.0},
            ),
            "sliding-mode": (data.get("description", "sliding mode"), smc),
        },
    )
    labels = {
        "adaptive": "paper's law, continuous",
        "adaptive-100Hz": "paper's law, 100 Hz",
        "sliding-mode": "sliding mode (examples/sliding_mode.py), 100 Hz",
    }
    mission = load_mission(results["adaptive"].scenario["mission"])
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for name, r in results.items():
        assert r.ok, (name, r.message)
        e = r["eta_err"]
        a1.semilogy(r.time, 1e3 * position_error_norm(e), label=labels[name], lw=0.9)
        a2.semilogy(r.time, np.degrees(attitude_error_norm(e)), label=labels[name], lw=0.9)
    for ev in mission.events:
        for ax in (a1, a2):
            ax.axvline(float(ev.time), color="0.6", lw=0.6, ls=":")
    a1.set_ylabel("||position error|| [mm]")
    a2.set_ylabel("||attitude error|| [deg]")
    a2.set_xlabel("t [s]")
    a1.legend(loc="lower right", fontsize=8)
    a1.set_title(
        "Tracking error on the case study (full thrusters, observer); dotted: mission events",
        fontsize=10,
    )
    fig.savefig(FIG, dpi=110)
    day = datetime.datetime.now(datetime.UTC).date().isoformat()
    print(f"python docs/scripts/sliding_mode_figure.py, {day}, auvtrack {auvtrack.__version__}")
    print("| controller | pos RMS [mm] | pos peak [mm] | att RMS [deg] | att peak [deg] | "
          "peak after pickups [mm] | peak f [N] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        after = ", ".join(f"{1e3 * p:.3g}" for p in r.peak_after_pickup_m)
        print(
            f"| {labels[r.name]} | {1e3 * r.rms_position_m:.3g} | {1e3 * r.peak_position_m:.3g} "
            f"| {r.rms_attitude_deg:.3g} | {r.peak_attitude_deg:.3g} | {after} | "
            f"{r.peak_thrust_n:.4g} |"
        )
    print(f"wrote {FIG.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
