"""CLI pieces for missions: the bodies of ``auvtrack missions`` and ``auvtrack plot-mission``.

Plain functions over :mod:`auvtrack.guidance` and :mod:`auvtrack.plots.mission`; the typer
app registers them. They print nothing: the caller renders the returned table or reports the
returned path.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from rich.markup import escape
from rich.table import Table

from auvtrack.guidance.mission import Mission, load_mission, shipped_missions

#: Order of the event kinds in the summary (the vehicle's, then the environment's); other
#: kinds follow alphabetically.
_KIND_ORDER = ("sample", "slosh", "current", "cable")


def _event_summary(mission: Mission) -> str:
    """Events of the file by kind, e.g. ``2 sample, 1 slosh, 2 current, 1 cable``."""
    counts: Counter[str] = Counter(ev.kind for ev in mission.spec.events)
    if not counts:
        return "none"
    order = [k for k in _KIND_ORDER if k in counts] + sorted(set(counts) - set(_KIND_ORDER))
    return ", ".join(f"{counts[kind]} {kind}" for kind in order)


def list_missions() -> Table:
    """A table of the shipped missions: name, duration, waypoints, events, description.

    Raises
    ------
    ConfigError
        If a shipped file does not validate (a packaging error).
    """
    table = Table(title="Shipped missions")
    table.add_column("name", style="bold")
    table.add_column(escape("duration [s]"), justify="right")
    table.add_column("waypoints", justify="right")
    table.add_column("events")
    table.add_column("description")
    for name, path in shipped_missions().items():
        mission = load_mission(path)
        table.add_row(
            name,
            f"{mission.duration:.1f}",
            str(mission.n_waypoints),
            _event_summary(mission),
            mission.description,
        )
    return table


def plot_mission_file(name_or_path: str | Path, output: str | Path) -> Path:
    """Load a mission (shipped name or path) and save its 3-D view as PNG.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped mission name (``sampling``) or a mission file.
    output : str or Path
        The PNG file, or an existing directory (the file is then ``<name>.png`` in it).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ConfigError
        If the mission cannot be loaded, or the PNG's folder cannot be made or written
        (:func:`auvtrack.cli.run.check_writable`).
    """
    from auvtrack.cli.run import check_writable
    from auvtrack.plots.mission import plot_mission

    mission = load_mission(name_or_path)
    out = Path(output)
    if out.is_dir():
        out = out / f"{mission.name}.png"
    # a folder of the path that is a file read 'File exists (EEXIST)' from mkdir
    check_writable(out.parent)
    return plot_mission(mission, out)
