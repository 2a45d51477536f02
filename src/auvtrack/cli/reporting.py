"""CLI pieces for saved runs: the bodies of ``auvtrack plot DIR`` and ``auvtrack report DIR``.

Plain functions over :mod:`auvtrack.plots.run` and :mod:`auvtrack.plots.report`; the typer
app registers them. They read the saved result and manifest only (no simulation) and print
nothing: the caller reports the returned paths.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from auvtrack.errors import ConfigError
from auvtrack.experiments.runs import load_run
from auvtrack.plots.report import build_report
from auvtrack.plots.run import FORMATS, run_figures, save_figures

__all__ = ["FIGURES_DIR", "plot_run", "report_run"]

#: Folder of the figures inside a run directory.
FIGURES_DIR = "figures"


def plot_run(
    run_dir: str | Path,
    formats: Sequence[str] = FORMATS,
    *,
    skipped: list[str] | None = None,
) -> list[Path]:
    """Regenerate the figures of a saved run into ``<run_dir>/figures/``.

    Parameters
    ----------
    run_dir : str or Path
        A run directory (``manifest.json`` and ``result.nc`` or ``result-<status>.nc``).
    formats : sequence of {"png", "svg"}
        File formats, each figure in each.
    skipped : list of str, optional
        If given, one line is appended per figure not drawn, saying why (a channel the
        result lacks).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ConfigError
        If the directory is not a run directory, holds no result file, or a format is not
        one of ``png``, ``svg``.
    """
    run = load_run(run_dir)
    if run.dataset is None:
        raise ConfigError("the run directory holds no result file to plot", file=str(run_dir))
    figures = run_figures(run.dataset, run.manifest)
    if skipped is not None:
        skipped.extend(f"{f.name}: {f.note}" for f in figures if f.figure is None)
    return save_figures(figures, run.directory / FIGURES_DIR, formats)


def report_run(run_dir: str | Path, png_files: Mapping[str, Path] | None = None) -> Path:
    """Rebuild ``<run_dir>/report.html`` from the saved result and manifest.

    Parameters
    ----------
    run_dir : str or Path
        A run directory; a failed run's directory gets a report that says it failed.
    png_files : mapping of figure name to Path, optional
        The figures :func:`plot_run` has just saved as PNG: embedded from these files
        rather than drawn a second time.

    Returns
    -------
    Path
        The report written.

    Raises
    ------
    ConfigError
        If the directory is not a run directory.
    """
    return build_report(run_dir, png_files=png_files)
