"""Body of ``auvtrack compare``: run the contenders, render the table, write the files."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.table import Table

from auvtrack.errors import ConfigError
from auvtrack.experiments.compare import CONTENDERS, ComparisonRow, compare, rows_as_records

#: What ``auvtrack compare`` writes into its output directory: an earlier comparison there
#: is refused without ``--overwrite`` (:func:`auvtrack.cli.run.check_output`).
COMPARE_FILES = ("compare.json", "compare.png")


def _fmt_times(values: Sequence[float]) -> str:
    return ", ".join("no" if math.isinf(v) else f"{v:.1f}" for v in values) or "-"


def comparison_table(rows: Sequence[ComparisonRow], title: str) -> Table:
    table = Table(title=escape(title))
    for col in (
        "controller",
        "status",
        "pos RMS/peak [mm]",
        "att RMS/peak [deg]",
        "after pickups: peak [mm]",
        "settle <1 mm [s]",
        "peak f [N]",
        "work [kJ]",
    ):
        table.add_column(escape(col), overflow="fold")
    for r in rows:
        table.add_row(
            escape(r.name),
            escape(r.status),
            f"{1e3 * r.rms_position_m:.3f} / {1e3 * r.peak_position_m:.3f}",
            f"{r.rms_attitude_deg:.4f} / {r.peak_attitude_deg:.4f}",
            ", ".join(f"{1e3 * p:.3f}" for p in r.peak_after_pickup_m) or "-",
            _fmt_times(r.settling_after_pickup_s),
            f"{r.peak_thrust_n:.4g}",
            f"{r.thrust_work_j / 1e3:.4g}",
        )
    return table


def comparison_base(
    vehicle_name: str,
    mission_name: str | None,
    *,
    actuators: str,
    dt: float | None,
    seed: int,
    engine: Sequence[str] | None = None,
    duration: float | None = None,
) -> dict[str, Any]:
    """The base scenario of ``auvtrack compare`` (scenario data without a controller): the
    vehicle, its own mission unless one is named, ``actuators.mode``, the integrator and the
    seed. The integrator: with ``engine`` (the scenario overrides of ``auvtrack run
    --engine NAME``) that one, its step ``dt`` where given; otherwise RK4 at ``dt`` (default
    5 ms), or exponential RK4 at ``dt`` with full thrusters (RK4 would need 0.25 ms)."""
    from auvtrack.experiments.scenario import apply_overrides

    base: dict[str, Any] = {
        "vehicle": vehicle_name,
        "seed": seed,
        "actuators": {"mode": actuators},
    }
    if mission_name is not None:
        base["mission"] = mission_name
    if duration is not None:
        base["duration"] = duration
    if engine is None:
        kind = "exponential_rk4" if actuators == "full" else "rk4"
        base["integrator"] = {"kind": kind, "dt": DEFAULT_STEP if dt is None else dt}
        return base
    base = apply_overrides(base, list(engine))
    if dt is not None:
        if base["integrator"].get("kind") == "reference":
            raise ConfigError(
                "the reference engine (solve_ivp) chooses its own steps: leave --dt out",
                key="--dt",
                value=dt,
            )
        base["integrator"]["dt"] = dt
    return base


#: ``auvtrack compare``'s step without ``--engine`` [s] (RK4's verified closed-loop step).
DEFAULT_STEP = 0.005


def run_comparison(
    base: dict[str, Any],
    output: Path,
    *,
    contenders: Sequence[str] | None,
    progress: Callable[[str], None] | None = None,
    scenarios: Sequence[str] = (),
    kept: str = "",
) -> tuple[Table, list[Path], dict[str, Any]]:
    """Run the comparison on the ``base`` scenario (:func:`comparison_base`) and write
    compare.json and compare.png into ``output``; ``scenarios``: scenario files whose
    controller tables join the contenders (each under its scenario's name, run on the
    base: its vehicle, mission, actuators and integrator, not the file's).

    Both files are written whole under temporary names, then renamed: a disk that fills
    up leaves an earlier comparison there as it was (and no partial file).

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C while the contenders run, saying which was running (``k of n``) and that
        nothing was written, then ``kept`` (what of an earlier comparison stays).
    """
    from auvtrack.dynamics.vehicle import load_vehicle_spec
    from auvtrack.experiments.scenario import load_scenario, read_scenario_file
    from auvtrack.guidance.mission import load_mission
    from auvtrack.plots.compare import save_comparison_figure

    extra: dict[str, tuple[str, dict[str, Any]]] = {}
    for file in scenarios:
        spec, path = load_scenario(file)  # the file as a scenario of its own first
        table = read_scenario_file(Path(path)).get("controller", {})
        extra[spec.name] = (spec.description or spec.name, table)
    n_runs = (len(CONTENDERS) if contenders is None else len(contenders)) + len(extra)
    running: list[str] = []

    def started(name: str) -> None:
        running.append(name)
        if progress is not None:
            progress(name)

    try:
        rows, results = compare(base, contenders=contenders, progress=started, extra=extra)
    except KeyboardInterrupt:
        # experiments.compare.compare reports which contender starts, not the engine's
        # progress: the contender is what is known of how far it got
        now = f"while running {running[-1]} ({len(running)} of {n_runs} contenders)"
        raise KeyboardInterrupt(
            f"interrupted {now if running else 'before the first contender'}; nothing "
            f"written{kept}"
        ) from None
    output.mkdir(parents=True, exist_ok=True)
    first = next(iter(results.values()))
    record = first.scenario
    mission = load_mission(record["mission"])
    vehicle_name = load_vehicle_spec(record["vehicle"])[0].name
    info = {
        "vehicle": vehicle_name,
        "mission": mission.name,
        "actuators": record["actuators"]["mode"],
        "seed": record["seed"],
        "integrator": first.solver.get("description"),
        "verified_accuracy": first.solver.get("verified_accuracy"),
        "base": base,
        "controllers": {name: r.scenario["controller"] for name, r in results.items()},
        "rows": rows_as_records(rows),
    }
    table_path, fig_path = output / "compare.json", output / "compare.png"
    tmp_table, tmp_fig = output / ".compare.json.partial", output / ".compare.partial.png"
    events = [(float(e.time), e.kind) for e in mission.events]
    try:
        tmp_table.write_text(json.dumps(info, indent=2, default=str))
        save_comparison_figure(results, tmp_fig, events)
        os.replace(tmp_fig, fig_path)
        os.replace(tmp_table, table_path)
    finally:
        tmp_table.unlink(missing_ok=True)
        tmp_fig.unlink(missing_ok=True)
    step = record["integrator"]["dt"]
    engine = record["integrator"]["kind"]
    if engine != "reference":
        engine += f" {step:g} s"
    title = (
        f"{vehicle_name} on mission {mission.name} ({info['actuators']} actuators, "
        f"{engine})"
    )
    return comparison_table(rows, title), [table_path, fig_path], info
