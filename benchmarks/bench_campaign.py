"""Throughput of a campaign (issue 8): serial against a local Dask cluster of 1 and 2
workers, and what Dask costs.

Run:  .venv/bin/python benchmarks/bench_campaign.py [--runs N] [--duration S] [--full]

The campaign is the shipped ``mass-and-sloshing`` (the paper's law, the law with Gamma x 100,
computed torque with a 30 % low model and the PID, on the sampling mission with static
thrusters; the fast engine, which is RK4 at 10 ms without thruster chains) cut to
``--duration`` seconds of mission and resized to ``--runs`` runs (a multiple of its 4
controllers); with ``--full`` the thrusters are the case study's (full chains with the
observer, exponential RK4 at 10 ms). Each mode runs the whole campaign into a fresh
directory; the numba kernels are compiled (or loaded from the on-disk cache) before the
clock starts.

Printed per mode:

- throughput: simulated vehicle-seconds per wall second, over the run phase (first task
  submitted to last result written) and over the whole call (planning, cluster start,
  worker warm-up, runs, consolidation);
- speed-up of the run phase against serial;
- overhead: 1 - (seconds spent inside the runs' tasks) / (workers x wall seconds), over the
  run phase and over the whole call. Serially it is what the campaign's own bookkeeping
  costs (parts, metrics table); with Dask it adds scheduling, transfers, idle workers at
  the tail, and (whole call) cluster start and warm-up.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from auvtrack.experiments.campaign import run_campaign, shipped_campaigns

#: ``--full``: the case study's own actuators (full thruster chains with the observer,
#: paper Sections 4-6) instead of the campaign's static thrusters.
FULL = (
    'actuators={ mode = "full", allocation = { method = "pseudo_inverse", saturation = "scale" } }'
)


def campaign_text(runs: int, duration: float, full: bool = False) -> str:
    """The shipped campaign with ``runs`` runs of ``duration`` s (with ``full`` thruster
    dynamics: the case-study model)."""
    text = shipped_campaigns()["mass-and-sloshing"].read_text()
    laws = 4
    if runs % laws:
        raise SystemExit(f"--runs must be a multiple of {laws} (the controllers of the grid)")
    edits = [
        ("samples = 16\n", f"samples = {runs // laws}\n"),
        ("overrides = [\n", f'overrides = [\n  "duration={duration!r}",\n'),
    ]
    for old, new in edits:
        if old not in text:  # pragma: no cover - the shipped file changed
            raise SystemExit(f"the shipped campaign no longer contains {old!r}")
        text = text.replace(old, new, 1)
    if full:
        static = next(line for line in text.splitlines() if line.startswith("  'actuators="))
        text = text.replace(static, f"  '{FULL}',", 1)
    return text.replace('name = "mass-and-sloshing"', 'name = "bench-campaign"', 1)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--full", action="store_true", help="full thruster dynamics")
    args = parser.parse_args()
    console = Console()
    if not console.is_terminal:
        console = Console(width=200)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "bench.toml"
        file.write_text(campaign_text(args.runs, args.duration, args.full))
        warm = Path(tmp) / "warm.toml"  # compile the kernels (or load them) before any clock
        warm.write_text(campaign_text(4, 1.0, args.full))
        run_campaign(warm, Path(tmp) / "warm", workers=0)
        rows = []
        for label, workers in (("serial", 0), ("local Dask", 1), ("local Dask", 2)):
            t0 = time.perf_counter()
            out = run_campaign(file, Path(tmp) / f"{label}-{workers}", workers=workers)
            wall = time.perf_counter() - t0
            if not out.complete:
                raise SystemExit(f"{label} {workers}: {out.n_runs - out.n_recorded} runs missing")
            t = out.timings
            n = max(1, int(t["workers"]))
            rows.append(
                {
                    "mode": label,
                    "workers": workers,
                    "sim": float(t["simulated_s"]),
                    "wall": wall,
                    "run": float(t["run_s"]),
                    "compute": float(t["worker_compute_s"]),
                    "start": float(t["cluster_start_s"]) + float(t["worker_warm_s"]),
                    "n": n,
                    "failed": out.n_failed,
                }
            )
    load1 = os.getloadavg()
    serial_run = rows[0]["run"]
    table = Table(
        title=f"campaign throughput: {args.runs} runs x {args.duration:g} s"
        f"{', full thrusters' if args.full else ''}, "
        f"{platform.machine()}, {os.cpu_count()} CPUs (load {load0[0]:.1f} -> {load1[0]:.1f})"
    )
    for col in (
        "mode",
        "workers",
        "simulated [s]",
        "wall [s]",
        "run phase [s]",
        "start + warm-up [s]",
        "sim-s / wall-s (runs)",
        "sim-s / wall-s (whole)",
        "speed-up (runs)",
        "overhead (runs)",
        "overhead (whole)",
    ):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["mode"],
            str(r["workers"]),
            f"{r['sim']:.0f}",
            f"{r['wall']:.1f}",
            f"{r['run']:.1f}",
            f"{r['start']:.1f}",
            f"{r['sim'] / r['run']:.0f}",
            f"{r['sim'] / r['wall']:.0f}",
            f"{serial_run / r['run']:.2f}",
            f"{100.0 * (1.0 - r['compute'] / (r['n'] * r['run'])):.1f} %",
            f"{100.0 * (1.0 - r['compute'] / (r['n'] * r['wall'])):.1f} %",
        )
    console.print(table)
    if any(r["failed"] for r in rows):
        console.print(f"runs not completed: {[r['failed'] for r in rows]}")


if __name__ == "__main__":
    main()
