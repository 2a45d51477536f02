"""Body of ``auvtrack run``: load a scenario, simulate with a progress bar, write the run
directory (result, manifest, figures, report)."""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from auvtrack import __version__
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec, load_scenario, run_scenario
from auvtrack.io.config import NAME_RULE

#: The result file while the run writes it (hidden, and named unfinished).
STREAM_NAME = ".result.nc.running"


def git_hash() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
            check=False,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def manifest_for(result: Any, command: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The manifest of a run: status, scenario as resolved, seed, solver, provenance."""
    return {
        "command": command,
        "argv": sys.argv,
        "status": result.status,
        "message": result.message,
        "seed": result.seed,
        "scenario": result.scenario,
        "solver": result.solver,
        "auvtrack_version": __version__,
        "git": git_hash(),
        "python": platform.python_version(),
        "created": datetime.now(UTC).isoformat(),
        **(extra or {}),
    }


def write_run(result: Any, output: Path, command: str, extra: dict[str, Any] | None = None) -> Path:
    """Write the result (``result.nc``, or ``result-<status>.nc`` when the run failed, so no
    file that looks finished is left) and ``manifest.json``; returns the result path."""
    output.mkdir(parents=True, exist_ok=True)
    manifest = manifest_for(result, command, extra)
    (output / "manifest.json").write_text(json.dumps(manifest, indent=2, default=str))
    name = "result.nc" if result.ok else f"result-{result.status}.nc"
    path: Path = result.save(output / name)
    # the result of an earlier run into this directory goes: it is not this manifest's
    # (a diverged run would otherwise leave a finished-looking result.nc beside its own)
    for old in output.glob("result*.nc"):
        if old.name != name and old.is_file():
            old.unlink()
    return path


def default_output(spec: ScenarioSpec) -> Path:
    """``runs/<name>-<time>``; refused (:class:`ConfigError` at key ``name``) unless it is
    one directory directly inside ``runs/``. The name's own rule (``PathSafeName``) already
    ensures that; this guards a spec built without validation."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    leaf = f"{spec.name}-{stamp}"
    out = Path("runs") / leaf
    if out.parent != Path("runs") or out.name != leaf or "\\" in leaf or ".." in leaf:
        raise ConfigError(
            f"the run directory {str(out)!r} would not be directly inside runs/; {NAME_RULE}",
            key="name",
            value=spec.name,
        )
    return out


def execute(
    scenario: str,
    overrides: list[str],
    output: Path | None,
    *,
    report: bool,
    console: Console,
) -> tuple[Any, Path, list[Path]]:
    """Run a scenario into a directory; returns (result, directory, files written)."""
    spec, file = load_scenario(scenario, overrides)
    out = output if output is not None else default_output(spec)
    wall0 = time.perf_counter()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[sim]}"),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task(spec.name, total=1.0, sim="compiling / starting")

        def progress(t: float, t_end: float) -> None:
            wall = time.perf_counter() - wall0
            bar.update(
                task,
                completed=min(1.0, t / t_end) if t_end > 0 else 1.0,
                sim=f"t = {t:7.1f} / {t_end:.1f} s ({t / max(wall, 1e-9):.0f}x real time)",
            )

        # the channels go to disk as the run advances: memory does not grow with the
        # mission's length or log rate; write_run gives the file its final name (one left
        # by a killed run into this directory is unfinished by its name: replaced)
        (out / STREAM_NAME).unlink(missing_ok=True)
        result = run_scenario(spec, progress=progress, stream=out / STREAM_NAME)
        bar.update(task, completed=1.0)
    extra = {
        "scenario_file": file,
        "overrides": overrides,
        "timings": {
            "total_s": time.perf_counter() - wall0,
            "simulation_s": result.solver.get("wall_time_s"),
        },
    }
    files = [write_run(result, out, "run", extra), out / "manifest.json"]
    if report and (spec.output.figures or spec.output.report):
        from auvtrack.cli.reporting import plot_run, report_run

        pngs: dict[str, Path] = {}
        if spec.output.figures:
            saved = plot_run(out, list(spec.output.formats))
            files += saved
            # the report embeds these PNGs (each figure is drawn once, not twice)
            pngs = {p.stem: p for p in saved if p.suffix == ".png"}
        if spec.output.report:
            files.append(report_run(out, png_files=pngs))
    return result, out, files
