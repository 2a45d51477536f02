"""Detection delays and false alarms of the observer-based fault detector on the case study
(docs/faults.md, "The observer-based detector"): the table printed there.

    PYTHONPATH=src python scripts/detector_delays.py [--cases 1@100,4@250] [--after 80]

(about a minute of wall time on the 2-core machine, once the loop is compiled).

The paper's case study (scenario ``paper-case-study``: full chains with the observer, the
exponential engine at its 0.01 s step) is run logged at every step, without a detector:
once fault-free over the whole mission, and once for each fault of each case (the thruster
off; at 50, 20, 90 and 97 % efficiency; and fouling, a ramp to 50 % over 60 s; from the
case's instant, run ``--after`` seconds past it). From each run's residual
r = f_thr - f_ideal at every step end, the detector's rule (the first step end at which
|r_i| has stayed above the threshold for the persistence) gives, for every (threshold,
persistence) of the grid, the first thruster it would declare
and when. That is exactly what a run with the detector does up to its first declaration:
until then such a run is the detector-free one bit for bit (the detector only reads the
signals; tests/sim/test_fault_detector.py), and the logged residual at a step end is the
one the detector evaluates there. Only the first declaration is computed (after it the
allocation drops that thruster and the run differs). The last part runs the detector
itself for one setting per fault and checks that its report is the computed one.

A declaration before the fault, or of another thruster, is a false alarm; the fault-free
column says whether (and when) a setting fires on the healthy mission, whose residual is
the chains' thrust error Delta f (58): spikes of milliseconds at thrust reversals and at
the sample pickups (190 s, 320 s), and the sloshing between them.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

THRESHOLDS = (2.0, 5.0, 10.0, 20.0, 50.0)  # [N]
PERSISTENCES = (0.0, 0.05, 0.2, 0.5)  # [s]
#: (column, efficiency (None: off), ramp [s])
FAULTS = (
    ("off", None, 0.0),
    ("k 0.5", 0.5, 0.0),
    ("k 0.2", 0.2, 0.0),
    ("k 0.9", 0.9, 0.0),
    ("k 0.97", 0.97, 0.0),
    ("ramp to 0.5 in 60 s", 0.5, 60.0),
)


def first_declaration(
    t: np.ndarray, r: np.ndarray, threshold: float, persistence: float
) -> tuple[float, int, float] | None:
    """(declared instant, thruster, onset) of the first thruster the rule declares on the
    residual r (n, thrusters) at the step ends t (n,); None: none."""
    best: tuple[float, int, float] | None = None
    above = np.abs(r) > threshold
    for i in range(r.shape[1]):
        a = above[:, i]
        if not a.any():
            continue
        # start of the run of 'above' each index belongs to
        starts = np.flatnonzero(a & ~np.concatenate([[False], a[:-1]]))
        ends = np.flatnonzero(a & ~np.concatenate([a[1:], [False]]))
        for s, e in zip(starts, ends, strict=True):
            # as the loop tests it: to 1e-9 of the clock (PERSIST_RTOL)
            ok = t[s : e + 1] - t[s] >= persistence - 1e-9 * np.maximum(1.0, t[s : e + 1])
            if ok.any():
                # the first step end of the run with t - onset >= persistence
                k = s + int(np.argmax(ok))
                if best is None or t[k] < best[0]:
                    best = (float(t[k]), i, float(t[s]))
                break
    return best


def _run(over: list[str], faults: list[Any], duration: float | None) -> Any:
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    sets = [*over, "integrator.log_interval=0.01", "output.figures=false", "output.report=false"]
    if duration is not None:
        sets.append(f"duration={duration}")
    spec, _ = load_scenario("paper-case-study", sets)
    if faults:
        spec = spec.model_copy(update={"faults": tuple(faults)})
    return run_scenario(spec)


def _residual(res: Any) -> tuple[np.ndarray, np.ndarray]:
    ch = res.channels
    return np.asarray(res.time), ch["f_thr"].data - ch["f_ideal"].data


def _cell(d: tuple[float, int, float] | None, t_fault: float | None, thruster: int) -> str:
    if d is None:
        return "none"
    t_d, i, _ = d
    if t_fault is None:
        return f"FA {t_d:.2f} s (thr {i})"
    if i != thruster or t_d < t_fault:
        return f"FA {t_d:.2f} s (thr {i})"
    return f"{t_d - t_fault:.2f}"


def _case(arg: str) -> tuple[int, float]:
    thr, at = arg.split("@")
    return int(thr), float(at)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument(
        "--cases",
        default="1@100,4@250",
        help="faulted thruster@fault time [s], comma-separated (default: a horizontal "
        "thruster in the transit, a vertical one after the first pickup)",
    )
    ap.add_argument("--after", type=float, default=80.0, help="run this long past the fault")
    args = ap.parse_args()
    from auvtrack.actuators.faults import ThrusterFault

    w0 = time.perf_counter()
    free = _run([], [], None)
    t_free, r_free = _residual(free)
    print(
        f"fault-free case study: {t_free[-1]:.1f} s, max |r| {np.abs(r_free).max():.2f} N "
        f"(thruster {int(np.argmax(np.abs(r_free).max(axis=0)))}), "
        f"99.9th percentile {np.percentile(np.abs(r_free), 99.9):.3f} N",
        flush=True,
    )
    cases = [_case(c) for c in args.cases.split(",")]
    runs: dict[tuple[int, float, str], tuple[np.ndarray, np.ndarray]] = {}
    fault_objs: dict[tuple[int, float, str], ThrusterFault] = {}
    for thruster, t_f in cases:
        for name, k, ramp in FAULTS:
            f = (
                ThrusterFault(time=t_f, thruster=thruster, kind="off")
                if k is None
                else ThrusterFault(
                    time=t_f, thruster=thruster, kind="efficiency", efficiency=k, ramp=ramp
                )
            )
            fault_objs[(thruster, t_f, name)] = f
            runs[(thruster, t_f, name)] = _residual(_run([], [f], t_f + args.after))
        window = (t_free >= t_f) & (t_free <= t_f + args.after)
        cmd = np.abs(free.channels["f_ideal"].data[window, thruster])
        print(
            f"thruster {thruster} from {t_f:g} s: healthy |f_ideal| median {np.median(cmd):.1f} "
            f"N, min {cmd.min():.1f} N, max {cmd.max():.1f} N over the {args.after:g} s after",
            flush=True,
        )
    print(
        "\ndelay [s] from the fault to the declaration (within the run), 'FA': false alarm "
        "(first declaration before the fault or of another thruster), 'none': nothing "
        "declared\n"
    )
    for thruster, t_f in cases:
        print(f"\nthruster {thruster} faulted at {t_f:g} s\n")
        print(
            "| threshold [N] | persistence [s] | fault-free mission | "
            + " | ".join(n for n, _, _ in FAULTS)
            + " |"
        )
        print("|---|---|---|" + "---|" * len(FAULTS))
        for thr in THRESHOLDS:
            for per in PERSISTENCES:
                cells = [_cell(first_declaration(t_free, r_free, thr, per), None, -1)]
                for name, _, _ in FAULTS:
                    t, r = runs[(thruster, t_f, name)]
                    cells.append(_cell(first_declaration(t, r, thr, per), t_f, thruster))
                print(f"| {thr:g} | {per:g} | " + " | ".join(cells) + " |", flush=True)
    # the detector itself, one setting: its report is the computed first declaration
    thr, per = 10.0, 0.2
    over = [
        'actuators.detector.kind="observer"',
        f"actuators.detector.threshold={thr}",
        f"actuators.detector.persistence={per}",
    ]
    print(f"\ncheck with the detector in the loop (threshold {thr:g} N, persistence {per:g} s):")
    checks = [(None, [], None)] + [(key, [f], key[1] + args.after) for key, f in fault_objs.items()]
    for key, faults, duration in checks:
        res = _run(over, faults, duration)
        rep = res.solver["detector"]["declared"]
        got = min((d["declared_s"] for d in rep), default=None)
        t, r = (t_free, r_free) if key is None else runs[key]
        want = first_declaration(t, r, thr, per)
        same = (got is None and want is None) or (
            got is not None and want is not None and abs(got - want[0]) < 1e-9
        )
        label = (
            "fault-free mission" if key is None else f"thruster {key[0]} at {key[1]:g} s {key[2]}"
        )
        print(
            f"  {label}: declared {[(d['thruster'], d['declared_s']) for d in rep]}, "
            f"computed {None if want is None else (want[1], want[0])}: "
            f"{'same' if same else 'DIFFERENT'}",
            flush=True,
        )
    print(f"\n{time.perf_counter() - w0:.0f} s of wall time")


if __name__ == "__main__":
    main()
