"""What sensors and the filter cost in the closed loop (issue 19, "Cost": at most 50 % on
the engine's time per simulated second), side by side in one process.

Run:  .venv/bin/python benchmarks/bench_sensing.py [--duration S] [--repeat R]

The scenario paper-case-study-sensing (the law sampled at 25 Hz, full thrusters,
exponential RK4 at 10 ms, the STIM300 at 125 Hz, DVL, pressure, compass, USBL, the filter
at 25 Hz), its first ``--duration`` seconds (default 60), in four settings:

* the sampled run without sensing (the baseline);
* sensors only, the controller on the truth (no filter);
* sensors and the filter, the controller on the truth (the run is the baseline's, bit
  for bit: what the sensing costs, with the same steps);
* sensors and the filter, the controller on the estimate (its command is noisier: the
  engine's step count and its fallbacks at the voltage limit change too, so the wall time
  is not the sensing's alone).

Each: best of ``--repeat`` wall times after a warm-up run; ms per simulated second; the
ratio to the baseline; the sensing's own wall time (``solver.sensing.wall_time_s``: the
Python part at the sample instants, truth rows excluded, as those are taken inside the
compiled segment); the exponential steps that fell back to multirate steps at the voltage
limit.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.engine import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    spec, _ = load_scenario("paper-case-study-sensing", [f"duration={args.duration}"])
    parts = build(spec)
    kw = dict(parts["kwargs"])
    full = kw["sensing"]
    cases = {
        "sampled, no sensing": None,
        "sensors only, on the truth": full.model_copy(
            update={"estimator": "none", "controller_reads": "truth"}
        ),
        "sensors + filter, on the truth": full.model_copy(update={"controller_reads": "truth"}),
        "sensors + filter, on the estimate": full,
    }

    def run(s: object, duration: float | None = None) -> tuple[float, object]:
        w0 = time.perf_counter()
        extra = {"duration": duration} if duration else {}
        r = simulate(parts["vehicle"], parts["mission"], parts["controller"],
                     **{**kw, "sensing": s, **extra})  # fmt: skip
        return time.perf_counter() - w0, r

    for s in cases.values():
        run(s, 1.0)  # warm-up: kernels loaded or compiled
    best: dict[str, tuple[float, object]] = {}
    for _ in range(args.repeat):
        for name, s in cases.items():
            w, r = run(s)
            if name not in best or w < best[name][0]:
                best[name] = (w, r)
    base = best["sampled, no sensing"][0]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}; {args.duration:g} s simulated, best of "
          f"{args.repeat}")  # fmt: skip
    print(f"| {'setting':34s} | wall s | ms per sim-s | ratio | sensing s | fallback steps |")
    print("|---|---|---|---|---|---|")
    for name, (w, r) in best.items():
        sol = r.solver  # type: ignore[attr-defined]
        sens = sol.get("sensing", {}).get("wall_time_s")
        fb = sol.get("multirate_steps_saturation")
        print(f"| {name:34s} | {w:6.3f} | {1e3 * w / args.duration:12.2f} | {w / base:5.2f} | "
              f"{'-' if sens is None else f'{sens:.3f}'} | {fb} |")  # fmt: skip


if __name__ == "__main__":
    main()
