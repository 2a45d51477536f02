"""The noise table of docs/estimation.md: the case study on the shipped sensors through the
filter (scenario paper-case-study-sensing), for the paper's law, the paper's law with each
robust modification, the fast-adaptation preset and the matched PID, at 1x, 3x and 10x the
datasheet noise (``sensing.noise_scale``); and the same on the truth (no noise) for
reference.

    .venv/bin/python scripts/noise_table.py [--duration S] [--mission NAME] [--out FILE]
        [--controllers LABELS] [--noise SCALES]

    (the one-hour survey: --mission survey-hour --controllers "paper's law,+ e-mod 1"
     --out docs/figures/noise_table_survey_hour.md)

Per run: the RMS and peak position tracking error |p - p_r| over the run, the peak after
the first 60 s, the estimate's RMS position error, the mean NEES, the parameter drift
(sum over the groups of ||U_k||_F at the end and its peak; ||U_k - U_k*||_F summed, at the
end), and the status. Writes a Markdown table (default docs/figures/noise_table.md) and
prints it. Every number is of one run (seed 0) on the engine the scenario names.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.engine import simulate

CONTROLLERS: dict[str, list[str]] = {
    "paper's law": [],
    "+ e-mod 1": ["controller.e_modification=1.0"],
    "+ dead zone 1e-3": ["controller.dead_zone=0.001"],
    "+ projection 1e3": ["controller.projection_radius=1000.0"],
    "learning preset": ['controller.gains="learning"'],
    "PID": ['controller.kind="pid"'],
}
NOISE = [1.0, 3.0, 10.0]


def metrics(res: object) -> dict[str, float | str]:
    ch = res.channels  # type: ignore[attr-defined]
    t = np.asarray(res.time)  # type: ignore[attr-defined]
    p = np.asarray(ch["eta_n"].data)[:, :3]
    out: dict[str, float | str] = {"status": res.status}  # type: ignore[attr-defined]
    if "eta_r_n" in ch:
        e = np.linalg.norm(p - np.asarray(ch["eta_r_n"].data)[:, :3], axis=1)
        out["rms_mm"] = 1e3 * float(np.sqrt(np.mean(e**2)))
        out["peak_mm"] = 1e3 * float(np.max(e))
        late = t >= 60.0
        out["peak60_mm"] = 1e3 * float(np.max(e[late])) if late.any() else math.nan
    if "est_error" in ch:
        err = np.asarray(ch["est_error"].data)[:, :3]
        out["est_rms_mm"] = 1e3 * float(np.sqrt(np.nanmean(np.sum(err**2, axis=1))))
        out["nees"] = float(np.nanmean(np.asarray(ch["est_nees"].data)))
    if "u_norm" in ch:
        un = np.asarray(ch["u_norm"].data).sum(axis=1)
        out["u_end"], out["u_peak"] = float(un[-1]), float(np.max(un))
    if "u_error" in ch:
        out["u_err_end"] = float(np.asarray(ch["u_error"].data)[-1].sum())
    return out


def run(overrides: list[str]) -> tuple[dict[str, float | str], float]:
    spec, _ = load_scenario("paper-case-study-sensing", overrides)
    parts = build(spec)
    w0 = time.perf_counter()
    res = simulate(parts["vehicle"], parts["mission"], parts["controller"], **parts["kwargs"])
    return metrics(res), time.perf_counter() - w0


def fmt(v: float | str | None, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return "nan" if not math.isfinite(v) else f"{v:.{digits}g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=None, help="s (default: the mission)")
    ap.add_argument("--mission", default=None, help="another mission (e.g. survey-current)")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/noise_table.md"))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS),
                    help="comma-separated labels of CONTROLLERS (default: all)")
    ap.add_argument("--noise", default=",".join(f"{k:g}" for k in NOISE),
                    help="comma-separated noise scales (default 1,3,10); the truth is run too")
    args = ap.parse_args()
    chosen = [c.strip() for c in args.controllers.split(",")]
    unknown = [c for c in chosen if c not in CONTROLLERS]
    if unknown:
        ap.error(f"unknown controllers {unknown}; known: {list(CONTROLLERS)}")
    scales = [float(k) for k in args.noise.split(",")]
    common = []
    if args.duration is not None:
        common.append(f"duration={args.duration}")
    if args.mission is not None:
        common.append(f'mission="{args.mission}"')
    head = ("| controller | noise | status | RMS mm | peak mm | peak after 60 s mm | "
            "estimate RMS mm | mean NEES | sum ||U_k|| end | peak | sum ||U_k - U_k*|| end | "
            "wall s |")  # fmt: skip
    lines = [head, "|" + "---|" * 12]
    for label in chosen:
        over = CONTROLLERS[label]
        for noise in [0.0, *scales]:
            o = [*common, *over]
            if noise == 0.0:
                o.append('sensing.controller_reads="truth"')  # the exact state
            else:
                o.append(f"sensing.noise_scale={noise}")
            try:
                m, wall = run(o)
            except Exception as exc:  # a configuration the law cannot run: say so
                lines.append(f"| {label} | {noise:g}x | error: {type(exc).__name__} |" + " - |" * 9)
                print(lines[-1], flush=True)
                continue
            lines.append(
                f"| {label} | {'truth' if noise == 0.0 else f'{noise:g}x'} | {m['status']} | "
                f"{fmt(m.get('rms_mm'))} | {fmt(m.get('peak_mm'))} | {fmt(m.get('peak60_mm'))} | "
                f"{fmt(m.get('est_rms_mm')) if noise else '-'} | "
                f"{fmt(m.get('nees')) if noise else '-'} | "
                f"{fmt(m.get('u_end'))} | {fmt(m.get('u_peak'))} | {fmt(m.get('u_err_end'))} | "
                f"{wall:.2f} |"
            )
            print(lines[-1], flush=True)
    text = (
        f"<!-- written by scripts/noise_table.py {' '.join(common)} controllers: "
        f"{', '.join(chosen)}; noise {args.noise}; do not edit -->\n"
        + "\n".join(lines)
        + "\n"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
