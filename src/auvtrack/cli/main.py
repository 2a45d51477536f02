"""``auvtrack``: list vehicles, missions and scenarios, run scenarios, simulations and
campaigns, plot and report saved runs.

The command only loads configuration, calls the library and writes results with a
manifest; exit codes signal failure (:class:`~auvtrack.errors.ExitCode`: 1 the run failed
or diverged, 2 bad input, 70 an internal error, 130 interrupted). No traceback reaches a
user but that of a bug: every command runs inside :class:`_Guarded`, which turns a
configuration or filesystem error into one line, Ctrl-C into one line, and anything else
into its traceback with a request to report it. Help texts go through :func:`_h`: the help
formatter reads rich markup, in which a unit such as ``[s]`` is a tag and would vanish.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from typer.core import TyperGroup

from auvtrack import __version__
from auvtrack.cli.export import export
from auvtrack.errors import ConfigError, ExitCode, os_problem

if TYPE_CHECKING:
    from auvtrack.cli.run import Preflight

console = Console()
err_console = Console(stderr=True)

#: The exit codes, as ``auvtrack -h`` lists them (README, "Exit codes").
EXIT_CODES_HELP = (
    "Exit codes: 0 done; 1 a run failed or diverged (its partial result kept), or a "
    "campaign has runs still to do; 2 bad input (a configuration error, a path that cannot "
    "be read or written, a run directory holding an earlier run, a run or campaign refused "
    "by its preflight: its files would not fit on the disk or it would take more than 1e9 "
    "steps; a disk that filled up while writing); 70 internal error (a bug: the traceback "
    "is shown, please report it); 130 interrupted (Ctrl-C)."
)


def _fail(exc: Exception, code: int = ExitCode.BAD_INPUT) -> None:
    # not wrapped at the console width: paths and keys in the message stay whole; a
    # message that lists several problems gives each its own line
    for line in str(exc).splitlines() or [""]:
        err_console.print(f"[bold red]error:[/] {escape(line)}", soft_wrap=True)
    raise typer.Exit(code)


def _os_error(exc: OSError) -> None:
    """A filesystem fault that no command foresaw, in one line naming the path."""
    path, what = os_problem(exc)
    _fail(ConfigError(what, file=path))


def _internal_error() -> None:
    """A bug: its traceback (it is needed to fix it) and a request to report it."""
    err_console.print(traceback.format_exc().rstrip(), markup=False, highlight=False)
    err_console.print(
        f"[bold red]internal error[/] in auvtrack {escape(__version__)}: this is a bug, not a "
        "problem with your input; please report it to the auvtrack maintainers with the "
        "command line and the traceback above",
        soft_wrap=True,
    )
    raise typer.Exit(ExitCode.INTERNAL_ERROR)


class _Guarded(TyperGroup):
    """The ``auvtrack`` group: no traceback reaches a user but that of a bug.

    A :class:`ConfigError` becomes its lines (exit 2), a filesystem error one line naming
    the path and what to do (exit 2), Ctrl-C one line saying what it stopped and what it
    left (exit 130: the message of a :class:`KeyboardInterrupt` raised with one, else
    ``interrupted``); any other exception is a bug: its traceback and a request to report
    it (exit 70). Exits, aborts and usage errors of typer pass through."""

    def invoke(self, ctx: Any) -> Any:  # typer's vendored click.Context
        try:
            return super().invoke(ctx)
        except (typer.Exit, typer.Abort, typer.TyperException):
            raise
        except KeyboardInterrupt as exc:
            err_console.print(
                f"[bold yellow]{escape(str(exc) or 'interrupted')}[/]", soft_wrap=True
            )
            raise typer.Exit(ExitCode.INTERRUPTED) from None
        except ConfigError as exc:
            _fail(exc)
        except OSError as exc:
            _os_error(exc)
        except Exception:
            _internal_error()
        return None  # pragma: no cover - every branch above raises


app = typer.Typer(
    name="auvtrack",
    help="Adaptive path tracking of underwater vehicles with time-varying dynamics.",
    epilog=EXIT_CODES_HELP,
    cls=_Guarded,
    no_args_is_help=True,
    add_completion=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _h(text: str) -> str:
    """A help text as written: units in square brackets (``[s]``, ``[m, rad]``) escaped
    from the rich markup the help formatter reads (it would take them for tags)."""
    return escape(text)


def _print_version(value: bool) -> None:
    if value:
        console.print(f"auvtrack {__version__}", markup=False, highlight=False)
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="print the version and exit"
        ),
    ] = False,
) -> None:
    """Adaptive path tracking of underwater vehicles with time-varying dynamics."""


@app.command()
def vehicles() -> None:
    """List the shipped vehicles with their mass, volume and thruster count."""
    from auvtrack.dynamics.vehicle import load_vehicle, shipped_vehicles

    table = Table(title="Shipped vehicles")
    for col in ("name", "mass [kg]", "volume [m^3]", "buoyancy - weight [N]", "thrusters"):
        table.add_column(escape(col))
    for name in shipped_vehicles():
        v = load_vehicle(name)
        s = v.structure(0.0)
        table.add_row(
            name,
            f"{s.mass:.2f}",
            f"{v.spec.hydrostatics.displaced_volume:.5g}",
            f"{s.buoyancy - s.weight:+.1f}",
            str(v.n_thrusters),
        )
    console.print(table)


@app.command()
def missions() -> None:
    """List the shipped missions with their duration, waypoints and events."""
    from auvtrack.cli.missions import list_missions

    console.print(list_missions())


@app.command()
def scenarios() -> None:
    """List the shipped scenarios (auvtrack run NAME) with their vehicle and mission, and the
    shipped campaigns (auvtrack campaign NAME) with their base scenario and run count."""
    from auvtrack.experiments.campaign import load_campaign, shipped_campaigns
    from auvtrack.experiments.scenario import load_scenario, shipped_scenarios

    try:
        table = Table(title="Shipped scenarios (auvtrack run NAME)")
        for col in ("name", "vehicle", "mission", "description"):
            table.add_column(col, style="bold" if col == "name" else None)
        for name, path in shipped_scenarios().items():
            spec, _ = load_scenario(path)
            mission = Path(spec.mission).stem if spec.mission.endswith(".toml") else spec.mission
            table.add_row(
                escape(name), escape(spec.vehicle), escape(mission), escape(spec.description)
            )
        camps = Table(title="Shipped campaigns (auvtrack campaign NAME)")
        for col in ("name", "scenario", "runs", "description"):
            camps.add_column(col, style="bold" if col == "name" else None)
        for name, path in shipped_campaigns().items():
            camp, _ = load_campaign(path)
            runs = str(camp.n_runs)
            if camp.n_grid > 1:  # samples x grid points
                runs += f" ({camp.samples} x {camp.n_grid})"
            camps.add_row(escape(name), escape(camp.scenario), runs, escape(camp.description))
    except ConfigError as exc:  # a shipped file that does not validate: a packaging error
        _fail(exc)
        return
    wide = console if console.is_terminal else Console(width=160)  # a pipe, a log: not cut
    wide.print(table)
    wide.print(camps)


@app.command("plot-mission")
def plot_mission(
    mission: Annotated[str, typer.Argument(help="shipped mission name or .toml path")] = (
        "sampling"
    ),
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG file to write")] = Path(
        "mission.png"
    ),
) -> None:
    """Write the 3-D view of a mission path with its waypoints and events (paper Fig. 2)."""
    from auvtrack.cli.missions import plot_mission_file

    try:
        path = plot_mission_file(mission, output)
    except ConfigError as exc:
        _fail(exc)
        return
    console.print(f"wrote {escape(str(path))}")


#: The output directory rule of ``simulate``, ``track`` and ``compare``, as ``run``'s.
_HOLDS_EARLIER = "one that holds an earlier result is refused without --overwrite"


def _vector(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"must be {n} comma-separated numbers", key=what, value=text) from None
    if len(vals) != n or not all(np.isfinite(vals)):
        raise ConfigError(f"must be {n} comma-separated finite numbers", key=what, value=text)
    return vals


def _positive(value: float, option: str, what: str) -> None:
    """Refuse an option's number that is not finite and > 0, naming the option (the
    library would name its own argument, after loading the vehicle)."""
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{what} must be a finite number > 0", key=option, value=value)


@app.command()
def simulate(
    vehicle: Annotated[str, typer.Argument(help="shipped vehicle name or .toml path")] = "rexrov",
    duration: Annotated[float, typer.Option(help=_h("simulated time [s]"))] = 60.0,
    thrust: Annotated[
        str, typer.Option(help=_h("constant thrust wrench X,Y,Z,K,M,N [N, N m], body frame"))
    ] = "0,0,0,0,0,0",
    eta0: Annotated[str, typer.Option(help=_h("initial pose x,y,z,phi,theta,psi [m, rad]"))] = (
        "0,0,0,0,0,0"
    ),
    sample: Annotated[
        list[str] | None,
        typer.Option(help=_h("sample pickup TIME,MASS,X,Y,Z [s, kg, m]; repeatable")),
    ] = None,
    dt: Annotated[float, typer.Option(help=_h("RK4 step [s]"))] = 0.01,
    seed: Annotated[int, typer.Option(help="seed of every random input")] = 0,
    output: Annotated[
        Path, typer.Option("-o", "--output", help=f"output directory; {_HOLDS_EARLIER}")
    ] = Path("runs/simulate"),
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite", help="replace the earlier result in the output directory"
        ),
    ] = False,
) -> None:
    """Open-loop simulation of a vehicle under a constant thrust wrench, with optional
    sample pickups; writes result.nc and manifest.json into the output directory."""
    from auvtrack.cli.run import check_output
    from auvtrack.dynamics.variations import SamplePickup
    from auvtrack.dynamics.vehicle import load_vehicle
    from auvtrack.sim.engine import InitialState
    from auvtrack.sim.engine import simulate as run_sim
    from auvtrack.sim.integrators import RK4

    try:
        _positive(duration, "--duration", "the simulated time")
        _positive(dt, "--dt", "the RK4 step")
        earlier = check_output(output, overwrite)
        v = load_vehicle(vehicle)
        events = []
        for s in sample or []:
            t, m, x, y, z = _vector(s, 5, "--sample")
            events.append(SamplePickup(time=t, mass=m, position=(x, y, z)))
        if events:
            v = v.with_variations(*events)
        init = InitialState(eta=_vector(eta0, 6, "--eta0"))
        tau = _vector(thrust, 6, "--thrust")
        reached = _Reached(output, earlier)
        with reached.interruptible():
            result = run_sim(
                v,
                duration=duration,
                initial_state=init,
                thrust=tau,
                integrator=RK4(dt=dt),
                seed=seed,
                progress=reached,
            )
    except ConfigError as exc:
        _fail(exc)
        return
    _write_run(result, output, "simulate", seed, earlier)
    eta = result["eta_n"][-1]
    console.print(
        f"[green]completed[/] {duration:g} s of {v.name} in {result.solver['wall_time_s']:.3f} s "
        f"({result.solver['description']})"
    )
    console.print(
        f"final pose x={eta[0]:.3f} y={eta[1]:.3f} z={eta[2]:.3f} m, "
        f"phi={np.degrees(eta[3]):.2f} theta={np.degrees(eta[4]):.2f} "
        f"psi={np.degrees(eta[5]):.2f} deg"
    )


class _Reached:
    """How far the simulation of ``simulate``, ``track`` or one contender of ``compare``
    got, as the engine's ``progress(t, t_end)`` reports it (every 10 simulated seconds):
    Ctrl-C says it (:meth:`interruptible`), as ``auvtrack run`` does.

    Parameters
    ----------
    output : Path
        The output directory (named when it holds an earlier result, which is kept).
    earlier : list of str
        The files of the earlier result there (:func:`auvtrack.cli.run.check_output`).
    """

    def __init__(self, output: Path, earlier: list[str]) -> None:
        self.t, self.t_end = 0.0, math.nan
        self.kept = f" (the earlier result in {output} is kept)" if earlier else ""

    def __call__(self, t: float, t_end: float) -> None:
        self.t, self.t_end = float(t), float(t_end)

    def where(self) -> str:
        """``at t = 30.0 s of 60 s`` (``at t = 0.0 s``: before the first report)."""
        end = "" if math.isnan(self.t_end) else f" of {self.t_end:g} s"
        return f"at t = {self.t:.1f} s{end}"

    @contextmanager
    def interruptible(self, what: str = "") -> Iterator[None]:
        """Ctrl-C inside becomes ``interrupted [what ]at t = ... s of ... s; nothing
        written`` (a :class:`KeyboardInterrupt` with that message, which the group prints
        as its one line, exit 130)."""
        try:
            yield
        except KeyboardInterrupt:
            raise KeyboardInterrupt(
                f"interrupted {what}{self.where()}; nothing written{self.kept}"
            ) from None


def _write_run(
    result: Any, output: Path, command: str, seed: int, earlier: list[str] | None = None
) -> Path:
    """Write result and manifest; a failed run keeps a result named after its status and
    exits 1 (:attr:`ExitCode.RUN_FAILED`), so no file that looks finished is left. A write
    that fails (a full disk) is one line naming the file: nothing of it is left, and an
    earlier result there is kept (:func:`auvtrack.cli.run.write_run`)."""
    from auvtrack.cli.run import write_run

    try:
        path = write_run(result, output, command)
    except OSError as exc:
        where, what = os_problem(exc)
        kept = f" (the earlier result in {output} is kept)" if earlier else ""
        _fail(ConfigError(f"{what}; the result is not written{kept}", file=where))
        raise  # pragma: no cover - _fail raises
    if not result.ok:
        err_console.print(f"[bold red]{result.status}:[/] {escape(result.message)}", soft_wrap=True)
        err_console.print(f"partial result kept as {escape(str(path))}", soft_wrap=True)
        raise typer.Exit(ExitCode.RUN_FAILED)
    console.print(f"wrote {escape(str(path))} and {escape(str(output / 'manifest.json'))}")
    return path


@app.command()
def track(
    vehicle: Annotated[str, typer.Argument(help="shipped vehicle name or .toml path")] = "rexrov",
    mission: Annotated[
        str | None,
        typer.Option(help="shipped mission name or .toml path (default: the vehicle's own)"),
    ] = None,
    dt: Annotated[float, typer.Option(help=_h("RK4 step [s]"))] = 0.005,
    seed: Annotated[int, typer.Option(help="seed of every random input")] = 0,
    output: Annotated[
        Path, typer.Option("-o", "--output", help=f"output directory; {_HOLDS_EARLIER}")
    ] = Path("runs/track"),
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite", help="replace the earlier result in the output directory"
        ),
    ] = False,
) -> None:
    """Quick closed-loop check: the paper's speed-gradient law with the vehicle's gains (for
    the RexROV the paper's Section 7 gains), all controller matrices zero at the start,
    ideal actuators; prints the tracking errors around each event. `auvtrack run` is the
    full case study from a scenario file."""
    from auvtrack.cli.run import check_output
    from auvtrack.control.speed_gradient import SpeedGradient
    from auvtrack.dynamics.vehicle import load_vehicle
    from auvtrack.experiments.scenario import vehicle_gains, vehicle_mission
    from auvtrack.sim.engine import simulate as run_sim
    from auvtrack.sim.integrators import RK4

    try:
        _positive(dt, "--dt", "the RK4 step")
        earlier = check_output(output, overwrite)
        v = load_vehicle(vehicle)
        m = vehicle_mission(v, mission)
        gains = vehicle_gains(v)
        reached = _Reached(output, earlier)
        with reached.interruptible():
            result = run_sim(
                v, m, SpeedGradient(gains), integrator=RK4(dt=dt), seed=seed, progress=reached
            )
    except ConfigError as exc:
        _fail(exc)
        return
    _write_run(result, output, "track", seed, earlier)
    e = result["eta_err"]
    t = result.time
    source = v.spec.defaults.gains or "similar"
    table = Table(title=f"{v.name} on mission {m.name}: speed-gradient law, gains '{source}'")
    for col in ("window", "max |position error| [m]", "max |attitude error| [deg]"):
        table.add_column(escape(col))
    windows = [("whole mission", t[0], t[-1])]
    for ev in m.events:
        windows.append((f"{ev.kind} at {ev.time:g} s (+30 s)", ev.time, ev.time + 30.0))
    for label, a, b in windows:
        sel = (t >= a) & (t <= b)
        if not np.any(sel):
            continue
        pos = float(np.linalg.norm(e[sel, :3], axis=1).max())
        ang = float(np.degrees(np.abs(e[sel, 3:]).max()))
        table.add_row(escape(label), f"{pos:.4f}", f"{ang:.4f}")
    console.print(table)
    console.print(
        f"simulated {t[-1] - t[0]:.1f} s in {result.solver['wall_time_s']:.2f} s; "
        f"{escape(result.solver['description'])}"
    )


#: ``auvtrack run --engine NAME``: what it means, and the scenario keys it sets.
ENGINES: dict[str, tuple[str, list[str]]] = {
    "fast": ("exponential RK4, the default", ['integrator.kind="exponential_rk4"']),
    "multirate": (
        "multirate RK4, 5 ms, chains at 0.25 ms",
        ['integrator.kind="multirate_rk4"', "integrator.dt=0.005", "integrator.substeps=20"],
    ),
    "reference": (
        "solve_ivp Radau, rtol = atol = 1e-8, structural Jacobian (slow)",
        [
            'integrator.kind="reference"',
            'integrator.method="Radau"',
            "integrator.rtol=1e-8",
            "integrator.atol=1e-8",
        ],
    ),
}


@app.command()
def run(
    scenario: Annotated[
        str, typer.Argument(help="shipped scenario name or .toml path (auvtrack scenarios)")
    ] = "paper-case-study",
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="run directory (default runs/NAME-TIME); one that holds an earlier run is "
            "refused without --overwrite",
        ),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="override a scenario key: key.path=value (TOML value)"),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help=_h("simulated time [s]: the same as --set duration=S")),
    ] = None,
    no_report: Annotated[bool, typer.Option("--no-report", help="skip figures and report")] = (
        False
    ),
    engine: Annotated[
        str | None,
        typer.Option(
            help="integrator instead of the scenario's: "
            + "; ".join(f"{k}: {v[0]}" for k, v in ENGINES.items())
        ),
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="replace the earlier run in the run directory (its result, manifest, figures "
            "and report go once the new result is written)",
        ),
    ] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="check everything, print the resolved scenario and the preflight estimate "
            "(steps, log points, result size, free disk space), and write nothing",
        ),
    ] = False,
) -> None:
    """Run a scenario (by default the paper's case study): simulate with a progress bar and
    write the result, a manifest, the figures and the report into the run directory. Before
    it starts, a preflight estimates the steps, the result's size and the free disk space,
    and refuses a run whose result cannot fit on the disk or whose step count is absurd
    (more than 1e9 steps). Exit code 1 when the run failed or diverged (its partial result
    is kept as result-<status>.nc), 2 on bad input, a run directory that holds an earlier
    run (without --overwrite) or a refused preflight, 130 when interrupted (nothing
    written)."""
    from auvtrack.cli.run import execute, preflight

    overrides = list(set_ or [])
    if engine is not None:
        if engine not in ENGINES:
            _fail(ConfigError(f"allowed: {', '.join(ENGINES)}", key="--engine", value=engine))
            return
        overrides = [*ENGINES[engine][1], *overrides]  # an explicit --set still wins
    if duration is not None:
        if any(o.partition("=")[0].strip() == "duration" for o in overrides):
            _fail(
                ConfigError(
                    "give the duration once: --duration S or --set duration=S, not both",
                    key="--duration",
                    value=duration,
                )
            )
            return
        overrides.append(f"duration={duration!r}")
    try:
        if dry_run:
            with console.status("checking the scenario and measuring a probe run"):
                plan = preflight(
                    scenario, overrides, output, overwrite=overwrite, figures=not no_report
                )
        else:
            result, _, files = execute(
                scenario,
                overrides,
                output,
                report=not no_report,
                console=console,
                overwrite=overwrite,
            )
    except ConfigError as exc:
        _fail(exc)
        return
    if dry_run:
        _print_preflight(plan)
        return
    for path in files:
        console.print(f"wrote {escape(str(path))}")
    if not result.ok:
        err_console.print(f"[bold red]{result.status}:[/] {escape(result.message)}", soft_wrap=True)
        raise typer.Exit(ExitCode.RUN_FAILED)
    solver = result.solver
    console.print(
        f"[green]completed[/] {result.time[-1] - result.time[0]:.1f} s simulated in "
        f"{solver['wall_time_s']:.2f} s; {escape(solver['description'])}"
    )


def _print_preflight(plan: Preflight) -> None:
    """``auvtrack run --dry-run``: the scenario as the manifest would record it (JSON), then
    the run directory and the estimate."""
    import json

    from auvtrack.cli.run import size_text

    def plain(text: str) -> None:
        console.print(text, markup=False, highlight=False, soft_wrap=True)

    plain(f"scenario {plan.spec.name} from {plan.file}, as resolved:")
    plain(json.dumps(plan.scenario, indent=2, default=str))
    where = (
        f"replaces the earlier run there ({', '.join(plan.earlier)}): --overwrite"
        if plan.earlier
        else "new"
    )
    steps = (
        "adaptive steps (not known before the run)"
        if plan.steps is None
        else f"{plan.steps} steps of {plan.dt:g} s"
    )
    if plan.substeps and plan.steps is not None:
        steps += f", chains sub-cycled {plan.substeps} times each ({plan.steps * plan.substeps} "
        steps += "chain sub-steps)"
    lines = [
        f"run directory: {plan.directory} ({where})",
        f"integrator: {plan.integrator}",
        f"simulated time: {plan.duration:g} s, {steps}",
        f"log: every {plan.log_interval:g} s, {plan.log_points} instants",
        f"result: about {size_text(plan.result_bytes)} ({plan.result_bytes} bytes; "
        f"{plan.channels} channels, {plan.bytes_per_point} bytes per logged instant); "
        f"{plan.method}",
        f"disk: {size_text(plan.free_bytes)} free on {plan.disk}; the result file needs about "
        f"{size_text(plan.needed_bytes)} (refused when it would not fit)",
        "dry run: nothing written",
    ]
    for line in lines:
        plain(line)


@app.command("compile")
def compile_cmd(
    jobs: Annotated[int, typer.Option(help="processes at once (1: one process, in turn)")] = 2,
) -> None:
    """Compile the simulation kernels into numba's on-disk cache (two to three minutes), so
    that the first run starts at once: after installing or upgrading, when building a
    container image, or on each machine of a cluster that does not share the cache. What
    is cached already is loaded, not compiled again."""
    import numba

    from auvtrack.experiments.warmup import compile_kernels

    t0 = time.perf_counter()
    try:
        with console.status("compiling the simulation kernels"):
            times = compile_kernels(jobs)
    except ConfigError as exc:
        _fail(exc)
        return
    for name, sec in times.items():
        console.print(f"{name}: {sec:.1f} s")
    where = numba.config.CACHE_DIR or "__pycache__ beside the package sources"
    console.print(
        f"[green]compiled[/] in {time.perf_counter() - t0:.1f} s; cache: {escape(str(where))}",
        soft_wrap=True,
    )


@app.command("compare")
def compare_cmd(
    vehicle: Annotated[str, typer.Argument(help="shipped vehicle name or .toml path")] = "rexrov",
    mission: Annotated[
        str | None,
        typer.Option(help="shipped mission name or .toml path (default: the vehicle's own)"),
    ] = None,
    controllers: Annotated[
        str | None, typer.Option(help="comma-separated subset of the contenders (default all)")
    ] = None,
    actuators: Annotated[
        str,
        typer.Option(
            help="ideal | allocated (scaling saturation) | static | full (the vehicle's "
            "thruster model with the paper's observer; exponential RK4)"
        ),
    ] = "allocated",
    controller: Annotated[
        list[str] | None,
        typer.Option(
            "--controller",
            help="a scenario file whose controller joins the contenders (e.g. a plain-Python "
            "one); repeatable",
        ),
    ] = None,
    dt: Annotated[
        float | None,
        typer.Option(
            help=_h(
                "RK4 step [s] (default 0.005 s; exponential RK4's with --actuators full); "
                "with --engine, that engine's step (default its own)"
            )
        ),
    ] = None,
    engine: Annotated[
        str | None,
        typer.Option(
            help="integrator, as for auvtrack run: "
            + "; ".join(f"{k}: {v[0]}" for k, v in ENGINES.items())
        ),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help=_h("simulated time [s] (default: the mission's)")),
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of every random input")] = 0,
    output: Annotated[
        Path, typer.Option("-o", "--output", help=f"output directory; {_HOLDS_EARLIER}")
    ] = Path("runs/compare"),
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite", help="replace the earlier result in the output directory"
        ),
    ] = False,
) -> None:
    """Run the paper's adaptive law and the baselines (same law without adaptation,
    computed torque with an exact and a 30 % low model, PID at the same bandwidth), and the
    controllers of the scenario files given with --controller, on one mission: each a
    scenario with that controller table on this vehicle, mission, actuators and engine, run
    as auvtrack run runs it. Print RMS and peak errors, settling after each sample pickup,
    peak thrust and thrust work; write compare.json and compare.png."""
    from auvtrack.cli.compare import COMPARE_FILES, comparison_base, run_comparison
    from auvtrack.cli.run import check_output
    from auvtrack.experiments.compare import CONTENDERS

    if actuators not in ("ideal", "allocated", "static", "full"):
        _fail(
            ConfigError(
                "allowed: ideal, allocated, static, full", key="--actuators", value=actuators
            )
        )
    if engine is not None and engine not in ENGINES:
        _fail(ConfigError(f"allowed: {', '.join(ENGINES)}", key="--engine", value=engine))
    names = None if controllers is None else [c.strip() for c in controllers.split(",")]
    names = None if names is None else [c for c in names if c]
    try:
        if names is not None:
            unknown = [c for c in names if c not in CONTENDERS]
            if unknown or not names:
                what = "unknown contender(s)" if unknown else "names no contender"
                raise ConfigError(
                    f"{what}; allowed, comma-separated: {', '.join(CONTENDERS)}",
                    key="--controllers",
                    value=controllers,
                )
        if dt is not None:
            _positive(dt, "--dt", "the step")
        if duration is not None:
            _positive(duration, "--duration", "the simulated time")
        earlier = check_output(output, overwrite, files=COMPARE_FILES)
        kept = f" (the earlier comparison in {output} is kept)" if earlier else ""
        base = comparison_base(
            vehicle,
            mission,
            actuators=actuators,
            dt=dt,
            seed=seed,
            engine=None if engine is None else ENGINES[engine][1],
            duration=duration,
        )
        with console.status("running") as status:
            table, paths, _ = run_comparison(
                base,
                output,
                contenders=names,
                progress=lambda n: status.update(f"running {n}"),
                scenarios=controller or [],
                kept=kept,
            )
    except ConfigError as exc:
        _fail(exc)
        return
    wide = console if console.is_terminal else Console(width=160)
    wide.print(table)
    console.print("settle: time after each pickup until the position error stays below 1 mm")
    console.print("wrote " + ", ".join(escape(str(p)) for p in paths))


@app.command()
def plot(
    run_dir: Annotated[Path, typer.Argument(help="run directory (manifest.json, result*.nc)")],
    formats: Annotated[
        list[str] | None, typer.Option("--format", help="png or svg; repeatable (default both)")
    ] = None,
) -> None:
    """Regenerate the figures of a saved run into DIR/figures/, without simulating."""
    from auvtrack.cli.reporting import plot_run, require_result
    from auvtrack.plots.run import FORMATS

    skipped: list[str] = []
    # before the run is read and its figures drawn (seconds), and named as the option
    for fmt in formats or []:
        if fmt.lower().lstrip(".") not in FORMATS:
            _fail(ConfigError(f"allowed: {', '.join(FORMATS)}", key="--format", value=fmt))
    try:
        require_result(run_dir, "plot")
        paths = plot_run(run_dir, formats or ["png", "svg"], skipped=skipped)
    except ConfigError as exc:
        _fail(exc)
        return
    for path in paths:
        console.print(f"wrote {escape(str(path))}")
    for line in skipped:
        console.print(f"[yellow]skipped[/] {escape(line)}")


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="run directory (manifest.json, result*.nc)")],
) -> None:
    """Rebuild DIR/report.html (one self-contained file) from the saved result, without
    simulating."""
    from auvtrack.cli.reporting import report_run, require_result

    try:
        require_result(run_dir, "report")
        path = report_run(run_dir)
    except ConfigError as exc:
        _fail(exc)
        return
    console.print(f"wrote {escape(str(path))}")


@app.command()
def campaign(
    file: Annotated[str, typer.Argument(help="shipped campaign name or .toml path")],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="results directory (default campaigns/NAME)"),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            min=0, help="worker processes of the local Dask cluster (default: CPU count; 0: serial)"
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="address of a running Dask scheduler (tcp://host:8786) to submit to"),
    ] = None,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="check everything, print the preflight estimate (runs, simulated seconds, "
            "steps, the size of results.parquet and series.zarr, free disk space), and run "
            "and write nothing",
        ),
    ] = False,
) -> None:
    """Run a campaign (Monte Carlo samples and grids of a scenario) on a local Dask cluster or
    on a given scheduler, resuming what the results directory already holds; writes
    results.parquet, manifest.json and (if asked) series.zarr. Before any run starts, a
    preflight estimates the runs, their simulated seconds and steps and the size of what
    the campaign writes, and refuses a campaign whose files cannot fit on the disk or one
    of whose runs would take more than 1e9 steps. Exit code 1 when runs are still missing
    (re-run to resume), 2 on bad input or a refused preflight; runs that diverge are
    results."""
    from auvtrack.cli.campaign import campaign_command

    try:
        code = campaign_command(
            file, output, workers=workers, scheduler=scheduler, console=console, dry_run=dry_run
        )
    except ConfigError as exc:
        _fail(exc)
        return
    if code:
        raise typer.Exit(code)


@app.command("campaign-report")
def campaign_report(
    directory: Annotated[Path, typer.Argument(help="campaign results directory")],
) -> None:
    """Write DIR/report.html (one self-contained file) from a campaign's results: error
    distributions per controller, errors against each sampled parameter, failure map."""
    from auvtrack.cli.campaign import campaign_report_command

    try:
        code = campaign_report_command(directory, console)
    except ConfigError as exc:
        _fail(exc)
        return
    if code:
        raise typer.Exit(code)


app.command()(export)


def main() -> None:  # pragma: no cover - entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
