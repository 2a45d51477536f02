"""Bodies of ``auvtrack campaign`` and ``auvtrack campaign-report`` (issue 8).

Plain functions over the library (:mod:`auvtrack.experiments.campaign`): load and run a
campaign with a progress bar (runs done, failures, throughput in simulated seconds per wall
second), print a summary and return the exit code; or write the HTML report of a results
directory. ``main.py`` registers them as typer commands.

Exit codes (:class:`~auvtrack.errors.ExitCode`): 0 every run is recorded (runs that diverged
or failed are results, not errors); 1 some runs are missing (a batch was lost: a worker died
repeatedly or the cluster went away): re-run the same command to resume; 2 bad input (raised
as :class:`~auvtrack.errors.ConfigError` for the caller to print); 130 interrupted (Ctrl-C:
one line with the runs recorded, raised as a :class:`KeyboardInterrupt` carrying it; the
cluster's own complaints silenced, its workers ignoring SIGINT: :mod:`._dask_worker`).

Before any run starts, a preflight (:func:`campaign_preflight`) estimates the runs to do,
their simulated seconds and integrator steps, and the size of what the campaign writes
(``results.parquet`` and its parts, and ``series.zarr`` and its parts when asked), and
refuses, with the numbers, a campaign whose files cannot fit on the disk or one of whose
runs would take an absurd number of steps; it uses the helpers of ``auvtrack run``'s
preflight (:func:`auvtrack.cli.run.check_steps`, :func:`~auvtrack.cli.run.check_fits`).
``--dry-run`` prints the estimate and writes nothing.
"""

from __future__ import annotations

import logging
import math
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from auvtrack.errors import ExitCode
from auvtrack.experiments.campaign import (
    CampaignOutcome,
    CampaignPlan,
    CampaignProgress,
    load_campaign,
    plan_campaign,
    run_campaign,
)

#: Loggers of the Dask cluster, silenced once Ctrl-C is pressed: as it stops, the cluster
#: logs the work it was doing as errors with tracebacks (nannies, cancelled tasks).
DASK_LOGGERS = ("distributed", "asyncio", "tornado")


def _silence_dask() -> None:
    for name in DASK_LOGGERS:
        logger = logging.getLogger(name)
        logger.setLevel(logging.CRITICAL + 1)
        logger.propagate = False


@contextmanager
def _quiet_interrupt() -> Iterator[None]:
    """While a campaign runs: Ctrl-C silences the cluster's loggers before it raises
    :class:`KeyboardInterrupt` (so the cluster stops without printing tracebacks), and
    the workers of a local cluster started meanwhile ignore SIGINT (:mod:`._dask_worker`).

    A Ctrl-C that lands in a finaliser (``__del__``: Python prints "Exception ignored"
    with a traceback and goes on) is not printed; it is raised again once the campaign
    returns, so the user's Ctrl-C still stops the command."""
    import dask

    swallowed = [False]
    previous_hook = sys.unraisablehook

    def unraisable(info: Any) -> None:
        if isinstance(info.exc_value, KeyboardInterrupt):
            swallowed[0] = True
            return
        previous_hook(info)

    def handler(signum: int, frame: FrameType | None) -> None:
        _silence_dask()
        sys.unraisablehook = unraisable
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, handler) if main else None
    try:
        with dask.config.set({"distributed.worker.preload": ["auvtrack.cli._dask_worker"]}):
            yield
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = previous_hook
    if swallowed[0]:
        raise KeyboardInterrupt


#: What a campaign writes besides its tables and series: manifest.json and campaign.json
#: (the campaign and its base scenario, a session's timings; 10-40 kB measured) [bytes].
CAMPAIGN_JSON_BYTES = 100_000
#: A run's ``message`` in the results table: empty when it completed, a line when it did
#: not; counted at this length for every run [bytes].
MESSAGE_BYTES = 200
#: Bytes of a parquet file (a part file of a batch's rows, results.parquet) beyond its
#: rows: the schema and the footer (6.2 kB measured on a batch of one row).
PART_FILE_BYTES = 8_000
#: Bytes of each array of a series part file beyond its values: zip and npy headers (254
#: bytes measured).
NPZ_ARRAY_BYTES = 300
#: Bytes of each variable and coordinate of series.zarr beyond its values: its .zarray and
#: .zattrs, and its share of .zmetadata (0.5 to 1 kB measured).
ZARR_VARIABLE_BYTES = 2_000


@dataclass(frozen=True)
class CampaignEstimate:
    """What a campaign would run and write, found before any run starts.

    Attributes
    ----------
    plan : CampaignPlan
    directory : Path
        The results directory.
    n_runs, n_todo : int
        Runs of the campaign; of those, not yet in the directory (resumed).
    simulated_s : float
        Simulated time of the runs to do [s].
    steps : int
        Integrator steps of the fixed-step runs to do (chain sub-steps of multirate RK4
        included); ``n_adaptive`` runs take adaptive steps, not known before.
    n_adaptive : int
    longest : tuple of (int, int)
        (run index, steps) of the run with the most steps (-1, 0 when all are adaptive).
    table_bytes : int
        ``results.parquet`` and the part files of the runs to do [bytes]: the rows'
        uncompressed size (Arrow's), a :data:`MESSAGE_BYTES` message per row, and
        :data:`PART_FILE_BYTES` per file (a part a run, at most).
    series_bytes : int
        ``series.zarr`` and its part files (0 without ``[series]``): every ``every``-th
        logged instant of the channels, float64, uncompressed (the store padded to the
        longest run), each channel's width from a short probe run, with
        :data:`NPZ_ARRAY_BYTES` per array of a part and :data:`ZARR_VARIABLE_BYTES` per
        variable of the store [bytes]. Sizes of files, not of the blocks they take.
    need_bytes : int
        All of it, with :data:`CAMPAIGN_JSON_BYTES` [bytes].
    disk : Path
        Where the free space was measured.
    free_bytes : int
    """

    plan: CampaignPlan
    directory: Path
    n_runs: int
    n_todo: int
    simulated_s: float
    steps: int
    n_adaptive: int
    longest: tuple[int, int]
    table_bytes: int
    series_bytes: int
    need_bytes: int
    disk: Path
    free_bytes: int

    def summary(self) -> str:
        """The estimate in one line (shown above the progress bar)."""
        from auvtrack.cli.run import size_text

        todo = f"{self.n_runs} runs" + (
            f" ({self.n_todo} to do)" if self.n_todo != self.n_runs else ""
        )
        steps = f"{self.steps:,} steps"
        if self.n_adaptive:
            steps += f" (and {self.n_adaptive} runs of adaptive steps)"
        series = f", series.zarr about {size_text(self.series_bytes)}" if self.series_bytes else ""
        return (
            f"{todo}, {self.simulated_s:,.0f} simulated s, {steps}; results.parquet about "
            f"{size_text(self.table_bytes)}{series}; {size_text(self.free_bytes)} free on "
            f"{self.disk}"
        )


def _table_bytes(plan: CampaignPlan, n_todo: int) -> int:
    """The results table of every run and the part files of the runs to do [bytes], from
    the rows a run of this campaign adds (:func:`auvtrack.experiments.campaign._full_row`,
    metrics NaN), sized by Arrow."""
    import pyarrow as pa

    from auvtrack.experiments import campaign as lib

    keep = tuple(plan.spec.metrics.keep)
    done: dict[str, Any] = {
        "status": "completed",
        "message": "",
        "t_end_s": math.nan,
        "sim_s": math.nan,
        "wall_s": math.nan,
        "worker": lib._worker_name(),
        **{k: math.nan for k in keep},
    }
    rows = [lib._full_row(run, done, keep) for run in plan.runs]
    per_row = (pa.Table.from_pylist(rows).nbytes if rows else 0) / max(1, len(rows))
    per_row += MESSAGE_BYTES
    return int(per_row * (plan.spec.n_runs + n_todo) + PART_FILE_BYTES * (n_todo + 1))


def _series_widths(plan: CampaignPlan, todo: list[Any], channels: tuple[str, ...]) -> int:
    """Values per logged instant of the series channels, the widest over short probe runs
    of each controller / actuator / integrator combination of the runs to do (the
    campaign's own warm-up runs, :func:`auvtrack.experiments.campaign._warm_runs`);
    channels the runs do not log are left out (the campaign refuses them itself)."""
    from auvtrack.experiments import campaign as lib
    from auvtrack.experiments.scenario import ScenarioSpec, apply_overrides, run_scenario
    from auvtrack.io.config import validate

    widest = 0
    for overrides in lib._warm_runs(plan, todo):
        sc = validate(
            ScenarioSpec, apply_overrides(plan.base_data, list(overrides)), file=plan.base_file
        )
        probe = run_scenario(sc)
        width = sum(
            math.prod(probe.channels[c].data.shape[1:]) for c in channels if c in probe.channels
        )
        widest = max(widest, int(width))
    return widest


def campaign_preflight(file: str, output: Path | None) -> CampaignEstimate:
    """Load and plan a campaign (every run's scenario validated), check its results
    directory (:func:`auvtrack.cli.run.check_writable`) and estimate what it would run and
    write; nothing is written.

    Per run to do (those not yet in the directory): its duration (``duration``, else its
    mission's), integrator steps (:func:`auvtrack.cli.run.check_steps`: more than
    :data:`auvtrack.cli.run.MAX_STEPS` is refused, naming the run and the campaign entry
    that set its step) and logged instants. Sizes: :attr:`CampaignEstimate.table_bytes`,
    :attr:`CampaignEstimate.series_bytes`; refused when their sum does not fit on the disk
    (:func:`auvtrack.cli.run.check_fits`).

    Raises
    ------
    ConfigError
        What the campaign would refuse with, before any run starts.
    """
    from auvtrack.cli.run import _log_points, check_fits, check_steps, check_writable, size_text
    from auvtrack.experiments import campaign as lib
    from auvtrack.experiments.scenario import ScenarioSpec, apply_overrides
    from auvtrack.guidance.mission import load_mission
    from auvtrack.io.config import validate

    spec, path = load_campaign(file)
    out = output if output is not None else Path("campaigns") / spec.name
    check_writable(out)
    plan = plan_campaign(spec, path)
    parts = out / lib.PARTS
    finished = lib._finished(parts) if parts.is_dir() else set()
    todo = [r for r in plan.runs if r.index not in finished]
    ends: dict[str, float] = {}
    simulated = 0.0
    steps = adaptive = 0
    longest = (-1, 0)
    instants: list[int] = []  # logged instants of each run to do
    for run in todo:
        sc = validate(
            ScenarioSpec, apply_overrides(plan.base_data, list(run.overrides)), file=plan.base_file
        )
        if sc.duration is not None:
            duration = float(sc.duration)
        else:
            if sc.mission not in ends:
                ends[sc.mission] = float(load_mission(sc.mission).reference.t_end)
            duration = ends[sc.mission]
        where = f"run {run.index} (step set by {lib._source(spec, 'integrator.dt')}): "
        dt, n, sub = check_steps(sc.integrator, duration, file=plan.file, where=where)
        simulated += duration
        if n is None:
            adaptive += 1
        else:
            n_all = n * (sub or 1)
            steps += n_all
            if n_all > longest[1]:
                longest = (run.index, n_all)
        instants.append(_log_points(duration, float(sc.integrator.log_interval), dt))
    table = _table_bytes(plan, len(todo))
    series = 0
    if spec.series is not None and todo:
        width = _series_widths(plan, todo, tuple(spec.series.channels))
        every = spec.series.every
        kept = [-(-k // every) for k in instants]  # time[::every]
        per = 8 * (1 + width)  # float64: the instant and the channels' values
        n_arrays = 1 + len(spec.series.channels)
        # the parts of the runs to do, and the store of every run padded to the longest
        # (its variables, the run coordinate and one of labels per channel at most)
        series = per * sum(kept) + NPZ_ARRAY_BYTES * n_arrays * len(todo)
        series += per * max(kept) * spec.n_runs + ZARR_VARIABLE_BYTES * 2 * n_arrays
    need = table + series + CAMPAIGN_JSON_BYTES
    what = (
        f"the campaign's files would not fit on the disk: they need about {size_text(need)} "
        f"(results.parquet and its parts {size_text(table)} for {spec.n_runs} runs, "
        f"{len(todo)} to do"
        + (f"; series.zarr and its parts {size_text(series)}" if series else "")
        + ")"
    )
    advice = "free space, or give a results directory on another disk (-o)"
    if series:
        advice += ", or keep fewer series (series.every, series.channels)"
    disk, free = check_fits(need, out, what=what, advice=advice)
    return CampaignEstimate(
        plan=plan,
        directory=out,
        n_runs=spec.n_runs,
        n_todo=len(todo),
        simulated_s=simulated,
        steps=steps,
        n_adaptive=adaptive,
        longest=longest,
        table_bytes=table,
        series_bytes=series,
        need_bytes=need,
        disk=disk,
        free_bytes=free,
    )


def print_estimate(estimate: CampaignEstimate, console: Console) -> None:
    """``auvtrack campaign --dry-run``: the campaign, its results directory and the
    estimate, one item a line."""
    from auvtrack.cli.run import size_text

    e = estimate
    plan = e.plan
    lines = [
        f"campaign {plan.spec.name} from {plan.file}, base scenario {plan.base_file}",
        f"results directory: {e.directory}",
        f"runs: {e.n_runs}"
        + (
            f", {e.n_runs - e.n_todo} recorded there, {e.n_todo} to do"
            if e.n_todo != e.n_runs
            else ""
        ),
        f"simulated time: {e.simulated_s:,.1f} s over the runs to do",
        f"steps: {e.steps:,}"
        + (f" (the most: run {e.longest[0]}, {e.longest[1]:,})" if e.longest[0] >= 0 else "")
        + (f"; {e.n_adaptive} runs of adaptive steps" if e.n_adaptive else ""),
        f"results.parquet and its parts: about {size_text(e.table_bytes)}",
    ]
    if plan.spec.series is not None:
        lines.append(f"series.zarr and its parts: about {size_text(e.series_bytes)}")
    lines += [
        f"disk: {size_text(e.free_bytes)} free on {e.disk}; the campaign needs about "
        f"{size_text(e.need_bytes)} (refused when it would not fit)",
        "dry run: nothing written",
    ]
    for line in lines:
        console.print(line, markup=False, highlight=False, soft_wrap=True)


def campaign_command(
    file: str,
    output: Path | None,
    *,
    workers: int | None,
    scheduler: str | None,
    console: Console,
    dry_run: bool = False,
) -> int:
    """Run (or resume) a campaign with a progress bar, after its preflight
    (:func:`campaign_preflight`, shown above the bar); print where the results are.
    ``dry_run``: print the estimate (:func:`print_estimate`) and run nothing.

    Returns
    -------
    int
        The exit code (0 complete, 1 runs missing).

    Raises
    ------
    ConfigError
        Bad input, before any run starts (a results directory that cannot be made or
        written, a refused preflight included).
    KeyboardInterrupt
        On Ctrl-C, its message saying how many runs are recorded and how to resume.
    """
    from auvtrack.cli.run import git_hash

    try:
        with console.status(
            "checking the campaign and estimating its runs (a first run after installing "
            "compiles the kernels: minutes)"
        ):
            estimate = campaign_preflight(file, output)
    except KeyboardInterrupt:
        raise KeyboardInterrupt(
            "interrupted before the campaign started (while checking it); nothing written"
        ) from None
    if dry_run:
        print_estimate(estimate, console)
        return ExitCode.OK
    console.print(f"preflight: {estimate.summary()}", markup=False, highlight=False, soft_wrap=True)
    spec, out = estimate.plan.spec, estimate.directory
    recorded = [0]

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs, {task.fields[failed]} not completed"),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task("planning", total=None, failed=0, rate="")

        def progress(p: CampaignProgress) -> None:
            recorded[0] = p.skipped + p.done
            rate = f"{p.throughput:,.0f} sim-s/s" if p.phase == "running" and p.done else ""
            label = p.phase if not p.skipped else f"{p.phase} ({p.skipped} done before)"
            bar.update(
                task, description=label, total=p.total, completed=p.done, failed=p.failed, rate=rate
            )

        try:
            with _quiet_interrupt():
                outcome = run_campaign(
                    file,
                    out,
                    workers=workers,
                    scheduler=scheduler,
                    progress=progress,
                    provenance={"command": "campaign", "argv": sys.argv, "git": git_hash()},
                )
        except KeyboardInterrupt:
            # each finished batch is written as it comes (its part file): what is there is
            # kept, and the same command resumes from it
            raise KeyboardInterrupt(
                f"interrupted: {_recorded(out, recorded[0])} of {spec.n_runs} runs recorded "
                f"in {out}; "
                f"resumable: run the same command again (auvtrack campaign {file} -o {out}) "
                "to run the others"
            ) from None
    print_outcome(outcome, console)
    return ExitCode.OK if outcome.complete else ExitCode.RUN_FAILED


def _recorded(out: Path, reported: int) -> int:
    """The runs the results directory holds, which a rerun skips: a batch written just
    before Ctrl-C may not have reached the progress report yet (a SIGINT to two workers
    read "0 of 8 runs recorded" with one part file written; test_campaign_sigint)."""
    from auvtrack.errors import ConfigError
    from auvtrack.experiments import campaign as lib

    parts = out / lib.PARTS
    try:
        found = len(lib._finished(parts)) if parts.is_dir() else 0
    except (ConfigError, OSError):  # what the directory holds cannot be read: as reported
        return reported
    return max(found, reported)


def print_outcome(outcome: CampaignOutcome, console: Console) -> None:
    """A short summary: runs recorded, executed, skipped, lost, throughput, files."""
    t = outcome.timings
    table = Table(title=f"campaign {escape(outcome.directory.name)}", show_header=False)
    table.add_column("", style="bold")
    table.add_column("")
    table.add_row("runs recorded", f"{outcome.n_recorded} of {outcome.n_runs}")
    table.add_row("executed now", f"{outcome.n_executed} ({outcome.n_skipped} done before)")
    table.add_row("not completed", f"{outcome.n_failed} (diverged, failed or error: see status)")
    if outcome.n_executed:
        table.add_row(
            "throughput",
            f"{t.get('throughput_sim_s_per_wall_s', 0.0):,.0f} simulated s per wall s on "
            f"{t.get('workers', 1)} worker(s) ({t.get('mode', '')}); scheduling overhead "
            f"{100.0 * t.get('overhead_share', 0.0):.1f} %",
        )
        table.add_row(
            "wall time",
            f"{t.get('total_s', 0.0):.1f} s (runs {t.get('run_s', 0.0):.1f} s, cluster start "
            f"{t.get('cluster_start_s', 0.0):.1f} s, compile/warm-up "
            f"{t.get('warm_s', 0.0) + t.get('worker_warm_s', 0.0):.1f} s)",
        )
    console.print(table)
    if outcome.results_file is not None:
        console.print(f"wrote {escape(str(outcome.results_file))}")
    console.print(f"wrote {escape(str(outcome.directory / 'manifest.json'))}")
    if (outcome.directory / "series.zarr").exists():
        console.print(f"wrote {escape(str(outcome.directory / 'series.zarr'))}")
    if outcome.lost:
        console.print(
            f"[bold red]{len(outcome.lost)} run(s) lost[/] (their batch failed: a worker died "
            "repeatedly or the cluster went away); re-run the same command to run them again"
        )
    elif not outcome.complete:
        console.print(
            f"[yellow]{outcome.n_runs - outcome.n_recorded} run(s) still to do[/]: re-run the "
            "same command to resume"
        )


def campaign_report_command(directory: Path, console: Console) -> int:
    """Write ``DIR/report.html`` from a campaign's results; returns the exit code.

    Raises
    ------
    ConfigError
        If the directory holds no campaign results.
    """
    from auvtrack.experiments.campaign_report import build_campaign_report

    path = build_campaign_report(directory)
    console.print(f"wrote {escape(str(path))}")
    return ExitCode.OK
