"""Figures of a saved run: the analogues of the paper's Figs. 2-5 (Section 7) and the
diagnostics around them.

Every function takes the result as an ``xarray.Dataset`` (and optionally the run's
manifest) and returns a matplotlib ``Figure`` on an Agg canvas: no pyplot state, never a
window. Angles are converted to degrees here, at the edge, in names ending ``_deg``.

==================  ===============================================================  ====
name                content                                                          fig.
==================  ===============================================================  ====
path_3d             reference and actual 3-D path in NED (depth down), events         2
x_pitch             x and pitch: reference vs actual, pose and velocity errors        3
shaft_rates         true shaft rate n vs G3 n_ideal, a vertical and a horizontal      4
                    thruster
thrust_error        one element of Delta f in percent of the saturation thrust        5
tracking_errors     all six pose tracking errors eta~
lyapunov            change of V (eq. (14)) from its start, Q (eq. (8)) on a log scale,
                    the terms of V' in words and dV/dt
thrust              thrust per thruster with the saturation lines
adaptation          ||U_k - U_k*||_F per group, one panel per matrix family, in its
                    SI unit
==================  ===============================================================  ====

A figure whose channels are missing from the result raises :class:`ChannelMissing`;
:func:`run_figures` turns that into a note the report prints in place of the figure.
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from auvtrack.errors import ConfigError
from auvtrack.experiments import metrics
from auvtrack.experiments.claims import PAPER_DELTA_F_PERCENT
from auvtrack.experiments.runs import Event, run_events, thrust_limit, thruster_axes

__all__ = [
    "FIGURES",
    "FORMATS",
    "ChannelMissing",
    "RunFigure",
    "adaptation_figure",
    "choose_thrusters",
    "figure_png",
    "lyapunov_figure",
    "path_figure",
    "run_figures",
    "save_figures",
    "shaft_rate_figure",
    "thrust_error_figure",
    "thrust_figure",
    "tracking_errors_figure",
    "x_pitch_figure",
]

#: File formats :func:`save_figures` writes.
FORMATS = ("png", "svg")

#: Line style per event kind: (colour, legend label, line style); every kind its own
#: colour and style, so that the start and the end of sloshing are told apart.
_EVENT_STYLE: dict[str, tuple[str, str, str]] = {
    "sample": ("tab:red", "sample pickup", "--"),
    "slosh_start": ("tab:purple", "sloshing starts", "-."),
    "slosh_stop": ("tab:pink", "sloshing ends", ":"),
    "jump": ("tab:brown", "parameter jump", "--"),
    "cable_jump": ("tab:olive", "cable force jump", "-."),
}
_EVENT_MARKER = {
    "sample": "*",
    "slosh_start": "^",
    "slosh_stop": "v",
    "jump": "s",
    "cable_jump": "X",
}
_DEFAULT_EVENT = ("tab:gray", "event", "--")
#: Margin around the events of the window shown in Figs. 3-5 [s].
EVENT_MARGIN = 20.0
_POSE = ("x", "y", "z", "phi", "theta", "psi")


class ChannelMissing(LookupError):
    """A figure needs channels that the result does not have.

    Attributes
    ----------
    channels : tuple of str
        The missing channel names.
    """

    def __init__(self, channels: Sequence[str], why: str = "") -> None:
        self.channels = tuple(channels)
        text = f"the result has no channel {', '.join(repr(c) for c in self.channels)}"
        super().__init__(f"{text}{': ' + why if why else ''}")


def _require(ds: xr.Dataset, *names: str) -> None:
    missing = [n for n in names if n not in ds.variables]
    if missing:
        raise ChannelMissing(missing)
    if ds.sizes.get("time", 0) < 2:
        raise ChannelMissing(names, "fewer than 2 logged instants")


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _t(ds: xr.Dataset) -> np.ndarray:
    return np.asarray(ds["time"].values, dtype=float)


def _values(ds: xr.Dataset, name: str) -> np.ndarray:
    return np.asarray(ds[name].values, dtype=float)


def _unit(ds: xr.Dataset, name: str, index: int | None = None, default: str = "") -> str:
    units = str(ds[name].attrs.get("units", default))
    parts = [u.strip() for u in units.split(",")]
    if index is not None and len(parts) > 1 and index < len(parts):
        return parts[index]
    return parts[0] if parts and parts[0] else default


def _events(ds: xr.Dataset, manifest: dict[str, Any] | None) -> list[Event]:
    return run_events(ds, manifest)


def _mark_events(ax: Axes, events: Sequence[Event], t_lo: float, t_hi: float) -> None:
    seen: set[str] = set()
    for ev in events:
        if not (t_lo <= ev.time <= t_hi):
            continue
        colour, text, style = _EVENT_STYLE.get(ev.kind, _DEFAULT_EVENT)
        label = text if text not in seen else None
        seen.add(text)
        ax.axvline(ev.time, color=colour, lw=1.0, ls=style, alpha=0.85, label=label)


def event_window(
    t: np.ndarray, events: Sequence[Event], margin: float = EVENT_MARGIN
) -> tuple[float, float]:
    """The period containing the events (the paper's Figs. 3-5), widened by ``margin``
    and clipped to the logged span; the whole run when there are no events.

    Parameters
    ----------
    t : (n,) float
        Logged instants [s].
    events : sequence of Event
    margin : float
        [s].

    Returns
    -------
    (t_lo, t_hi) : float
        [s].
    """
    lo, hi = float(np.nanmin(t)), float(np.nanmax(t))
    inside = [e.time for e in events if lo <= e.time <= hi]
    if not inside:
        return lo, hi
    return max(lo, min(inside) - margin), min(hi, max(inside) + margin)


def _select(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    sel = (t >= window[0]) & (t <= window[1])
    if np.count_nonzero(sel) < 2:
        raise ConfigError(
            "the window must hold at least 2 logged instants",
            key="window",
            value=window,
        )
    return sel


def _thruster_labels(ds: xr.Dataset, n: int) -> list[str]:
    if "thruster" in ds.coords and ds.sizes.get("thruster") == n:
        return [str(v) for v in ds["thruster"].values]
    return [str(i) for i in range(n)]


def _span(window: tuple[float, float] | None, t: np.ndarray) -> tuple[float, float]:
    return window if window is not None else (float(t[0]), float(t[-1]))


#: Most tick labels on the longest axis of a 3-D path; shorter axes get fewer.
MAX_3D_TICKS = 6
#: A 3-D axis spans at least this fraction of the longest one (and at least 1 m), so a
#: short run's nearly straight path is not drawn as a pole with crowded labels.
MIN_3D_SPAN = 0.3


def readable_3d_axes(ax: Any, xyz: np.ndarray) -> None:
    """Limits, box aspect and ticks of a 3-D path's axes (NED positions [m]).

    Each axis spans its data, widened about its centre to at least :data:`MIN_3D_SPAN` of
    the longest span (and 1 m); the box is drawn to scale; the longest axis carries at most
    :data:`MAX_3D_TICKS` ticks and the others proportionally fewer (at least 2), without
    an offset or scientific factor (positions of a few metres read as such).

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
    xyz : (n, 3) float
        The finite points drawn [m].
    """
    if xyz.shape[0]:
        lo, hi = np.min(xyz, axis=0), np.max(xyz, axis=0)
    else:
        lo, hi = np.zeros(3), np.ones(3)
    spans = hi - lo
    floor = max(MIN_3D_SPAN * float(spans.max()), 1.0)
    spans = np.maximum(spans, floor)
    centre = 0.5 * (lo + hi)
    longest = float(spans.max())
    setters = (ax.set_xlim, ax.set_ylim, ax.set_zlim)
    for k, (axis, set_lim) in enumerate(zip((ax.xaxis, ax.yaxis, ax.zaxis), setters, strict=True)):
        set_lim(centre[k] - 0.5 * spans[k], centre[k] + 0.5 * spans[k])
        nbins = max(2, round(MAX_3D_TICKS * float(spans[k]) / longest))
        axis.set_major_locator(MaxNLocator(nbins=nbins - 1, min_n_ticks=2))
        fmt = axis.get_major_formatter()
        if hasattr(fmt, "set_useOffset"):
            fmt.set_useOffset(False)
            fmt.set_scientific(False)
    # zoomed out a little: the axis labels stay inside the figure
    ax.set_box_aspect(tuple(float(r) for r in spans), zoom=0.88)


# ----------------------------------------------------------------------------------------
# Fig. 2: 3-D path
# ----------------------------------------------------------------------------------------


def path_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """Reference and actual 3-D path in NED with the events marked (paper Fig. 2).

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``eta_n`` (time, pose) [m, rad]; draws ``eta_r_n`` too when present (an
        open-loop run has none).
    manifest : dict, optional
        For the events when the result does not list them.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "eta_n")
    t = _t(ds)
    eta = _values(ds, "eta_n")
    ref = _values(ds, "eta_r_n") if "eta_r_n" in ds.variables else None
    fig = _figure(8.0, 6.5)
    ax = fig.add_subplot(projection="3d")
    if ref is not None:
        ax.plot(
            ref[:, 0],
            ref[:, 1],
            ref[:, 2],
            color="tab:blue",
            lw=1.2,
            ls="--",
            label="reference eta_r",
        )
    ax.plot(eta[:, 0], eta[:, 1], eta[:, 2], color="black", lw=0.9, label="actual eta")
    ax.scatter(
        [eta[0, 0]],
        [eta[0, 1]],
        [eta[0, 2]],
        color="tab:green",
        marker="o",
        s=40,
        label="start",
        depthshade=False,
    )
    seen: set[str] = set()
    for ev in _events(ds, manifest):
        if not (t[0] <= ev.time <= t[-1]):
            continue
        pos = [float(np.interp(ev.time, t, eta[:, k])) for k in range(3)]
        colour, text, _ = _EVENT_STYLE.get(ev.kind, _DEFAULT_EVENT)
        label = text if text not in seen else None
        seen.add(text)
        ax.scatter(
            [pos[0]],
            [pos[1]],
            [pos[2]],
            marker=_EVENT_MARKER.get(ev.kind, "D"),
            color=colour,
            s=90,
            label=label,
            depthshade=False,
            zorder=5,
        )
    ax.set_xlabel("x north [m]")
    ax.set_ylabel("y east [m]")
    ax.set_zlabel("z depth [m]", labelpad=10)
    both = eta[:, :3] if ref is None else np.concatenate([ref[:, :3], eta[:, :3]])
    finite = both[np.all(np.isfinite(both), axis=1)]
    readable_3d_axes(ax, finite)
    ax.invert_zaxis()
    if ref is not None:
        dev = np.linalg.norm(eta[:, :3] - ref[:, :3], axis=1)
        dev = dev[np.isfinite(dev)]
        peak = f"{float(dev.max()):.3g} m" if dev.size else "n/a"
        ax.set_title(f"reference and actual path (NED); peak distance {peak}")
    else:
        ax.set_title("actual path (NED); the result has no reference path")
    ax.legend(loc="upper left", fontsize=8)
    return fig


# ----------------------------------------------------------------------------------------
# Fig. 3: x and pitch
# ----------------------------------------------------------------------------------------


def x_pitch_figure(
    ds: xr.Dataset,
    manifest: dict[str, Any] | None = None,
    *,
    window: tuple[float, float] | None = None,
) -> Figure:
    """Position and kinematic tracking in x and in pitch with the events (paper Fig. 3).

    Rows: reference vs actual; pose error eta~ (eq. (9)); velocity error v~ (eq. (10)),
    surge u and pitch rate q, when the result has ``nu_err``.

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``eta_n``, ``eta_r_n``, ``eta_err``; uses ``nu_err`` when present.
    manifest : dict, optional
    window : (t_lo, t_hi), optional
        Shown period [s]; default the period containing the events (:func:`event_window`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "eta_n", "eta_r_n", "eta_err")
    t = _t(ds)
    events = _events(ds, manifest)
    win = window if window is not None else event_window(t, events)
    sel = _select(t, win)
    tt = t[sel]
    eta, ref, err = (_values(ds, n)[sel] for n in ("eta_n", "eta_r_n", "eta_err"))
    has_nu = "nu_err" in ds.variables
    rows = 3 if has_nu else 2
    fig = _figure(11.0, 2.6 * rows + 0.6)
    axs = fig.subplots(rows, 2, sharex=True, squeeze=False)
    theta_deg, theta_r_deg, e_theta_deg = (np.degrees(a[:, 4]) for a in (eta, ref, err))
    axs[0, 0].plot(tt, ref[:, 0], color="tab:blue", ls="--", label="x_r reference")
    axs[0, 0].plot(tt, eta[:, 0], color="black", lw=0.9, label="x actual")
    axs[0, 0].set_ylabel("x north [m]")
    axs[0, 1].plot(tt, theta_r_deg, color="tab:blue", ls="--", label="theta_r reference")
    axs[0, 1].plot(tt, theta_deg, color="black", lw=0.9, label="theta actual")
    axs[0, 1].set_ylabel("pitch theta [deg]")
    axs[1, 0].plot(tt, err[:, 0], color="tab:red", lw=0.9)
    axs[1, 0].set_ylabel("x~ = x - x_r [m]")
    axs[1, 1].plot(tt, e_theta_deg, color="tab:red", lw=0.9)
    axs[1, 1].set_ylabel("theta~ [deg]")
    if has_nu:
        nu_err = _values(ds, "nu_err")[sel]
        axs[2, 0].plot(tt, nu_err[:, 0], color="tab:orange", lw=0.9)
        axs[2, 0].set_ylabel("v~ surge u [m/s]")
        axs[2, 1].plot(tt, np.degrees(nu_err[:, 4]), color="tab:orange", lw=0.9)
        axs[2, 1].set_ylabel("v~ pitch rate q [deg/s]")
    for ax in axs.ravel():
        _mark_events(ax, events, win[0], win[1])
        ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    axs[0, 0].legend(fontsize=7, loc="upper left")
    axs[0, 1].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"tracking in x and pitch, {win[0]:.0f}-{win[1]:.0f} s (cf. paper Fig. 3)")
    return fig


# ----------------------------------------------------------------------------------------
# Fig. 4: shaft rates
# ----------------------------------------------------------------------------------------


def choose_thrusters(
    ds: xr.Dataset, manifest: dict[str, Any] | None, n: int
) -> tuple[int, int, str]:
    """A vertical and a horizontal thruster: the largest and the smallest |z| component of
    the thrust axis (body frame) when the axes are known, else the first and the last.

    Returns
    -------
    (i_vertical, i_horizontal, how) : int, int, str
    """
    axes = thruster_axes(ds, manifest)
    if axes is not None and axes[0].shape[0] == n:
        dz = np.abs(axes[0][:, 2])
        return int(np.argmax(dz)), int(np.argmin(dz)), f"by thrust axis ({axes[1]})"
    return 0, n - 1, "by index (thruster axes unknown)"


def shaft_rate_figure(
    ds: xr.Dataset,
    manifest: dict[str, Any] | None = None,
    *,
    window: tuple[float, float] | None = None,
) -> Figure:
    """True shaft rate n against the G3-filtered ideal rate for one vertical and one
    horizontal thruster (paper Fig. 4; observer eqs. (40)-(57)).

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``n_thr`` and ``n_ideal_g3`` (time, thruster).
    manifest : dict, optional
    window : (t_lo, t_hi), optional
        Default: the period containing the events.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "n_thr", "n_ideal_g3")
    t = _t(ds)
    events = _events(ds, manifest)
    win = window if window is not None else event_window(t, events)
    sel = _select(t, win)
    n_true = _values(ds, "n_thr")[sel]
    n_ideal = _values(ds, "n_ideal_g3")[sel]
    n_thr = n_true.shape[1]
    iv, ih, how = choose_thrusters(ds, manifest, n_thr)
    labels = _thruster_labels(ds, n_thr)
    unit = _unit(ds, "n_thr", default="rad/s")
    fig = _figure(11.0, 6.0)
    axs = fig.subplots(2, 2, sharex=True, squeeze=False)
    for col, (k, kind) in enumerate(((iv, "vertical"), (ih, "horizontal"))):
        ax = axs[0, col]
        ax.plot(t[sel], n_ideal[:, k], color="tab:blue", ls="--", label="G3 n_ideal")
        ax.plot(t[sel], n_true[:, k], color="black", lw=0.9, label="n true")
        ax.set_ylabel(f"shaft rate [{unit}]")
        ax.set_title(f"{kind} thruster {labels[k]}", fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
        axs[1, col].plot(t[sel], n_true[:, k] - n_ideal[:, k], color="tab:red", lw=0.9)
        axs[1, col].set_ylabel(f"n - G3 n_ideal [{unit}]")
        axs[1, col].set_xlabel("time [s]")
    for ax in axs.ravel():
        _mark_events(ax, events, win[0], win[1])
        ax.grid(alpha=0.3)
    fig.suptitle(f"true and filtered ideal shaft rates, thrusters chosen {how} (cf. Fig. 4)")
    return fig


# ----------------------------------------------------------------------------------------
# Fig. 5: thrust error
# ----------------------------------------------------------------------------------------


def thrust_error_figure(
    ds: xr.Dataset,
    manifest: dict[str, Any] | None = None,
    *,
    window: tuple[float, float] | None = None,
    thruster: int | None = None,
) -> Figure:
    """One element of the thrust error Delta f (eq. (58)) in percent of the saturation
    thrust, with the paper's 0.5 % bound (paper Fig. 5).

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``delta_f`` (time, thruster) [N] and a saturation thrust
        (:func:`~auvtrack.experiments.runs.thrust_limit`).
    manifest : dict, optional
    window : (t_lo, t_hi), optional
        Default: the period containing the events.
    thruster : int, optional
        Index of the element shown; default the one with the largest peak in the window.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "delta_f")
    lim = thrust_limit(ds, manifest)
    if lim is None:
        raise ChannelMissing(["f_max"], "no saturation thrust to scale delta_f")
    t = _t(ds)
    events = _events(ds, manifest)
    win = window if window is not None else event_window(t, events)
    sel = _select(t, win)
    limit = lim[0]
    if limit.ndim == 2 and limit.shape[0] == t.shape[0]:
        limit = limit[sel]
    pct = metrics.percent_of_saturation(_values(ds, "delta_f")[sel], limit)
    n_thr = pct.shape[1]
    labels = _thruster_labels(ds, n_thr)
    if thruster is None:
        k = int(np.nanargmax(np.nanmax(np.abs(pct), axis=0)))
        how = "the largest peak in the window"
    else:
        if not 0 <= thruster < n_thr:
            raise ConfigError(f"must be in 0..{n_thr - 1}", key="thruster", value=thruster)
        k, how = thruster, "chosen"
    fig = _figure(10.0, 4.2)
    ax = fig.add_subplot()
    ax.plot(t[sel], pct[:, k], color="black", lw=0.9, label=f"Delta f, thruster {labels[k]}")
    for sign in (1.0, -1.0):
        ax.axhline(
            sign * PAPER_DELTA_F_PERCENT,
            color="tab:green",
            ls=":",
            lw=1.0,
            label="paper: |Delta f| < 0.5 %" if sign > 0 else None,
        )
    _mark_events(ax, events, win[0], win[1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Delta f [% of saturation]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    peak = float(np.nanmax(np.abs(pct[:, k])))
    ax.set_title(
        f"thrust error of thruster {labels[k]} ({how}), peak {peak:.3g} %; f_max from "
        f"{lim[1]} (cf. paper Fig. 5)",
        fontsize=9,
    )
    return fig


# ----------------------------------------------------------------------------------------
# diagnostics
# ----------------------------------------------------------------------------------------


def tracking_errors_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """The six pose tracking errors eta~ = eta - eta_r (eq. (9)) over the run.

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``eta_err`` (time, pose) [m, rad].
    manifest : dict, optional

    Returns
    -------
    matplotlib.figure.Figure
        Positions in metres, angles in degrees.
    """
    _require(ds, "eta_err")
    t = _t(ds)
    err = _values(ds, "eta_err")
    events = _events(ds, manifest)
    fig = _figure(11.0, 7.5)
    axs = fig.subplots(3, 2, sharex=True, squeeze=False)
    for k, name in enumerate(_POSE):
        ax = axs[k % 3, k // 3]
        if k < 3:
            ax.plot(t, err[:, k], color="tab:red", lw=0.8)
            ax.set_ylabel(f"{name}~ [m]")
        else:
            ax.plot(t, np.degrees(err[:, k]), color="tab:red", lw=0.8)
            ax.set_ylabel(f"{name}~ [deg]")
        _mark_events(ax, events, float(t[0]), float(t[-1]))
        ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    if axs[0, 0].get_legend_handles_labels()[0]:
        axs[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle("tracking errors eta~ = eta - eta_r (eq. (9))")
    return fig


#: Plain-language legend entries of the terms of the V' identity (docs/controller.md, "The
#: V' identity, term by term"), by the ``term`` coordinate of ``vdot_terms``.
VDOT_TERM_LABELS: dict[str, str] = {
    "position": "position error, -eta~^T K_p eta~",
    "velocity": "velocity error, -v~^T K_v v~",
    "current": "ocean current",
    "cable": "cable force",
    "actuators": "thrust delivered minus commanded",
    "frozen_groups": "groups not adapted",
    "leakage": "leakage of U_k",
    "time_variation": "plant parameters changing (U_k*')",
    "sampling": "held command of a sampled law",
}


def lyapunov_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """The Lyapunov function V (eq. (14)) as its change from the start, the cost Q (eq.
    (8)) on a log scale, and V' (derivation note: the terms of the V' identity when the
    result has ``vdot_terms``, each named in words, and dV/dt by forward differences of the
    logged V between events).

    V is a large constant plus a small change (the U_k* terms dominate it): drawn as
    V(t) - V(t_0), with V(t_0) in the axis label, no axis offset. Terms of V' that are zero
    throughout are not drawn and are listed in the legend.

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``V`` [J]; uses ``Q`` and ``vdot_terms`` (time, term) [W] when present.
    manifest : dict, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "V")
    t = _t(ds)
    v = _values(ds, "V")
    events = _events(ds, manifest)
    fig = _figure(11.0, 8.0)
    axs = fig.subplots(3, 1, sharex=True, squeeze=False)[:, 0]
    finite_v = v[np.isfinite(v)]
    v0 = float(finite_v[0]) if finite_v.size else 0.0
    change = float(np.max(np.abs(finite_v - v0))) if finite_v.size else 0.0
    unit, scale = next(((u, f) for u, f in (("MJ", 1e6), ("kJ", 1e3)) if change >= f), ("J", 1.0))
    axs[0].plot(t, (v - v0) / scale, color="black", lw=0.9, label="V(t) - V(t0)")
    axs[0].ticklabel_format(axis="y", useOffset=False, style="plain")
    axs[0].set_ylabel(f"V - V(t0) [{unit}]\nV(t0) = {v0:.4g} J", fontsize=9)
    axs[0].set_title(
        "Lyapunov function V, eq. (14): change since the start (U_k* from the plant; it "
        "decreases between jumps with constant parameters)",
        fontsize=9,
    )
    if "Q" in ds.variables:
        q = _values(ds, "Q")
        positive = np.where(q > 0.0, q, np.nan)
        if np.any(np.isfinite(positive)):
            axs[1].semilogy(t, positive, color="tab:blue", lw=0.9)
        else:
            axs[1].plot(t, q, color="tab:blue", lw=0.9)
        axs[1].set_ylabel("Q [J]")
        axs[1].set_title("cost Q, eq. (8): tracking errors weighted by the inertia", fontsize=9)
    else:
        axs[1].text(
            0.5, 0.5, "Q not in this result", ha="center", va="center", transform=axs[1].transAxes
        )
    ev_t = np.array([e.time for e in events], dtype=float)
    t_mid, rate = metrics.finite_difference_rate(t, v, ev_t)
    ax = axs[2]
    if "vdot_terms" in ds.variables:
        terms = _values(ds, "vdot_terms")
        names = (
            [str(n) for n in ds["term"].values]
            if "term" in ds.coords
            else [f"term {i}" for i in range(terms.shape[1])]
        )
        zero = []
        styles = ("-", "--", "-.", ":")
        drawn = 0
        for i, name in enumerate(names):
            label = VDOT_TERM_LABELS.get(name, name)
            col = terms[:, i]
            if not np.any(np.abs(col[np.isfinite(col)]) > 0.0):
                zero.append(label)
                continue
            ax.plot(t, col, lw=0.9, ls=styles[drawn % len(styles)], label=label)
            drawn += 1
        ax.plot(
            t, np.sum(terms, axis=1), color="black", lw=1.2, ls="--", label="sum: V' from the terms"
        )
        if zero:
            # a legend entry with no line: the terms that are zero on this run
            text = textwrap.fill("zero throughout: " + ", ".join(zero), 34)
            ax.plot([], [], " ", label=text)
        ax.set_title("what makes V change: the terms of the V' identity, and dV/dt", fontsize=9)
    else:
        ax.set_title("dV/dt from the logged V (terms of V' not in this result)", fontsize=9)
    ax.plot(
        t_mid,
        rate,
        color="tab:gray",
        lw=0.0,
        marker=".",
        ms=1.5,
        label="dV/dt of the logged V (check)",
    )
    mag = np.abs(rate[np.isfinite(rate) & (rate != 0.0)])
    if mag.size and float(mag.max()) > 100.0 * float(np.median(mag)):
        # jumps of scale (sloshing against constant parameters): linear near zero only
        ax.set_yscale("symlog", linthresh=float(np.median(mag)))
    else:
        ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_ylabel("V' [W]")
    ax.set_xlabel("time [s]")
    for a in axs:
        _mark_events(a, events, float(t[0]), float(t[-1]))
        a.grid(alpha=0.3)
    # the events are named in the top panel's legend; the terms beside the bottom panel
    event_texts = {text for _, text, _ in (*_EVENT_STYLE.values(), _DEFAULT_EVENT)}
    handles, labels = ax.get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if lab not in event_texts]
    ax.legend(
        [h for h, _ in keep],
        [lab for _, lab in keep],
        fontsize=7,
        loc="center left",
        bbox_to_anchor=(1.01, 0.5),
    )
    axs[0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


def thrust_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """Thrust per thruster with its saturation lines +-f_max.

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``f_thr`` (time, thruster) [N]; the saturation from
        :func:`~auvtrack.experiments.runs.thrust_limit` when known.
    manifest : dict, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, "f_thr")
    t = _t(ds)
    f = _values(ds, "f_thr")
    n_thr = f.shape[1]
    labels = _thruster_labels(ds, n_thr)
    lim = thrust_limit(ds, manifest)
    events = _events(ds, manifest)
    ncols = 2 if n_thr > 1 else 1
    nrows = math.ceil(n_thr / ncols)
    fig = _figure(11.0, 1.9 * nrows + 0.8)
    axs = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)
    for k in range(nrows * ncols):
        ax = axs[k // ncols, k % ncols]
        if k >= n_thr:
            ax.set_visible(False)
            continue
        ax.plot(t, f[:, k], color="black", lw=0.8)
        if lim is not None:
            lk = lim[0]
            if lk.ndim == 2:
                ax.plot(t, lk[:, k], color="tab:red", ls=":", lw=0.9)
                ax.plot(t, -lk[:, k], color="tab:red", ls=":", lw=0.9)
            else:
                val = float(lk[k] if lk.shape[0] == n_thr else lk[0])
                ax.axhline(val, color="tab:red", ls=":", lw=0.9)
                ax.axhline(-val, color="tab:red", ls=":", lw=0.9)
        _mark_events(ax, events, float(t[0]), float(t[-1]))
        ax.set_ylabel(f"f {labels[k]} [N]")
        ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    sat = f"saturation +-f_max from {lim[1]}" if lim is not None else "saturation unknown"
    fig.suptitle(f"thrust per thruster ({sat})", fontsize=10)
    return fig


#: The matrix families of the adaptive law (eq. (11), regressors phi_k of the derivation
#: note): (title, groups 1-based, SI unit of the translational block of U_k). The unit is
#: that of wrench / phi_k: entries coupling rotation carry a further m or m^2.
ADAPTATION_FAMILIES: tuple[tuple[str, tuple[int, ...], str], ...] = (
    ("Coriolis C_1..C_6 (U_1..U_6, phi_i = v_i v)", (1, 2, 3, 4, 5, 6), "kg/m"),
    (
        "damping D_l, D_q1..D_q6 (U_7 with phi = v, U_8..U_13 with phi = |v_i| v)",
        (7, 8, 9, 10, 11, 12, 13),
        "kg/s (D_l), kg/m (D_qi)",
    ),
    ("restoring B_1, B_2 (U_14, U_15, phi = g_1, g_2)", (14, 15), "N (B_1), N m (B_2)"),
    ("inertia M and 1/2 M' (U_16 with phi = d, U_17 with phi = -v~)", (16, 17), "kg, kg/s"),
)
_LINE_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "v", "D", "P", "X")


def adaptation_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """How far the adaptive matrices are from the plant's values: ||U_k - U_k*||_F per
    group k (eq. (12), U_k* of eqs. (16)-(22)), one panel per matrix family (Coriolis,
    damping, restoring, inertia) on a log scale, in the family's SI unit; a falling curve
    is the law learning that part of the plant, a flat one a part it does not learn on
    this run.

    Parameters
    ----------
    ds : xarray.Dataset
        Needs ``u_error`` (time, group).
    manifest : dict, optional

    Returns
    -------
    matplotlib.figure.Figure
        Each group its own colour, line style and marker within its panel; groups whose
        distance is zero throughout are listed in the panel's legend, not drawn.
    """
    _require(ds, "u_error")
    t = _t(ds)
    u = _values(ds, "u_error")
    names = (
        [str(g) for g in ds["group"].values]
        if "group" in ds.coords
        else [f"U{k + 1}" for k in range(u.shape[1])]
    )
    events = _events(ds, manifest)
    families = [f for f in ADAPTATION_FAMILIES if all(k <= u.shape[1] for k in f[1])]
    covered = {k for f in families for k in f[1]}
    rest = tuple(k for k in range(1, u.shape[1] + 1) if k not in covered)
    if rest:
        families.append(("other groups", rest, "SI"))
    fig = _figure(11.0, 2.3 * len(families) + 0.9)
    axs = fig.subplots(len(families), 1, sharex=True, squeeze=False)[:, 0]
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    every = max(1, t.shape[0] // 12)  # a dozen markers per curve
    for ax, (title, groups, unit) in zip(axs, families, strict=True):
        zero = []
        drawn = 0
        for j, k in enumerate(groups):
            col = np.where(u[:, k - 1] > 0.0, u[:, k - 1], np.nan)
            label = f"U_{k} ({names[k - 1]})"
            if not np.any(np.isfinite(col)):
                zero.append(label)
                continue
            ax.plot(
                t,
                col,
                lw=1.0,
                ls=_LINE_STYLES[j % len(_LINE_STYLES)],
                color=cmap(j % 10),
                marker=_MARKERS[j % len(_MARKERS)],
                markevery=(j * every // max(1, len(groups)), every),
                ms=4,
                label=label,
            )
            drawn += 1
        if drawn:
            ax.set_yscale("log")
        if zero:
            ax.plot([], [], " ", label="zero throughout: " + ", ".join(zero))
        if ax is axs[0]:  # the events are named once, beside the first panel
            _mark_events(ax, events, float(t[0]), float(t[-1]))
        else:
            for ev in events:
                colour, _, style = _EVENT_STYLE.get(ev.kind, _DEFAULT_EVENT)
                if t[0] <= ev.time <= t[-1]:
                    ax.axvline(ev.time, color=colour, lw=1.0, ls=style, alpha=0.85)
        ax.set_ylabel(f"||U_k - U_k*||_F\n[{unit}]", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axs[-1].set_xlabel("time [s]")
    fig.suptitle(
        "distance ||U_k - U_k*||_F of each adaptive matrix from the plant's value (falling: "
        "the law learns it; flat: it does not on this run)",
        fontsize=10,
    )
    return fig


# ----------------------------------------------------------------------------------------
# all figures of a run
# ----------------------------------------------------------------------------------------

FigureFunction = Callable[[xr.Dataset, dict[str, Any] | None], Figure]

#: (name, title, function) of every figure of a run, in report order.
def _own_time(ds: xr.Dataset, name: str) -> np.ndarray:
    """The instants of a channel with its own time dimension (its first)."""
    return np.asarray(ds[ds[name].dims[0]].values, dtype=float)


#: Error-state blocks of the estimation figure and report: name, columns, unit, factor.
ESTIMATE_BLOCKS = (
    ("position", slice(0, 3), "m", 1.0),
    ("velocity", slice(3, 6), "m/s", 1.0),
    ("attitude", slice(6, 9), "deg", 180.0 / math.pi),
    ("accelerometer bias", slice(9, 12), "m/s^2", 1.0),
    ("gyro bias", slice(12, 15), "deg/h", 180.0 / math.pi * 3600.0),
)


def estimation_figure(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Figure:
    """The filter's error against the truth with its 3-sigma bounds (position, velocity,
    attitude) and the NEES with the 95 % bounds of one sample of chi-square(15)
    (docs/estimation.md, "In the closed loop")."""
    _require(ds, "est_error", "est_sigma", "est_nees")
    from scipy.stats import chi2

    t = _own_time(ds, "est_error")
    err, sig = _values(ds, "est_error"), _values(ds, "est_sigma")
    nees = _values(ds, "est_nees")
    fig = _figure(10.0, 9.0)
    axes = fig.subplots(4, 1, sharex=True)
    colours = ("C0", "C1", "C2")
    for ax, (label, cols, unit, k) in zip(axes[:3], ESTIMATE_BLOCKS[:3], strict=True):
        for j, c in zip(range(cols.start, cols.stop), colours, strict=True):
            ax.plot(t, k * err[:, j], color=c, lw=0.8, label="xyz"[j - cols.start])
            ax.plot(t, 3.0 * k * sig[:, j], color=c, lw=0.6, ls="--")
            ax.plot(t, -3.0 * k * sig[:, j], color=c, lw=0.6, ls="--")
        ax.set_ylabel(f"{label} error [{unit}]")
        ax.legend(loc="upper right", fontsize="small", ncol=3)
    lo, hi = chi2.ppf([0.025, 0.975], 15)
    axes[3].semilogy(t, nees, lw=0.6, color="C3", label="NEES")
    axes[3].axhline(15.0, color="k", lw=0.8, label="15 (its mean when consistent)")
    axes[3].axhspan(lo, hi, color="0.85", label="95 % of one chi-square(15) sample")
    axes[3].set_ylabel("NEES [-]")
    axes[3].set_xlabel("t [s]")
    axes[3].legend(loc="upper right", fontsize="small")
    axes[0].set_title("Estimate minus truth (solid) and +-3 sigma of the filter (dashed)")
    fig.tight_layout()
    return fig


FIGURES: tuple[tuple[str, str, FigureFunction], ...] = (
    ("path_3d", "Reference and actual path (cf. paper Fig. 2)", path_figure),
    ("x_pitch", "Tracking in x and pitch around the events (cf. paper Fig. 3)", x_pitch_figure),
    ("shaft_rates", "True and G3-filtered ideal shaft rates (cf. paper Fig. 4)", shaft_rate_figure),
    (
        "thrust_error",
        "Thrust error in percent of saturation (cf. paper Fig. 5)",
        thrust_error_figure,
    ),
    ("tracking_errors", "All six tracking errors", tracking_errors_figure),
    (
        "lyapunov",
        "Lyapunov function V (change since the start), cost Q and what makes V change",
        lyapunov_figure,
    ),
    ("thrust", "Thrust per thruster with saturation", thrust_figure),
    (
        "adaptation",
        "Distance of each adaptive matrix U_k from the plant's value U_k*, by matrix family: "
        "falling where the law learns the plant",
        adaptation_figure,
    ),
)


@dataclass(frozen=True)
class RunFigure:
    """One figure of a run, or the note that says why it was not drawn.

    Attributes
    ----------
    name : str
        File stem (``path_3d``, ...).
    title : str
    figure : Figure or None
    note : str
        Why ``figure`` is None (empty otherwise).
    """

    name: str
    title: str
    figure: Figure | None
    note: str = ""


def run_figures(ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> list[RunFigure]:
    """Every figure of :data:`FIGURES` for a result; a figure whose channels are missing
    becomes a :class:`RunFigure` with ``figure=None`` and the reason in ``note``.

    Parameters
    ----------
    ds : xarray.Dataset
    manifest : dict, optional

    Returns
    -------
    list of RunFigure
    """
    out = []
    extra: tuple[tuple[str, str, FigureFunction], ...] = ()
    if "est_error" in ds:  # a run with sensors and the filter
        extra = (("estimation", "The filter's estimate against the truth, and its NEES",
                  estimation_figure),)  # fmt: skip
    for name, title, func in (*FIGURES, *extra):
        try:
            out.append(RunFigure(name, title, func(ds, manifest)))
        except ChannelMissing as exc:
            out.append(RunFigure(name, title, None, f"not drawn: {exc}"))
    return out


def figure_png(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes (width and height = figure size in inches x ``dpi``)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figures(
    figures: Sequence[RunFigure],
    directory: str | Path,
    formats: Sequence[str] = FORMATS,
    *,
    dpi: int = 120,
) -> list[Path]:
    """Save the drawn figures as ``<directory>/<name>.<format>``.

    Parameters
    ----------
    figures : sequence of RunFigure
        Those with ``figure=None`` are skipped.
    directory : str or Path
        Created if needed.
    formats : sequence of {"png", "svg"}
    dpi : int
        PNG resolution [dots per inch].

    Returns
    -------
    list of Path
        The files written, in figure then format order.
    """
    fmts = [str(f).lower().lstrip(".") for f in formats]
    bad = [f for f in fmts if f not in FORMATS]
    if bad or not fmts:
        raise ConfigError(f"allowed formats: {', '.join(FORMATS)}", key="formats", value=formats)
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for rf in figures:
        if rf.figure is None:
            continue
        for fmt in dict.fromkeys(fmts):
            path = out_dir / f"{rf.name}.{fmt}"
            # no date in the SVG: the same result gives the same file
            meta = {"Date": None} if fmt == "svg" else None
            rf.figure.savefig(path, format=fmt, dpi=dpi, metadata=meta)
            written.append(path)
    return written
