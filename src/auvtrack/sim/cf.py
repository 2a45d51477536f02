"""How a result file follows the CF conventions (CF-1.10): the names, units and attributes
of its variables, and how a channel maps onto them (docs/results.md).

A channel of :class:`auvtrack.sim.result.SimulationResult` keeps the units it has in memory
(``"rad/s"``, one unit per component for a pose: ``"m,m,m,rad,rad,rad"``); in the file its
units are written in UDUNITS form (:func:`udunits`: ``"rad s-1"``). A channel whose
components carry different units (a pose, a twist, a wrench), or whose components have CF
standard names of their own (the vehicle's depth and attitude, the current's north and east
velocity), cannot be one CF variable: it is written as one variable per component
(``eta_n_x`` ... ``eta_n_psi``), and :func:`auvtrack.sim.result.load_result` stacks them
into the channel again. Every channel variable carries what rebuilds the channel exactly:
``auvtrack_channel`` (its name), ``auvtrack_units`` (its units as in memory),
``description``, ``auvtrack_dims`` (its dimensions after time) and, for a component,
``auvtrack_component`` (the component's label).

Standard names are those of the CF standard-name table (version 93, as packaged with
compliance-checker 6.1) whose definition the quantity meets, sign convention included;
where none does (body-frame velocities: the table's surge/sway/heave and roll/pitch/yaw
rates are rates of a displacement or of a rotation about the local vertical and
horizontal axes, not body-axis rates relative to the water) there is only a ``long_name``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

#: The conventions a result file follows (its ``Conventions`` attribute).
CONVENTIONS = "CF-1.10"

#: The time origin of a result file whose mission has no absolute start time: the run's
#: start, t = 0, is put at this instant. A mission with a ``start_time`` (UTC; issue 21,
#: item 5) gives its own (:func:`time_units`).
TIME_EPOCH = "1970-01-01 00:00:00"
TIME_UNITS = f"seconds since {TIME_EPOCH}"
CALENDAR = "standard"

#: The paper whose controller the runs use (the file's ``references``).
REFERENCES = (
    'Jordán and Bustamante, "A Totally Stable Adaptive Control for Path Tracking of '
    'Time-Varying Autonomous Underwater Vehicles", IFAC 2007'
)

#: The comment of a file whose mission has a start time (:func:`global_attributes`).
COMMENT_DATED = (
    "Simulated run of an underwater vehicle (6-DOF Fossen model, NED frame: x north, y "
    "east, z down = depth; body frame FRD; Euler angles zyx). Time is the mission clock, "
    "from the mission's start_time (UTC) at t = 0. A channel whose components carry "
    "different units is stored as one variable per component; auvtrack.load_result "
    "rebuilds it (attributes auvtrack_*). See docs/results.md."
)

COMMENT = (
    "Simulated run of an underwater vehicle (6-DOF Fossen model, NED frame: x north, y "
    "east, z down = depth; body frame FRD; Euler angles zyx). Time is the time since the "
    "start of the run, put at the epoch " + TIME_EPOCH + " because the run has no absolute "
    "start time. A channel whose components carry different units is stored as one variable "
    "per component; auvtrack.load_result rebuilds it (attributes auvtrack_*). See "
    "docs/results.md."
)

#: Global attributes of the CF conventions (:func:`global_attributes`); a result's own
#: attributes (status, scenario, solver, ...) are kept beside them.
CF_GLOBALS = ("Conventions", "source", "history", "references", "comment")

#: Words for the components of the standard dimensions (the long_name of a component).
COMPONENT_WORDS: dict[str, dict[str, str]] = {
    "pose": {
        "x": "north position x",
        "y": "east position y",
        "z": "down position z (depth)",
        "phi": "roll angle phi",
        "theta": "pitch angle theta",
        "psi": "yaw angle psi",
    },
    "twist": {
        "u": "surge velocity u",
        "v": "sway velocity v",
        "w": "heave velocity w",
        "p": "roll rate p",
        "q": "pitch rate q",
        "r": "yaw rate r",
    },
    "wrench": {
        "X": "surge force X",
        "Y": "sway force Y",
        "Z": "heave force Z",
        "K": "roll moment K",
        "M": "pitch moment M",
        "N": "yaw moment N",
    },
}

#: Standard names of channel components, (channel, component label) -> name: only where
#: the table's definition (sign convention included) is the quantity's.
#:
#: - eta_n z: NED z is depth (docs/missions.md: "z = depth, positive down"); the table's
#:   ``depth``: "the vertical distance below the surface".
#: - eta_n phi, theta, psi: zyx Euler angles of FRD body axes (Fossen 2021, ch. 2): phi > 0
#:   lowers the starboard side, theta > 0 raises the bow, psi > 0 turns the bow to
#:   starboard (clockwise seen from above): the table's ``platform_roll_starboard_down``,
#:   ``platform_pitch_fore_up``, ``platform_yaw_fore_starboard``.
#: - vc_n x, y: the current's velocity along north and east (NED):
#:   ``northward_sea_water_velocity``, ``eastward_sea_water_velocity`` (the table has no
#:   downward one; ``upward_sea_water_velocity`` has the opposite sign).
#: Standard names of channels written whole (one variable): the geodetic position of a
#: geodetic mission's run (:mod:`auvtrack.guidance.geodetic`), WGS84.
CHANNEL_STANDARD_NAMES: dict[str, str] = {
    "latitude": "latitude",
    "longitude": "longitude",
    "height": "height_above_reference_ellipsoid",
}

STANDARD_NAMES: dict[tuple[str, str], str] = {
    ("eta_n", "z"): "depth",
    ("eta_n", "phi"): "platform_roll_starboard_down",
    ("eta_n", "theta"): "platform_pitch_fore_up",
    ("eta_n", "psi"): "platform_yaw_fore_starboard",
    ("vc_n", "x"): "northward_sea_water_velocity",
    ("vc_n", "y"): "eastward_sea_water_velocity",
}

#: Units a channel may carry that no UDUNITS string describes: ``""`` (not known: what a
#: Python controller reports) and ``"SI"`` (each entry in its own SI unit: the matrices U_k
#: of eq. (12) and their norms). Their variables have no ``units`` attribute.
UNDESCRIBED_UNITS = frozenset({"", "SI"})

_FACTOR = re.compile(r"^([A-Za-z]+|1)(?:\^?(-?\d+))?$")


def udunits(units: str) -> str | None:
    """A unit as auvtrack writes it, in UDUNITS form (what CF's ``units`` attribute takes).

    Products are separated by spaces, a quotient's denominator becomes negative powers
    (``"rad/s"`` -> ``"rad s-1"``, ``"m/s^2"`` -> ``"m s-2"``), ``"-"`` and ``"1"`` are
    ``"1"`` (dimensionless), ``"%"`` is ``"percent"``. None for the units no UDUNITS string
    describes (:data:`UNDESCRIBED_UNITS`).

    Raises
    ------
    ValueError
        For a unit this function cannot read (one unit of one component: no commas).
    """
    text = units.strip()
    if text in UNDESCRIBED_UNITS:
        return None
    if text in ("-", "1"):
        return "1"
    if text == "%":
        return "percent"
    if text in ("degrees_north", "degrees_east"):
        return text
    parts = text.split("/")
    if len(parts) > 2 or not all(p.strip() for p in parts):
        raise ValueError(f"unit {units!r}: at most one '/', with factors on both sides")
    out: list[str] = []
    for sign, part in zip((1, -1), parts, strict=False):
        for factor in part.split():
            m = _FACTOR.match(factor)
            if m is None:
                raise ValueError(f"unit {units!r}: cannot read the factor {factor!r}")
            power = sign * int(m.group(2) or 1)
            if m.group(1) == "1":
                continue
            out.append(m.group(1) if power == 1 else f"{m.group(1)}{power}")
    return " ".join(out) or "1"


def variable_name(channel: str) -> str:
    """The netCDF name of a channel: CF's letters, digits and underscores, starting with a
    letter (CF-1.10 section 2.3); ``ctrl.e_int`` -> ``ctrl_e_int``."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", channel)
    return name if name[:1].isalpha() else f"c_{name}"


def time_units(start_time: str | None = None) -> str:
    """The ``units`` of a time coordinate: seconds since the mission's ``start_time``
    (ISO 8601 UTC text, ``2026-03-01T12:00:00Z``: the instant of t = 0), or since
    :data:`TIME_EPOCH` when it has none."""
    if start_time is None:
        return TIME_UNITS
    return "seconds since " + start_time.removesuffix("Z").replace("T", " ")


def start_time_of(scenario: Mapping[str, Any] | None) -> str | None:
    """The mission's start time (ISO 8601 UTC) a result's scenario records (its
    ``geodetic`` entry, :meth:`auvtrack.guidance.mission.Mission.geodetic_record`), or None."""
    geo = (scenario or {}).get("geodetic") or {}
    value = geo.get("start_time")
    return None if value is None else str(value)


def time_attributes(channel: str | None = None, start_time: str | None = None) -> dict[str, Any]:
    """The attributes of a time coordinate: the result's, or a channel's own instants;
    ``start_time``: the mission's (ISO 8601 UTC), the instant of t = 0."""
    whose = "" if channel is None else f" of channel {channel}"
    since = "the start of the run" if start_time is None else f"the mission's start {start_time}"
    return {
        "standard_name": "time",
        "long_name": f"time since {since}{whose}",
        "units": time_units(start_time),
        "calendar": CALENDAR,
        "axis": "T",
    }


def label_name(dim: str) -> str:
    """The name of the string variable that labels a dimension's components: an auxiliary
    coordinate (CF-1.10 section 6.1, labels), named apart from its dimension since CF's
    coordinate variables (named as their dimension) are numeric and monotonic."""
    return f"{dim}_label"


def label_attributes(dim: str) -> dict[str, Any]:
    """The attributes of the string coordinate that labels a dimension's components."""
    return {"long_name": f"component labels of dimension {dim}"}


@dataclass(frozen=True)
class FileVariable:
    """One variable of a channel in the file.

    Attributes
    ----------
    name : str
        Its netCDF name.
    channel : str
        The channel it stores (whole, or one component).
    component : int or None
        Index of the component along the channel's last dimension; None: the whole channel.
    dims : tuple of str
        Its dimensions after the time dimension.
    attrs : dict
        Its attributes (CF's and those that rebuild the channel).
    """

    name: str
    channel: str
    component: int | None
    dims: tuple[str, ...]
    attrs: dict[str, Any] = field(default_factory=dict)


def channel_variables(
    channel: str,
    units: str,
    dims: tuple[str, ...],
    description: str,
    labels: Mapping[str, Sequence[str]],
) -> list[FileVariable]:
    """The file variables of one channel (module docstring).

    Parameters
    ----------
    channel : str
        The channel's name.
    units : str
        Its units as in memory: one unit, or one per component of its last dimension
        separated by commas.
    dims : tuple of str
        Its dimensions after time.
    description : str
    labels : mapping of str to sequence of str
        Component labels of each dimension.

    Raises
    ------
    ValueError
        Units per component whose count is not the size of the last dimension, or a unit
        :func:`udunits` cannot read.
    """
    per = [u.strip() for u in units.split(",")]
    base = variable_name(channel)
    own = {
        "description": description,
        "auvtrack_channel": channel,
        "auvtrack_units": units,
        "auvtrack_dims": " ".join(dims),
    }
    last = list(labels[dims[-1]]) if dims else []
    named = {
        i: STANDARD_NAMES[(channel, lab)]
        for i, lab in enumerate(last)
        if (channel, lab) in STANDARD_NAMES
    }
    if len(per) > 1 and (not dims or len(per) != len(last)):
        raise ValueError(
            f"channel {channel!r}: {len(per)} units {units!r} for its last dimension "
            f"{dims[-1] if dims else '(none)'} of {len(last)} components"
        )
    if len(set(per)) == 1 and not named:
        attrs: dict[str, Any] = {"long_name": description or channel}
        cf_units = udunits(per[0])
        if cf_units is not None:
            attrs["units"] = cf_units
        if not dims and channel in CHANNEL_STANDARD_NAMES:
            attrs["standard_name"] = CHANNEL_STANDARD_NAMES[channel]
        return [FileVariable(base, channel, None, dims, {**attrs, **own})]
    words = COMPONENT_WORDS.get(dims[-1], {})
    out = []
    for i, lab in enumerate(last):
        unit = per[i] if len(per) > 1 else per[0]
        attrs = {"long_name": f"{description or channel}: {words.get(lab, lab)}"}
        cf_units = udunits(unit)
        if cf_units is not None:
            attrs["units"] = cf_units
        if i in named:
            attrs["standard_name"] = named[i]
        if named.get(i) == "depth":
            attrs["positive"] = "down"
        out.append(
            FileVariable(
                f"{base}_{variable_name(lab)}",
                channel,
                i,
                dims[:-1],
                {**attrs, **own, "auvtrack_component": lab},
            )
        )
    return out


def global_attributes(
    version: str, integrator: str, history: str, start_time: str | None = None
) -> dict[str, Any]:
    """The CF global attributes of a result file (:data:`CF_GLOBALS`); ``start_time``: the
    mission's, when it has one (the comment then says the time is from it)."""
    source = f"auvtrack {version} simulation"
    if integrator:
        source += f"; integrator: {integrator}"
    return {
        "Conventions": CONVENTIONS,
        "source": source,
        "history": history,
        "references": REFERENCES,
        "comment": COMMENT if start_time is None else COMMENT_DATED,
    }
