"""The report of a saved run: one self-contained HTML file (``report.html`` in the run
directory) with the figures embedded as base64 PNG, the metrics, the claims of the paper
(Jordan & Bustamante, IFAC 2007, Sections 3 and 7) checked against the run, the solver and
its verified accuracy, and the scenario and manifest.

It reads saved results only (:func:`auvtrack.experiments.load_run`); nothing simulates. The
file loads nothing from the network and runs no script: it opens offline in any browser.
A failed or diverged run still gets a report, which says so first and gives the reason.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvtrack.experiments.claims import HOLDS, NOT_HOLD, NOT_MEASURED, Claim, paper_claims
from auvtrack.experiments.runs import (
    Event,
    RunMeasurements,
    SavedRun,
    load_run,
    measure_run,
    run_events,
)
from auvtrack.plots.page import (
    NOT_DEFINED,
    esc,
    num,
    page,
    rounding_note,
    table,
    write_html_atomic,
)
from auvtrack.plots.run import RunFigure, figure_png, run_figures

__all__ = ["REPORT_NAME", "build_report", "render_report"]

#: File name of the report inside the run directory.
REPORT_NAME = "report.html"

_POSE = ("x", "y", "z", "phi", "theta", "psi")


def _verdict_class(verdict: str) -> str:
    if verdict == HOLDS:
        return "verdict-holds"
    if verdict == NOT_HOLD:
        return "verdict-fails"
    return "verdict-none"


def _claims_html(claims: Sequence[Claim]) -> str:
    rows = [
        '<div class="table-wrap"><table>',
        "<tr><th>#</th><th>claim of the paper</th><th>where</th><th>measured on this run</th>"
        "<th>verdict</th></tr>",
    ]
    for i, c in enumerate(claims, start=1):
        rows.append(
            f'<tr id="claim-{esc(c.key)}"><td>{i}</td><td>&ldquo;{esc(c.statement)}&rdquo;</td>'
            f"<td>{esc(c.source)}</td><td>{esc(c.measured)}</td>"
            f'<td class="{_verdict_class(c.verdict)}">{esc(c.verdict)}</td></tr>'
        )
    rows.append("</table></div>")
    return "\n".join(rows)


def _tracking_html(m: RunMeasurements) -> str:
    if m.position_rms is None or m.dof_rms is None or m.dof_peak is None:
        return '<p class="note">Tracking errors: not measured in this run (no eta_err).</p>'
    att_rms_deg = math.degrees(m.attitude_rms or 0.0)
    att_peak_deg = math.degrees(m.attitude_peak or 0.0)
    parts = [
        f"<p>Over {num(m.t_end - m.t_start)} s ({m.n_logged} logged instants); RMS is "
        "time-weighted (trapezoidal rule). Position error = ||eta~[x, y, z]||, attitude error "
        "= ||eta~[phi, theta, psi]|| (eq. (9)).</p>",
        table(
            ["quantity", "RMS", "peak"],
            [
                ("position error [m]", num(m.position_rms), num(m.position_peak)),
                ("attitude error [deg]", num(att_rms_deg), num(att_peak_deg)),
            ],
            {1, 2},
        ),
    ]
    rows = []
    for k, name in enumerate(_POSE):
        if k < 3:
            rows.append((f"{name}~ [m]", num(m.dof_rms[k]), num(m.dof_peak[k])))
        else:
            rms_deg = math.degrees(float(m.dof_rms[k]))
            peak_deg = math.degrees(float(m.dof_peak[k]))
            rows.append((f"{name}~ [deg]", num(rms_deg), num(peak_deg)))
    parts.append("<h3>Per degree of freedom</h3>")
    parts.append(table(["error", "RMS", "peak |.|"], rows, {1, 2}))
    return "\n".join(parts)


def _events_html(m: RunMeasurements, events: Sequence[Event]) -> str:
    if not events:
        return "<p>The run has no events.</p>"
    if not m.event_windows:
        rows = [(e.time, e.kind, e.label) for e in events]
        return table(["time [s]", "kind", "event"], rows, {0})
    rows2 = []
    from_zero = []
    for w in m.event_windows:
        ratio: float | str = float("nan")
        if w.position_before == 0.0:  # a ratio to an error of zero
            ratio = f"{NOT_DEFINED} *"
            from_zero.append(w.event.time)
        elif np.isfinite(w.position_before):
            ratio = w.position_after / w.position_before
        rows2.append(
            (
                num(w.event.time),
                w.event.kind,
                w.event.label,
                num(w.position_before),
                num(w.position_after),
                ratio,
                num(math.degrees(w.attitude_before)),
                num(math.degrees(w.attitude_after)),
            )
        )
    return (
        f"<p>Peak errors in a window of {num(m.window)} s before the event "
        "[t_e - w, t_e) and after it [t_e, t_e + w].</p>"
        + table(
            [
                "time [s]",
                "kind",
                "event",
                "position before [m]",
                "position after [m]",
                "after / before",
                "attitude before [deg]",
                "attitude after [deg]",
            ],
            rows2,
            {0, 3, 4, 5, 6, 7},
            footnotes=[
                f"{NOT_DEFINED} *: the position error was 0 throughout the window before the "
                f"event at t = {', '.join(num(t) for t in from_zero)} s, so the ratio is not "
                "defined."
            ]
            if from_zero
            else (),
        )
    )


def _thruster_html(m: RunMeasurements) -> str:
    parts = []
    if m.delta_f_peak_percent is not None:
        pct = np.asarray(m.delta_f_peak_percent)
        labels = m.thruster_labels or [str(i) for i in range(pct.shape[0])]
        parts.append(
            f"<p>Peak |Delta f| (eq. (58)) in percent of the saturation thrust f_max "
            f"(from {esc(m.f_max_source)}).</p>"
        )
        parts.append(
            table(
                ["thruster", "peak |Delta f| [% of f_max]"],
                [(labels[k], num(float(pct[k]))) for k in range(pct.shape[0])],
                {1},
            )
        )
    else:
        parts.append('<p class="note">Thrust error Delta f: not measured in this run.</p>')
    if m.shaft_deviation is not None:
        dev = 100.0 * np.asarray(m.shaft_deviation)
        labels = m.thruster_labels or [str(i) for i in range(dev.shape[0])]
        parts.append(
            table(
                ["thruster", "max |n - G3 n_ideal| / max |G3 n_ideal| [%]"],
                [(labels[k], num(float(dev[k]))) for k in range(dev.shape[0])],
                {1},
            )
        )
    else:
        parts.append('<p class="note">Shaft rates n and G3 n_ideal: not measured in this run.</p>')
    return "\n".join(parts)


def _segments_html(m: RunMeasurements, name: str, segments: Sequence[Any]) -> str:
    if not segments:
        return f'<p class="note">{esc(name)}: not measured in this run.</p>'
    rows = []
    from_zero = []
    for s in segments:
        largest: float | str = s.max_relative_increase
        if math.isinf(s.max_relative_increase):  # the change of an interval from 0
            largest = f"{NOT_DEFINED} *"
            from_zero.append(s.t_max)
        rows.append(
            (
                f"{num(s.start)} - {num(s.stop)}",
                m.segment_varies(s) or "constant",
                s.n_intervals,
                s.n_increases,
                largest,
                s.t_max,
            )
        )
    notes = []
    if from_zero:
        at = ", ".join(num(t) for t in from_zero)
        notes.append(
            f"{NOT_DEFINED} *: {name}(t_i) = 0 at the start of the interval where {name} "
            f"changed most (t = {at} s), so its change relative to {name}(t_i) is not "
            f"defined; the interval counts as an increase when {name} rises from 0 at all."
        )
    return (
        f"<p>{esc(name)} between events: a log interval counts as an increase when "
        f"{esc(name)}(t_i+1) - {esc(name)}(t_i) &gt; {m.rtol:g} |{esc(name)}(t_i)|; "
        "intervals containing an event are left out.</p>"
        + table(
            [
                "segment [s]",
                "parameters",
                "log intervals",
                "increases",
                "largest relative change",
                "at t [s]",
            ],
            rows,
            {2, 3, 4, 5},
            footnotes=notes,
        )
    )


def _figures_html(
    figures: Sequence[RunFigure], dpi: int, png_files: Mapping[str, Path] | None = None
) -> str:
    parts = []
    for rf in figures:
        if rf.figure is None:
            parts.append(
                f'<p class="note" id="fig-{esc(rf.name)}-missing"><b>{esc(rf.title)}</b>: '
                f"{esc(rf.note)}</p>"
            )
            continue
        saved = (png_files or {}).get(rf.name)
        png = saved.read_bytes() if saved is not None else figure_png(rf.figure, dpi=dpi)
        data = base64.b64encode(png).decode("ascii")
        parts.append(
            f'<figure id="fig-{esc(rf.name)}"><img alt="{esc(rf.title)}" '
            f'data-figure="{esc(rf.name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{esc(rf.title)}</figcaption></figure>"
        )
    return "\n".join(parts)


AXES = ("X", "Y", "Z", "K", "M", "N")


def _faults_html(att: dict[str, Any]) -> str:
    """The attainable wrench after each thruster fault and the stretches the command lay
    outside it (:mod:`auvtrack.sim.attainable`, docs/faults.md)."""
    parts = [
        "<p>After each fault: the rank of B diag(k), the wrench directions lost (unit "
        "wrenches no remaining thrust produces) and per body axis the largest and most "
        "negative wrench component attainable with the other five zero [N, N m].</p>"
    ]
    rows = []
    for seg in att.get("segments", []):
        gains = seg.get("gain", [])
        faulted = ", ".join(
            f"{i}: {'off' if k == 0 else f'{100 * k:g} %'}" for i, k in enumerate(gains) if k != 1
        )
        lost = "; ".join(
            "(" + ", ".join(f"{x:.3g}" for x in d) + ")" for d in seg.get("lost_directions", [])
        )
        span = ", ".join(
            f"{a} [{num(lo)}, {num(hi)}]"
            for a, lo, hi in zip(
                AXES, seg.get("min_wrench", []), seg.get("max_wrench", []), strict=True
            )
        )
        rows.append(
            (num(seg.get("from_s")), faulted or "none", seg.get("rank"), lost or "none", span)
        )
    header = ["from t [s]", "thrusters", "rank", "lost directions", "attainable"]
    parts.append(table(header, rows, {0, 2}))
    outside = att.get("outside", [])
    if outside:
        parts.append(
            f"<p>The commanded wrench lay outside the attainable set {len(outside)} time(s), "
            f"the longest {num(att.get('longest_outside_s'))} s (stretches known to the log "
            f"interval, {num(att.get('log_interval_s'))} s):</p>"
        )
        parts.append(
            table(["from t [s]", "for [s]"], [(num(a), num(b)) for a, b in outside[:20]], {0, 1})
        )
    else:
        parts.append("<p>The commanded wrench stayed inside the attainable set.</p>")
    return "\n".join(parts)


def _estimation_html(ds: Any, solver: dict[str, Any]) -> str:
    """The filter against the truth (docs/estimation.md, "In the closed loop"): per
    error-state block the RMS error and the share of samples within 3 sigma on every
    axis; the time-averaged NEES against the 95 % bounds of its chi-square(15 N) / N law;
    the aiding readings by status."""
    from scipy.stats import chi2

    from auvtrack.plots.run import ESTIMATE_BLOCKS

    err = np.asarray(ds["est_error"].values, dtype=float)
    sig = np.asarray(ds["est_sigma"].values, dtype=float)
    nees = np.asarray(ds["est_nees"].values, dtype=float)
    ok = np.all(np.isfinite(err), axis=1) & np.all(np.isfinite(sig), axis=1)
    rows = []
    for label, cols, unit, k in ESTIMATE_BLOCKS:
        e, s = err[ok, cols], sig[ok, cols]
        rms = float(np.sqrt(np.mean(np.sum(e**2, axis=1)))) * k if e.size else math.nan
        inside = float(np.mean(np.all(np.abs(e) <= 3.0 * s, axis=1))) if e.size else math.nan
        rows.append((f"{label} [{unit}]", rms, 100.0 * inside))
    parts = [table(["error-state block", "RMS error", "samples within 3 sigma [%]"], rows,
                   numeric=(1, 2))]  # fmt: skip
    good = nees[np.isfinite(nees)]
    n = good.size
    if n:
        lo, hi = chi2.ppf([0.025, 0.975], 15 * n) / n
        mean = float(np.mean(good))
        verdict = ("consistent" if lo <= mean <= hi else
                   "overconfident (errors larger than its covariance says)" if mean > hi else
                   "conservative (errors smaller than its covariance says)")  # fmt: skip
        parts.append(
            f"<p>Time-averaged NEES {mean:.4g} over {n} estimates; a consistent filter's "
            f"lies in [{lo:.4g}, {hi:.4g}] with 95 % probability (independent samples): "
            f"<b>{esc(verdict)}</b>.</p>"
        )
    updates = (solver.get("sensing") or {}).get("updates") or {}
    if updates:
        names = ["accepted", "rejected", "late", "invalid", "outside"]
        parts.append(table(["aiding", *names],
                           [(k, *(v.get(s, 0) for s in names)) for k, v in updates.items()],
                           numeric=range(1, 6)))  # fmt: skip
    return "\n".join(parts)


def _solver_html(solver: dict[str, Any]) -> str:
    if not solver:
        return '<p class="note">The result records no solver description.</p>'
    rows = [
        ("description", solver.get("description", "n/a")),
        ("verified accuracy", solver.get("verified_accuracy", "not stated")),
    ]
    for key in sorted(solver):
        if key not in ("description", "verified_accuracy", "attainable"):
            rows.append((key, solver[key]))
    return table(None, rows, row_headers=True)


def _summary_rows(run: SavedRun) -> list[tuple[str, Any]]:
    sc = run.scenario
    man = run.manifest
    solver = run.solver
    rows: list[tuple[str, Any]] = [
        ("status", run.status),
        ("vehicle", sc.get("vehicle") or "n/a"),
        ("mission", sc.get("mission") or "none"),
        ("run directory", str(run.directory)),
        ("result file", run.result_file.name if run.result_file else "none"),
        ("command", " ".join(str(a) for a in man.get("argv", [])) or man.get("command", "n/a")),
        ("seed", man.get("seed", run.dataset.attrs.get("seed", "n/a") if run.dataset else "n/a")),
        ("auvtrack version", man.get("auvtrack_version", "n/a")),
        ("git", man.get("git", "n/a")),
        ("created", man.get("created", "n/a")),
    ]
    if "wall_time_s" in solver:
        rows.append(("wall time [s]", num(float(solver["wall_time_s"]))))
    return rows


def render_report(
    run: SavedRun,
    *,
    window: float = 30.0,
    rtol: float = 1e-9,
    dpi: int = 100,
    figures: bool = True,
    png_files: Mapping[str, Path] | None = None,
) -> str:
    """The HTML text of the report of a run read back with :func:`load_run`.

    Parameters
    ----------
    run : SavedRun
    window : float
        Length of the windows before and after each event [s].
    rtol : float
        Relative tolerance of an increase of V or Q in one log interval.
    dpi : int
        Resolution of the embedded figures [dots per inch].
    figures : bool
        Draw and embed the figures (False: a quick report of the numbers only).
    png_files : mapping of figure name to Path, optional
        PNG files of these figures already written (``auvtrack run`` saves them first):
        embedded as they are, at their own resolution, instead of being drawn again.

    Returns
    -------
    str
        A complete HTML document with no external reference and no script.
    """
    sc = run.scenario
    mission = sc.get("mission") or "no mission (open loop)"
    title = f"auvtrack run: {sc.get('vehicle') or 'unknown vehicle'} on {mission}"
    body = [f"<h1>{esc(title)}</h1>"]
    if run.ok:
        body.append('<div class="banner ok">The run completed.</div>')
    else:
        reason = run.message or "no reason recorded"
        body.append(
            f'<div class="banner failed" id="failed">This run FAILED (status '
            f"&lsquo;{esc(run.status)}&rsquo;): {esc(reason)}. The metrics and figures "
            "below cover the part that was logged.</div>"
        )
    for note in run.notes:
        body.append(f'<p class="note">{esc(note)}</p>')
    body.append(rounding_note())
    body.append("<h2>Run</h2>")
    body.append(table(None, _summary_rows(run), row_headers=True))

    ds = run.dataset
    if ds is None:
        body.append(
            '<p class="note">The directory holds no result file: no metric, claim or figure '
            "can be measured.</p>"
        )
        claims = paper_claims(
            RunMeasurements(t_start=float("nan"), t_end=float("nan"), n_logged=0), sc
        )
        body.append("<h2>Claims of the paper checked against this run</h2>")
        body.append(_claims_html(claims))
    else:
        events = run_events(ds, run.manifest)
        m = measure_run(ds, events, sc, manifest=run.manifest, window=window, rtol=rtol)
        claims = paper_claims(m, sc)
        body.append("<h2>Claims of the paper checked against this run</h2>")
        body.append(
            "<p>Each statement of Jordan &amp; Bustamante (IFAC 2007) with the number measured "
            "on this run. &ldquo;no threshold stated&rdquo;: the paper's words are "
            "qualitative and the number is given for the reader to judge; "
            f"&ldquo;{esc(NOT_MEASURED)}&rdquo;: the result lacks the channel.</p>"
        )
        body.append(_claims_html(claims))
        body.append("<h2>Metrics</h2>")
        body.append("<h3>Tracking errors</h3>")
        body.append(_tracking_html(m))
        body.append("<h3>Around the events</h3>")
        body.append(_events_html(m, events))
        body.append("<h3>Thrusters</h3>")
        body.append(_thruster_html(m))
        if run.solver.get("attainable"):
            body.append("<h3>Thruster faults and the attainable wrench</h3>")
            body.append(_faults_html(run.solver["attainable"]))
        if "est_error" in ds:
            body.append("<h3>State estimation</h3>")
            body.append(_estimation_html(ds, run.solver))
        body.append("<h3>Lyapunov function V and cost Q between events</h3>")
        body.append(_segments_html(m, "V", m.v_segments))
        body.append(_segments_html(m, "Q", m.q_segments))
        if m.notes:
            body.append("<h3>Not measured</h3><ul>")
            body.extend(f"<li>{esc(n)}</li>" for n in m.notes)
            body.append("</ul>")
        body.append("<h2>Figures</h2>")
        if figures:
            body.append(_figures_html(run_figures(ds, run.manifest), dpi, png_files))
        else:
            body.append('<p class="note">Figures left out of this report (figures=False).</p>')
    body.append("<h2>Solver</h2>")
    body.append(_solver_html(run.solver))
    body.append("<h2>Scenario</h2>")
    body.append(f"<pre>{esc(json.dumps(sc, indent=2, sort_keys=True, default=str))}</pre>")
    rest = {k: v for k, v in run.manifest.items() if k not in ("scenario", "solver")}
    body.append("<h2>Manifest</h2>")
    if rest:
        body.append(f"<pre>{esc(json.dumps(rest, indent=2, default=str))}</pre>")
    else:
        body.append('<p class="note">The directory has no manifest.json.</p>')
    from auvtrack._version import __version__

    body.append(
        f"<hr><p><small>Written by auvtrack {esc(__version__)} from the saved result "
        f"({esc(run.result_file.name if run.result_file else 'none')}); nothing was "
        "simulated.</small></p>"
    )
    return page(title, body)


def build_report(
    run_dir: str | Path,
    *,
    window: float = 30.0,
    rtol: float = 1e-9,
    dpi: int = 100,
    figures: bool = True,
    png_files: Mapping[str, Path] | None = None,
) -> Path:
    """Write ``<run_dir>/report.html`` from the saved result and manifest.

    Parameters
    ----------
    run_dir : str or Path
        A run directory (``manifest.json`` and ``result.nc`` or ``result-<status>.nc``).
    window : float
        Length of the windows before and after each event [s].
    rtol : float
        Relative tolerance of an increase of V or Q in one log interval.
    dpi : int
        Resolution of the embedded figures [dots per inch].
    figures : bool
        Draw and embed the figures.
    png_files : mapping of figure name to Path, optional
        Figures already saved as PNG, embedded from their files (:func:`render_report`).

    Returns
    -------
    Path
        The report, written atomically (temporary name, then rename).

    Raises
    ------
    ConfigError
        If ``run_dir`` is not a readable run directory.
    """
    run = load_run(run_dir)
    text = render_report(
        run, window=window, rtol=rtol, dpi=dpi, figures=figures, png_files=png_files
    )
    return write_html_atomic(run.directory / REPORT_NAME, text)
