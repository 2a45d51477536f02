"""What the observer-based fault detector costs a run (docs/faults.md, "The observer-based
detector"): the paper's case study (``paper-case-study``: full chains, the exponential
engine at 0.01 s) without a detector and with ``kind = "observer"`` (the defaults; nothing
is declared on the fault-free mission, so both runs integrate the same trajectory), the
integration's wall time (the result's ``solver["wall_time_s"]``) and its ratio.

Run:  PYTHONPATH=src python benchmarks/bench_detector.py [--duration S] [--repeats 5]

Each setting is run once first to compile, then ``--repeats`` times alternating; the
median is printed. One process; BLAS held to one thread.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np


def _run(duration: float | None, detector: bool) -> float:
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    sets = ["output.figures=false", "output.report=false"]
    if duration is not None:
        sets.append(f"duration={duration}")
    if detector:
        sets.append('actuators.detector.kind="observer"')
    spec, _ = load_scenario("paper-case-study", sets)
    res = run_scenario(spec)
    assert res.ok, res.message
    if detector:
        assert res.solver["detector"]["declared"] == []
    return float(res.solver["wall_time_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=None, help="default: the mission")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    _run(1.0, False)
    _run(1.0, True)
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(args.repeats):
        for det in (False, True):
            times[det].append(_run(args.duration, det))
    base, det = float(np.median(times[False])), float(np.median(times[True]))
    span = "the whole mission" if args.duration is None else f"the first {args.duration:g} s"
    print(f"paper-case-study, {span}, exponential RK4 at 0.01 s")
    print(f"| detector | integration wall time [s] (median of {args.repeats}) | ratio |")
    print("|---|---|---|")
    print(f"| none | {base:.2f} | 1 |")
    print(f"| observer (defaults) | {det:.2f} | {det / base:.2f} |")


if __name__ == "__main__":
    main()
