"""Every number of docs/bluerov2.md: the tuning rule's numbers and closed forms, the mission's
peaks, the BlueROV2 Heavy case study (scenario "bluerov2-case-study") run as `auvtrack run`
runs it with its claim table, the RexROV case study beside it, the G3 choice against the
paper's poles, and the integrator check; copies three of the run's figures to
docs/figures/bluerov2_*.png. About two minutes on two cores.

    python docs/scripts/bluerov2_case_study.py

(The compare table of the page comes from `auvtrack compare bluerov2-heavy --mission
bluerov2-sampling`.)
"""

from __future__ import annotations

import datetime
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.linalg

from auvtrack.actuators.allocation import Allocator
from auvtrack.actuators.motor import bandwidth, load_thruster_model
from auvtrack.control.presets import load_gains, similar_gains, similarity_ratios
from auvtrack.control.speed_gradient import paper_gains
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.experiments.claims import paper_claims
from auvtrack.experiments.runs import load_run, measure_run, run_events
from auvtrack.experiments.scenario import load_scenario, run_scenario
from auvtrack.guidance import load_mission

SCENARIO = "bluerov2-case-study"
DOCS = Path(__file__).resolve().parents[1]
FIGURES = {
    "path_3d": "bluerov2_path_3d",
    "x_pitch": "bluerov2_x_pitch",
    "thrust": "bluerov2_thrust",
}
#: The shipped G3 poles of the scenario [rad/s].
G3_RULE = (1086.0, 5428.0)

#: G3 settings compared (docs/bluerov2.md, "G3 for the T200").
G3 = [
    ("rule: 1086, 5428 rad/s (shipped)", ["actuators.full.observer.g3_poles=[1086.0, 5428.0]"]),
    ("paper: 1000, 5000 rad/s", ["actuators.full.observer.g3_poles=[1000.0, 5000.0]"]),
    (
        "G3 at the loop's own bandwidth: 490.4, 2452 rad/s",
        ["actuators.full.observer.g3_poles=[490.4, 2452.0]"],
    ),
    ("paper x 2: 2000, 10000 rad/s", ["actuators.full.observer.g3_poles=[2000.0, 10000.0]"]),
    ("no observer (n_r = n_ideal)", ["actuators.full.observer.enabled=false"]),
]


def git_head() -> str:
    out = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        cwd=DOCS.parent,
        check=False,
    )
    return out.stdout.strip() or "unknown"


def fmt(values: np.ndarray, spec: str = ".4g") -> str:
    return ", ".join(format(float(x), spec) for x in np.ravel(values))


def fore_aft(vehicle) -> float:
    """Distance between the foremost and the aftmost thruster [m]."""
    xs = [t.position[0] for t in vehicle.spec.thrusters.layout]
    return float(max(xs) - min(xs))


def rule() -> None:
    veh, rex = load_vehicle("bluerov2-heavy"), load_vehicle("rexrov")
    sb, sr = veh.structure(0.0), rex.structure(0.0)
    kp, kv = similar_gains(veh).arrays()[:2]
    kp0, kv0 = paper_gains().arrays()[:2]
    spec = load_thruster_model("t200")
    rates = np.diag(kv) / np.diag(sb.M)
    ask = np.abs(Allocator.build(veh).b_pinv @ (0.1 * kv)).max(axis=0)
    print("## The rule")
    print("M_ii bluerov2-heavy:", fmt(np.diag(sb.M)), "; rexrov:", fmt(np.diag(sr.M)))
    print("s_i = Gamma_k,i / gamma_k,paper:", fmt(similarity_ratios(veh)))
    print("K_v:", fmt(np.diag(kv)), "; K_v,i / M_ii [1/s]:", fmt(rates))
    gen = np.sort(scipy.linalg.eigh(kv, sb.M, eigvals_only=True))
    gen0 = np.sort(scipy.linalg.eigh(kv0, sr.M, eigvals_only=True))
    print(
        "generalized eigenvalues of (K_v, M) [1/s]: bluerov2",
        fmt(gen),
        "; paper on rexrov",
        fmt(gen0),
    )
    print(
        "D_l,ii / K_v,i [%]:",
        fmt(100 * np.diag(sb.D_l) / np.diag(kv), ".3g"),
        "; rexrov",
        fmt(100 * np.diag(sr.D_l) / np.diag(kv0), ".2g"),
    )
    bw, bw0 = bandwidth(spec, n0=spec.n_max), bandwidth(spec)
    print(
        f"T200 loop -3 dB bandwidth {bw:.1f} rad/s at 35 N, {bw0:.1f} at rest: "
        f"{bw / rates.max():.2f} x the fastest rate {rates.max():.2f} 1/s"
    )
    print(
        "largest thrust of one T200 for a 0.1 m/s (rad/s) error per DOF [N]:",
        fmt(ask, ".3g"),
        f"; {100 * ask.max() / spec.max_thrust:.0f} % of 35 N",
    )
    n_b, n_r = veh.n_thrusters, rex.n_thrusters
    per_kg, per_kg0 = n_b * 35.0 / sb.mass, n_r * 2000.0 / sr.mass
    print(
        f"thrust per kg: bluerov2 {per_kg:.3g} N/kg, rexrov {per_kg0:.3g} N/kg, "
        f"ratio {per_kg / per_kg0:.3g}"
    )
    kk, kk0 = np.diag(kv) * np.diag(kp), np.diag(kv0) * np.diag(kp0)
    print(
        "1 / (K_v,i K_p,i) [%]: bluerov2", fmt(100 / kk, ".2g"), "; rexrov", fmt(100 / kk0, ".2g")
    )
    dq = np.array([sb.D_q[i][i, i] for i in range(6)]) / np.diag(sb.M)
    dq0 = np.array([sr.D_q[i][i, i] for i in range(6)]) / np.diag(sr.M)
    print(
        "D_q,ii / M_ii [1/m, 1/rad]: bluerov2",
        fmt(dq, ".3g"),
        "; rexrov",
        fmt(dq0, ".3g"),
        "; ratio",
        fmt(dq / dq0, ".3g"),
    )
    u = 0.2
    drag = sb.D_l[0, 0] * u + sb.D_q[0][0, 0] * u * u
    print(
        f"surge drag at {u} m/s {drag:.3g} N, offset {1e3 * drag / (kk[0] + 1):.3g} mm "
        f"(K_v K_p + 1 = {kk[0] + 1:.4g} N/m)"
    )
    print()


def closed_forms(mission) -> None:
    veh, rex = load_vehicle("bluerov2-heavy"), load_vehicle("rexrov")
    sb = veh.structure(0.0)
    kp, kv = similar_gains(veh).arrays()[:2]
    kp0, kv0 = paper_gains().arrays()[:2]
    kk, kk0 = np.diag(kv) * np.diag(kp) + 1.0, np.diag(kv0) * np.diag(kp0) + 1.0
    print("## Closed forms")
    picks = [v for v in mission.variations() if v.kind == "sample_pickup"]
    g = sb.weight / sb.mass
    for p in picks:
        w = p.mass * g
        m = w * p.position[0]
        print(
            f"pickup {p.mass} kg at {p.time:.1f} s: weight {w:.3g} N -> heave offset "
            f"{1e3 * w / kk[2]:.3g} mm (K_v K_p + 1 = {kk[2]:.4g} N/m); moment {m:.3g} N m "
            f"-> pitch {math.degrees(m / kk[4]):.2g} deg (K_v K_p + 1 = {kk[4]:.4g} N m/rad)"
        )
    total = sum(p.mass for p in picks) * g
    print(f"both samples: {total:.3g} N -> {1e3 * total / kk[2]:.3g} mm heave offset")
    rp = next(v for v in load_mission("sampling").variations() if v.kind == "sample_pickup")
    rw = rp.mass * rex.structure(0.0).weight / rex.structure(0.0).mass
    print(
        f"rexrov pickup {rp.mass} kg at x = {rp.position[0]} m: pitch "
        f"{math.degrees(rw * rp.position[0] / kk0[4]):.2g} deg"
    )
    t = np.linspace(mission.t_start, mission.t_end, 200001)
    d = mission.reference.derivatives_many(t)
    i = int(np.argmax(d[:, 1, 2]))
    w = float(d[i, 1, 2])
    drag = sb.D_l[2, 2] * w + sb.D_q[2][2, 2] * w * abs(w)
    net = sb.weight - sb.buoyancy
    print(
        f"descent peak {w:.4g} m/s at {t[i]:.1f} s: drag {drag:.3g} N, net weight {net:.3g} N,"
        f" offset {-1e3 * (drag - net) / kk[2]:.3g} mm"
    )
    print()


def mission_numbers(mission) -> None:
    print("## The mission")
    t = np.linspace(mission.t_start, mission.t_end, 200001)
    d = mission.reference.derivatives_many(t)
    print(
        f"duration {mission.duration:.1f} s; arrivals {fmt(mission.arrival_times, '.1f')}; "
        f"departures {fmt(mission.departure_times, '.1f')}"
    )
    print(
        f"peak speed {np.linalg.norm(d[:, 1, :3], axis=1).max():.3g} m/s, acceleration "
        f"{np.linalg.norm(d[:, 2, :3], axis=1).max():.3g} m/s^2, yaw rate "
        f"{np.degrees(np.abs(d[:, 1, 5]).max()):.2g} deg/s, pitch "
        f"{np.degrees(d[:, 0, 4].min()):.1f} to {np.degrees(d[:, 0, 4].max()):.1f} deg"
    )
    k = list(mission.waypoint_names).index("turned")
    turn = np.degrees(mission.waypoint_poses[k, 5] - mission.waypoint_poses[k - 1, 5])
    print(f"turn on the spot {abs(turn):.0f} deg")
    poses = mission.waypoint_poses[:, :3]
    print(f"largest distance from the start {np.linalg.norm(poses - poses[0], axis=1).max():.3g} m")
    for v in mission.variations():
        print(" ", v)
    for mname, vname in (("sampling", "rexrov"), ("bluerov2-sampling", "bluerov2-heavy")):
        mass = load_vehicle(vname).structure(0.0).mass
        picks = [v.mass for v in load_mission(mname).variations() if v.kind == "sample_pickup"]
        print(
            f"{mname}: samples {picks} kg = {fmt(100 * np.asarray(picks) / mass, '.2g')} % of "
            f"{mass:g} kg"
        )
    print()


def summary(label: str, r) -> None:
    ch = r.channels
    e = ch["eta_err"].data
    pos = np.linalg.norm(e[:, :3], axis=1)
    att = np.linalg.norm(e[:, 3:], axis=1)
    t = r.time
    out = {
        "RMS / peak position [mm]": (
            1e3 * np.sqrt(np.trapezoid(pos**2, t) / (t[-1] - t[0])),
            1e3 * pos.max(),
        ),
        "RMS / peak attitude [deg]": (
            np.degrees(np.sqrt(np.trapezoid(att**2, t) / (t[-1] - t[0]))),
            np.degrees(att.max()),
        ),
        "peak |f| [N]": (np.abs(ch["f_thr"].data).max(),),
        "log instants with the allocation scaled [%]": (
            100 * np.mean(ch["alloc_scale"].data < 1.0),
        ),
        "voltage saturated [s]": (float(ch["saturation_time"].data[-1].max()),),
        "max |Delta f| [% of f_max]": (np.abs(ch["delta_f_pct"].data).max(),),
        "max |n - G3 n_ideal| [rad/s]": (np.abs(ch["n_thr"].data - ch["n_ideal_g3"].data).max(),),
    }
    print(
        f"{label}: "
        + "; ".join(f"{k} " + " / ".join(f"{x:.4g}" for x in v) for k, v in out.items())
    )


def case_study(tmp: Path) -> None:
    run_dir = tmp / "run"
    exe = Path(sys.executable).with_name("auvtrack")
    t0 = time.perf_counter()
    subprocess.run(
        [str(exe), "run", SCENARIO, "-o", str(run_dir)], check=True, stdout=subprocess.DEVNULL
    )
    wall = time.perf_counter() - t0
    run = load_run(run_dir)
    ds = run.dataset
    assert ds is not None and run.ok, run.message
    veh = load_vehicle("bluerov2-heavy")
    print("## The case study (auvtrack run bluerov2-case-study, log every 0.1 s)")
    integration = run.solver.get("wall_time_s", float("nan"))
    print(f"whole command {wall:.1f} s; integration {integration:.2f} s")
    e = ds["eta_err"].values
    pos = np.linalg.norm(e[:, :3], axis=1)
    print(
        f"peak |x~|, |y~|, |z~| [mm] {fmt(1e3 * np.abs(e[:, :3]).max(0), '.3g')}; peak |phi~|,"
        f" |theta~|, |psi~| [deg] {fmt(np.degrees(np.abs(e[:, 3:]).max(0)), '.3g')}"
    )
    print(
        f"peak position error at t = {float(ds['time'][pos.argmax()]):.1f} s, "
        f"{100 * pos.max() / fore_aft(veh):.2g} % of the {fore_aft(veh):.3g} m between the fore"
        " and aft thrusters"
    )
    events = run_events(ds, run.manifest)
    m = measure_run(ds, events, run.scenario, manifest=run.manifest)
    print()
    print("| # | claim | measured on this run | verdict |")
    print("|---|---|---|---|")
    for k, c in enumerate(paper_claims(m, run.scenario), start=1):
        measured = " ".join(c.measured.split())
        print(f"| {k} | {c.key} | {measured} | {c.verdict} |")
    for name, target in FIGURES.items():
        shutil.copyfile(run_dir / "figures" / f"{name}.png", DOCS / "figures" / f"{target}.png")
    print()
    for scenario, label in ((SCENARIO, "bluerov2"), ("paper-case-study", "rexrov")):
        for log in ("0.1", "0.01"):
            spec, _ = load_scenario(scenario, [f"integrator.log_interval={log}"])
            summary(f"{label}, 10 ms step, log every {log} s", run_scenario(spec))
    rex = load_vehicle("rexrov")
    spec, _ = load_scenario("paper-case-study")
    r = run_scenario(spec)
    pos = np.linalg.norm(r.channels["eta_err"].data[:, :3], axis=1)
    print(
        f"rexrov peak position error {100 * pos.max() / fore_aft(rex):.2g} % of its "
        f"{fore_aft(rex):.3g} m between the fore and aft thrusters"
    )
    print()


def g3_choice() -> None:
    t200, rex2kn = load_thruster_model("t200"), load_thruster_model("rexrov-2kn")
    ratio = bandwidth(t200, n0=t200.n_max) / bandwidth(rex2kn, n0=rex2kn.n_max)
    m = t200.motor
    lead = m.inductance * m.inertia / m.torque_constant
    p = t200.propeller
    print("## G3")
    print(
        f"bandwidth at rated thrust: t200 {bandwidth(t200, n0=t200.n_max):.2f}, rexrov-2kn "
        f"{bandwidth(rex2kn, n0=rex2kn.n_max):.2f} rad/s, ratio {ratio:.5g}: poles "
        f"{1000 * ratio:.1f}, {5000 * ratio:.1f} rad/s"
    )
    for poles in (G3_RULE, (1000.0, 5000.0)):
        v = lead * poles[0] * poles[1]
        print(
            f"G3 {poles}: L J p1 p2 / K_t = {v:.3g} V per rad/s, "
            f"{m.voltage_limit / v:.3g} rad/s steps within {m.voltage_limit:g} V"
        )
    spec, _ = load_scenario(SCENARIO, ["integrator.log_interval=0.01"])
    r = run_scenario(spec)
    ch = r.channels
    f, va = ch["f_ideal"].data, ch["v_a"].data
    cross = np.nonzero(np.sign(f[1:]) * np.sign(f[:-1]) < 0)
    va_x = float(np.abs(va[1:][cross]).max())
    print(
        f"K2 / K1 = {p.k2 / p.k1:.3g} rad/s per m/s; {len(cross[0])} thrust reversals, inflow "
        f"there at most {va_x:.3g} m/s: n_ideal jumps {p.k2 / p.k1 * va_x:.3g} rad/s"
    )
    df = np.abs(ch["delta_f_pct"].data)
    i, j = np.unravel_index(df.argmax(), df.shape)
    t = r.time
    w = np.nonzero((t >= t[i] - 0.03) & (t <= t[i] + 0.05))[0]
    print(
        f"largest Delta f at t = {t[i]:.2f} s, thruster {j}: f_ideal "
        + ", ".join(f"{t[k]:.2f} s {f[k, j]:.3g} N" for k in w)
    )
    print()
    print("1 ms steps, log every 0.01 s")
    print(
        "| G3 | max abs Delta f [% of 35 N] | max abs n - G3 n_ideal [rad/s] | "
        "voltage saturated [ms] | RMS / peak position error [mm] |"
    )
    print("|---|---|---|---|---|")
    for label, over in G3:
        spec, _ = load_scenario(
            SCENARIO, [*over, "integrator.dt=0.001", "integrator.log_interval=0.01"]
        )
        r = run_scenario(spec)
        ch = r.channels
        e = np.linalg.norm(ch["eta_err"].data[:, :3], axis=1)
        print(
            f"| {label} | {np.abs(ch['delta_f_pct'].data).max():.4f} | "
            f"{np.abs(ch['n_thr'].data - ch['n_ideal_g3'].data).max():.4f} | "
            f"{1e3 * ch['saturation_time'].data[-1].max():.3g} | "
            f"{1e3 * np.sqrt(np.mean(e**2)):.4f} / {1e3 * e.max():.4f} |"
        )
    print()


def integrator_check() -> None:
    print("## Integrator (log every 0.01 s; reference: exponential RK4 at 1 ms)")
    runs = {}
    for label, over in [
        ("default 10 ms", []),
        ('preset "accurate" 2.5 ms', ['integrator.preset="accurate"']),
        ("1 ms", ["integrator.dt=0.001"]),
    ]:
        spec, _ = load_scenario(SCENARIO, [*over, "integrator.log_interval=0.01"])
        runs[label] = run_scenario(spec)
        summary(label, runs[label])
    ref = runs["1 ms"]
    for label in ("default 10 ms", 'preset "accurate" 2.5 ms'):
        ch, rc = runs[label].channels, ref.channels
        d = np.abs(ch["eta_n"].data - rc["eta_n"].data)
        df = np.abs(ch["f_thr"].data - rc["f_thr"].data)
        print(
            f"{label} against 1 ms: position {d[:, :3].max():.3g} m "
            f"(t = {ref.time[d[:, :3].max(1).argmax()]:.1f} s), attitude {d[:, 3:].max():.3g} rad "
            f"(t = {ref.time[d[:, 3:].max(1).argmax()]:.1f} s), thrust {df.max():.3g} N "
            f"(t = {ref.time[df.max(1).argmax()]:.1f} s)"
        )
    print()


def main() -> None:
    print(f"# {datetime.date.today().isoformat()}, commit {git_head()}")
    assert load_gains("bluerov2-heavy").K_p == paper_gains().K_p
    mission = load_mission("bluerov2-sampling")
    rule()
    mission_numbers(mission)
    closed_forms(mission)
    with tempfile.TemporaryDirectory() as tmp:
        case_study(Path(tmp))
    g3_choice()
    integrator_check()


if __name__ == "__main__":
    main()
