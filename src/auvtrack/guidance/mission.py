"""Missions as data: waypoint files compiled to a reference path and vehicle events.

A mission file (TOML, see docs/missions.md for every key) lists waypoints with arrival times
or speeds, holds, the vehicle's motion limits and events (sample pickups, sloshing, changes of
the ocean current and of the cable force). It is validated by the pydantic models below
(unknown keys are errors) and compiled by :func:`build_mission` into a :class:`Mission`:

* the reference path eta_r(t) of the paper's tracking target (7) as a
  :class:`~auvtrack.guidance.reference.Reference` (one quintic spline between consecutive
  stops, :func:`~auvtrack.guidance.primitives.waypoint_spline`, and holds);
* the vehicle variations of the paper's case study (Section 7: "mass sampling and
  sloshing") as :class:`~auvtrack.dynamics.variations.SamplePickup` and
  :class:`~auvtrack.dynamics.variations.Sloshing` objects for
  ``vehicle.with_variations(*mission.variations())``;
* the environment changes: :class:`~auvtrack.dynamics.environment.CurrentChange` objects
  for ``current.with_changes(*mission.current_changes())`` and
  :class:`~auvtrack.dynamics.environment.WrenchLevel` objects for
  ``cable.with_changes(*mission.cable_changes())`` (the current v_c of eq. (2) and the
  cable force tau_c of eq. (1));
* the physical thruster faults (``thruster_fault`` events, docs/faults.md) as
  :class:`~auvtrack.actuators.faults.ThrusterFault` objects (:meth:`Mission.thruster_faults`),
  which the closed loop applies to the thrusters it has;
* a list of :class:`MissionEvent` records (time, kind, label) for plots.

A mission may be geodetic (:mod:`auvtrack.guidance.geodetic`): an ``origin`` (latitude,
longitude, depth) places its NED frame on the WGS84 ellipsoid, waypoints may then be given
by ``latitude``, ``longitude`` and ``depth`` (converted to NED, depth held), and a
``start_time`` (UTC) dates the mission clock's t = 0 for the result files and the ROS export.

Every cross-field problem (times that do not increase, timing faster than the limits, pitch
too close to the Euler singularity at +-90 deg, events at waypoints that do not exist) is a
:class:`~auvtrack.errors.ConfigError` that names the file, the dotted key (for example
``waypoints[3].time``) and the value. Degrees appear only in keys ending ``_deg``; the
compiled mission is in SI units and radians.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import date, datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PlainValidator

from auvtrack.actuators.faults import ThrusterFault, check_fault, check_no_conflict
from auvtrack.dynamics.environment import CURRENT_STEP_WINDOW, CurrentChange, WrenchLevel
from auvtrack.dynamics.variations import SamplePickup, Sloshing
from auvtrack.errors import ConfigError
from auvtrack.guidance.geodetic import GeodeticOrigin, geodetic_to_ned, parse_start_time
from auvtrack.guidance.primitives import hold, waypoint_spline
from auvtrack.guidance.reference import Reference, concatenate
from auvtrack.io.config import (
    Frozen,
    PathSafeName,
    read_toml,
    resolve_file,
    shipped_files,
    validate,
)

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
Vec6 = tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]


def _parse_yaw(value: Any) -> float | Literal["travel"]:
    """A yaw in degrees or the word "travel" (one validator, so errors name only the key)."""
    if value == "travel":
        return "travel"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError('yaw_deg must be a number [deg] or "travel"')
    if not math.isfinite(value):
        raise ValueError("yaw_deg must be finite")
    return float(value)


def _parse_waypoint_ref(value: Any) -> int | str:
    """A waypoint index (>= 0) or name."""
    if isinstance(value, str) and value:
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 0:
            raise ValueError("a waypoint index must be >= 0 (count from the first waypoint, 0)")
        return value
    raise ValueError("a waypoint is given by its index (integer >= 0) or its name (text)")


def _parse_start_time(value: Any) -> datetime:
    """An instant with a time zone: ISO 8601 text, or a TOML offset date-time."""
    if isinstance(value, datetime):
        if value.tzinfo is None or value.utcoffset() is None:
            raise ValueError(
                f"no time zone in {value.isoformat()}: give the instant in UTC ('...Z') or "
                "with its offset ('...+01:00')"
            )
        return parse_start_time(value.isoformat())
    if isinstance(value, date):
        raise ValueError(
            f"a date ({value.isoformat()}) is not an instant: give the date and time with its "
            "time zone, e.g. '2026-03-01T12:00:00Z'"
        )
    if not isinstance(value, str):
        raise ValueError(
            "start_time is ISO 8601 text with a time zone, e.g. '2026-03-01T12:00:00Z'"
        )
    return parse_start_time(value)


StartTime = Annotated[datetime, PlainValidator(_parse_start_time)]
YawDeg = Annotated[float | Literal["travel"], PlainValidator(_parse_yaw)]
WaypointRef = Annotated[int | str, PlainValidator(_parse_waypoint_ref)]

#: Horizontal displacement [m] below which a leg has no direction of travel.
_MIN_TRAVEL = 1e-3
#: Samples per leg when checking the compiled path against the limits.
_SAMPLES_PER_LEG = 257

# --------------------------------------------------------------------------------------
# File models
# --------------------------------------------------------------------------------------


class Limits(Frozen):
    """Motion limits of the vehicle that every leg of the compiled path must respect.

    Defaults are for a work-class ROV of about two tonnes (RexROV / SF 30k class: eight
    2 kN thrusters, about 1.9 t dry and 2.6-5.5 t with added mass per axis), chosen so that
    the paper's case-study gains (Section 7) track without saturating the thrusters.

    Attributes
    ----------
    max_speed : float
        Largest translational speed |(x', y', z')| [m/s]; default 1.0.
    max_acceleration : float
        Largest translational acceleration |(x'', y'', z'')| [m/s^2]; default 0.1.
    max_angular_rate_deg : float
        Largest Euler-angle rate |phi'|, |theta'|, |psi'| [deg/s]; default 15.
    max_angular_acceleration_deg : float
        Largest Euler-angle acceleration [deg/s^2]; default 5.
    pitch_margin_deg : float
        The pitch must stay within +-(90 - margin) deg everywhere (T(Theta) of eq. (2) is
        singular at +-90 deg); default 10.
    """

    max_speed: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    max_acceleration: float = Field(default=0.1, gt=0.0, allow_inf_nan=False)
    max_angular_rate_deg: float = Field(default=15.0, gt=0.0, allow_inf_nan=False)
    max_angular_acceleration_deg: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)
    pitch_margin_deg: float = Field(default=10.0, ge=0.0, lt=90.0)


class Origin(Frozen):
    """Where a geodetic mission's NED frame is (:mod:`auvtrack.guidance.geodetic`).

    Attributes
    ----------
    latitude : float
        Geodetic latitude, WGS84 [deg], in [-90, 90].
    longitude : float
        Longitude [deg], in [-180, 180].
    depth : float
        Depth of the origin point [m], >= 0; default 0. Its NED position is (0, 0, depth).
    """

    latitude: float = Field(ge=-90.0, le=90.0, allow_inf_nan=False)
    longitude: float = Field(ge=-180.0, le=180.0, allow_inf_nan=False)
    depth: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


#: The keys of a waypoint's position, in its two forms.
NED_KEYS = ("x", "y", "z")
GEODETIC_KEYS = ("latitude", "longitude", "depth")


class Waypoint(Frozen):
    """One waypoint: a pose, when it is reached, and whether the vehicle stops there.

    Attributes
    ----------
    name : str, optional
        Label (unique in the mission); events may refer to it.
    x, y, z : float
        Position, NED [m] (z is depth, positive down). Or, in a mission with an ``origin``,
        give ``latitude``, ``longitude`` and ``depth`` instead (not both forms).
    latitude, longitude : float
        Geodetic latitude in [-90, 90] and longitude in [-180, 180], WGS84 [deg].
    depth : float
        Depth [m]: the waypoint is at geodetic height -depth (held: its NED z is larger
        far from the origin, docs/missions.md).
    roll_deg, pitch_deg : float
        Roll and pitch [deg]; default 0.
    yaw_deg : float or "travel"
        Yaw [deg], or "travel" (default) to face the horizontal direction of travel.
    time : float, optional
        Arrival time [s] from the mission clock (the first waypoint: the start, default 0).
    speed : float, optional
        Mean speed on the leg that arrives here, chord length / leg duration [m/s].
    duration : float, optional
        Duration of the leg that arrives here [s] (after the previous waypoint's hold).
    hold : float
        Time [s] to stay at rest here after arriving; default 0. A hold makes a stop.
    stop : bool
        Come to rest here (v = a = 0) even without a hold; default False. The first and
        last waypoints are always stops.
    """

    name: str | None = None
    x: FiniteFloat | None = None
    y: FiniteFloat | None = None
    z: FiniteFloat | None = None
    latitude: float | None = Field(default=None, ge=-90.0, le=90.0, allow_inf_nan=False)
    longitude: float | None = Field(default=None, ge=-180.0, le=180.0, allow_inf_nan=False)
    depth: FiniteFloat | None = None
    roll_deg: float = Field(default=0.0, ge=-180.0, le=180.0)
    pitch_deg: float = Field(default=0.0, ge=-90.0, le=90.0)
    yaw_deg: YawDeg = "travel"
    time: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    speed: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    duration: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    hold: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    stop: bool = False


class _TimedEvent(Frozen):
    """Fields shared by every event: when it happens (one of ``time`` or ``waypoint``)."""

    label: str | None = None
    time: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    waypoint: WaypointRef | None = None
    delay: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class SampleEvent(_TimedEvent):
    """A sample taken aboard: a :class:`~auvtrack.dynamics.variations.SamplePickup`.

    Attributes
    ----------
    time : float, optional
        Instant [s] (or give ``waypoint``: the arrival there, plus ``delay`` [s]).
    mass : float
        Sample mass [kg], > 0.
    position : (3,) float
        Where it is stowed, body frame FRD relative to the body origin [m].
    volume : float
        Its own displaced volume if it stays wetted [m^3]; default 0.
    """

    kind: Literal["sample"]
    mass: float = Field(gt=0.0, allow_inf_nan=False)
    position: Vec3
    volume: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class SloshEvent(_TimedEvent):
    """Sloshing of a liquid mass aboard: a :class:`~auvtrack.dynamics.variations.Sloshing`.

    Attributes
    ----------
    time, waypoint, delay
        Start (as for :class:`SampleEvent`).
    duration : float, optional
        Duration [s]; or give ``until_waypoint`` (+ ``until_delay``): it stops at that
        arrival. Rounded by the plant to a whole number of periods.
    mass : float
        Liquid mass [kg] (already part of the vehicle's mass), > 0.
    position : (3,) float
        Mean position of the liquid, body frame FRD [m].
    direction : (3,) float
        Direction of oscillation, body frame (normalised here).
    amplitude : float
        [m], > 0.
    frequency_hz : float
        [Hz], > 0.
    """

    kind: Literal["slosh"]
    duration: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    until_waypoint: WaypointRef | None = None
    until_delay: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    mass: float = Field(gt=0.0, allow_inf_nan=False)
    position: Vec3 = (0.0, 0.0, 0.0)
    direction: Vec3 = (1.0, 0.0, 0.0)
    amplitude: float = Field(gt=0.0, allow_inf_nan=False)
    frequency_hz: float = Field(gt=0.0, allow_inf_nan=False)


class CurrentEvent(_TimedEvent):
    """The ocean current changes: a :class:`~auvtrack.dynamics.environment.CurrentChange`.

    Attributes
    ----------
    time, waypoint, delay
        When the change starts (as for :class:`SampleEvent`).
    velocity : (3,) float
        The new current, NED [m/s] (x north, y east, z down), held until the next current
        event.
    ramp : float
        Duration [s] of a linear ramp from the current in force to ``velocity``; default 0
        (a step, realised over 1 us: see
        :data:`~auvtrack.dynamics.environment.CURRENT_STEP_WINDOW`).
    """

    kind: Literal["current"]
    velocity: Vec3
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class CableEvent(_TimedEvent):
    """The cable (tether) wrench changes: a :class:`~auvtrack.dynamics.environment.WrenchLevel`.

    Attributes
    ----------
    time, waypoint, delay
        When the change starts (as for :class:`SampleEvent`).
    wrench : (6,) float
        The new cable wrench tau_c, body frame FRD [N, N, N, N m, N m, N m] (forces, then
        moments about the body origin), held until the next cable event.
    ramp : float
        Duration [s] of a linear ramp from the wrench in force to ``wrench``; default 0
        (an exact step).
    """

    kind: Literal["cable"]
    wrench: Vec6
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class ThrusterFaultEvent(_TimedEvent):
    """A physical thruster fault: a :class:`~auvtrack.actuators.faults.ThrusterFault`
    (docs/faults.md). The controller is not told.

    Attributes
    ----------
    time, waypoint, delay
        When it happens (as for :class:`SampleEvent`).
    thruster : int
        Thruster index, 0-based, in the vehicle's thruster layout (checked against the
        run's thrusters when it is built).
    fault : {"off", "efficiency", "stuck", "bias", "recover"}
        ``off``: no thrust delivered (k = 0); ``efficiency``: the delivered thrust is
        ``efficiency`` times the produced one; ``stuck``: the thruster delivers ``thrust``
        whatever it is commanded; ``bias``: ``thrust`` is added to what it delivers;
        ``recover``: back to k = 1 and no offset.
    efficiency : float, optional
        The gain k in [0, 1] of an ``efficiency`` fault (required there, and only there).
    thrust : float, optional
        The offset [N] of a ``stuck`` or ``bias`` fault (required there, and only there),
        within the thruster's limit (checked against the run's thrusters).
    ramp : float
        ``efficiency`` only: the gain goes linearly from the one in force to
        ``efficiency`` over ``ramp`` seconds (fouling), >= 0, ending within the mission;
        0 (the default): a step.
    """

    kind: Literal["thruster_fault"]
    thruster: int = Field(ge=0)
    fault: Literal["off", "efficiency", "stuck", "bias", "recover"]
    efficiency: float | None = Field(default=None, ge=0.0, le=1.0, allow_inf_nan=False)
    thrust: float | None = Field(default=None, allow_inf_nan=False)
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


#: Any mission event; the ``kind`` key tells which. New kinds are new models added to this
#: union and a branch of :func:`_resolve_event`.
EventSpec = Annotated[
    SampleEvent | SloshEvent | CurrentEvent | CableEvent | ThrusterFaultEvent,
    Field(discriminator="kind"),
]
Event = SampleEvent | SloshEvent | CurrentEvent | CableEvent | ThrusterFaultEvent
#: What an event compiles to.
EventObject = SamplePickup | Sloshing | CurrentChange | WrenchLevel | ThrusterFault


class MissionSpec(Frozen):
    """A mission file, validated (see docs/missions.md).

    Attributes
    ----------
    name : str
    description : str
    vehicle : str, optional
        Name of the shipped vehicle the mission was designed for (informational).
    origin : Origin, optional
        Places the NED frame on the earth (a geodetic mission).
    start_time : datetime, optional
        The UTC instant of the mission clock's t = 0 (ISO 8601 with a time zone).
    limits : Limits
    waypoints : tuple of Waypoint, at least 2
    events : tuple of SampleEvent | SloshEvent | CurrentEvent | CableEvent | ThrusterFaultEvent
    """

    name: PathSafeName
    description: str = ""
    vehicle: str | None = None
    origin: Origin | None = None
    start_time: StartTime | None = None
    limits: Limits = Field(default_factory=Limits)
    waypoints: tuple[Waypoint, ...] = Field(min_length=2)
    events: tuple[EventSpec, ...] = ()


# --------------------------------------------------------------------------------------
# Compiled mission
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionEvent:
    """One event of a compiled mission, for plots and reports.

    Attributes
    ----------
    time : float
        Instant [s].
    kind : str
        "sample", "slosh_start", "slosh_stop", "current", "cable" or "thruster_fault"
        (more kinds may be added).
    label : str
        Human-readable label.
    key : str
        Where it came from in the file, e.g. ``events[2]``.
    waypoint : int, optional
        Index of the waypoint it is tied to, if any.
    variation : SamplePickup | Sloshing | None
        The plant variation it belongs to (None for kinds that are not variations).
    change : CurrentChange | WrenchLevel | ThrusterFault | None
        The environment change or thruster fault it belongs to (None for other kinds).
    """

    time: float
    kind: str
    label: str
    key: str
    waypoint: int | None = None
    variation: SamplePickup | Sloshing | None = None
    change: CurrentChange | WrenchLevel | ThrusterFault | None = None


def _readonly(a: np.ndarray) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class Mission:
    """A compiled mission: reference path, waypoint schedule and events (all SI, radians).

    Attributes
    ----------
    spec : MissionSpec
        The validated file.
    reference : Reference
        eta_r(t), NED [m] and Euler angles [rad] (yaw unwrapped).
    arrival_times, departure_times : (n_wp,) float
        When each waypoint is reached and left (arrival + hold) [s].
    waypoint_poses : (n_wp, 6) float
        Pose of each waypoint [m, m, m, rad, rad, rad] as compiled (travel yaw resolved and
        unwrapped).
    stops : tuple of int
        Indices of the waypoints where the path is at rest.
    events : tuple of MissionEvent
        In time order.
    source_file : str, optional
        The file it was loaded from.
    """

    spec: MissionSpec
    reference: Reference
    arrival_times: np.ndarray
    departure_times: np.ndarray
    waypoint_poses: np.ndarray
    stops: tuple[int, ...]
    events: tuple[MissionEvent, ...]
    source_file: str | None = None
    _variations: tuple[SamplePickup | Sloshing, ...] = field(default=(), repr=False)
    _current_changes: tuple[CurrentChange, ...] = field(default=(), repr=False)
    _cable_changes: tuple[WrenchLevel, ...] = field(default=(), repr=False)
    _thruster_faults: tuple[ThrusterFault, ...] = field(default=(), repr=False)
    _thruster_fault_keys: tuple[str, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        for name in ("arrival_times", "departure_times", "waypoint_poses"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def name(self) -> str:
        """The mission's name (``name`` in the file)."""
        return self.spec.name

    @property
    def description(self) -> str:
        """One-line description (``description`` in the file)."""
        return self.spec.description

    @property
    def limits(self) -> Limits:
        """The motion limits the path was checked against."""
        return self.spec.limits

    @property
    def origin(self) -> GeodeticOrigin | None:
        """Where the NED frame is on the earth (``origin`` in the file), or None."""
        o = self.spec.origin
        return None if o is None else GeodeticOrigin(o.latitude, o.longitude, o.depth)

    @property
    def start_time(self) -> datetime | None:
        """The UTC instant of t = 0 of the mission clock (``start_time``), or None."""
        return self.spec.start_time

    def geodetic_record(self) -> dict[str, Any] | None:
        """``origin`` and ``start_time`` as a result records them (None when the mission
        has neither): the scenario's ``geodetic`` entry, which the result file and the
        ROS export read."""
        from auvtrack.guidance.geodetic import iso_utc

        if self.origin is None and self.start_time is None:
            return None
        return {
            "origin": None if self.origin is None else self.origin.record(),
            "start_time": None if self.start_time is None else iso_utc(self.start_time),
        }

    @property
    def t_start(self) -> float:
        """Mission start [s] (the first waypoint's time)."""
        return self.reference.t_start

    @property
    def t_end(self) -> float:
        """Mission end [s] (arrival at the last waypoint plus its hold)."""
        return self.reference.t_end

    @property
    def duration(self) -> float:
        """t_end - t_start [s]."""
        return self.reference.duration

    @property
    def n_waypoints(self) -> int:
        """Number of waypoints."""
        return int(self.arrival_times.shape[0])

    @property
    def waypoint_names(self) -> tuple[str, ...]:
        """Each waypoint's name, or its index as text when unnamed."""
        return tuple(
            w.name if w.name is not None else str(i) for i, w in enumerate(self.spec.waypoints)
        )

    @property
    def initial_pose(self) -> np.ndarray:
        """eta_r(t_start), (6,): where the vehicle starts, at rest [m, rad]."""
        return self.reference.start_pose

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta_r, eta_r', eta_r'') at t [s], each (6,): [m, rad], per s, per s^2 (NED)."""
        return self.reference.evaluate(t)

    def evaluate_many(
        self, times: np.ndarray | Sequence[float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta_r, eta_r', eta_r'') at each of ``times`` (n,), each (n, 6)."""
        return self.reference.evaluate_many(times)

    def variations(self) -> tuple[SamplePickup | Sloshing, ...]:
        """The plant variations in time order, for ``vehicle.with_variations(*...)``."""
        return self._variations

    def current_changes(self) -> tuple[CurrentChange, ...]:
        """The ``current`` events as changes of the NED current, in time order (times
        resolved from waypoint arrivals), for ``current.with_changes(*...)``."""
        return self._current_changes

    def cable_changes(self) -> tuple[WrenchLevel, ...]:
        """The ``cable`` events as levels of the body-frame cable wrench, in time order
        (times resolved from waypoint arrivals), for ``cable.with_changes(*...)``."""
        return self._cable_changes

    def thruster_faults(self) -> tuple[ThrusterFault, ...]:
        """The ``thruster_fault`` events as physical faults, in time order (times resolved
        from waypoint arrivals), for the closed loop (docs/faults.md)."""
        return self._thruster_faults

    def thruster_fault_keys(self) -> tuple[str, ...]:
        """Where each of :meth:`thruster_faults` is in the file (``events[i]``)."""
        return self._thruster_fault_keys


# --------------------------------------------------------------------------------------
# Compilation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Context:
    file: str | None
    spec: MissionSpec
    arrival: np.ndarray
    departure: np.ndarray

    def error(
        self, problem: str, key: str, value: Any = None, *, has_value: bool | None = None
    ) -> ConfigError:
        return ConfigError(problem, file=self.file, key=key, value=value, has_value=has_value)


def _timing_key(wp: Waypoint) -> str:
    for name in ("time", "speed", "duration"):
        if getattr(wp, name) is not None:
            return name
    return "time"


def _positions(spec: MissionSpec, file: str | None) -> np.ndarray:
    """(n, 3) NED positions of the waypoints [m]: as given, or converted from latitude,
    longitude and depth at the mission's origin (depth held, :mod:`~auvtrack.guidance.geodetic`).

    Raises
    ------
    ConfigError
        A waypoint with keys of both forms, or an incomplete one; waypoints of both forms in
        one mission; geodetic waypoints without an ``origin``.
    """
    forms: list[str] = []
    for k, w in enumerate(spec.waypoints):
        ned = [key for key in NED_KEYS if getattr(w, key) is not None]
        geo = [key for key in GEODETIC_KEYS if getattr(w, key) is not None]
        if ned and geo:
            raise ConfigError(
                f"a waypoint's position is NED (x, y, z) or geodetic (latitude, longitude, "
                f"depth), not both (it has {', '.join(ned + geo)})",
                file=file,
                key=f"waypoints[{k}].{geo[0]}",
                value=getattr(w, geo[0]),
            )
        keys = GEODETIC_KEYS if geo else NED_KEYS
        missing = [key for key in keys if getattr(w, key) is None]
        if missing:
            raise ConfigError(
                f"required key is missing: a waypoint gives {', '.join(keys)}"
                + (" (or x, y, z)" if geo else " (or latitude, longitude, depth with an origin)"),
                file=file,
                key=f"waypoints[{k}].{missing[0]}",
                has_value=False,
            )
        forms.append("geodetic" if geo else "NED")
        if forms[k] != forms[0]:
            first = GEODETIC_KEYS[0] if forms[0] == "geodetic" else NED_KEYS[0]
            here = keys[0]
            raise ConfigError(
                f"waypoints mix the NED and the geodetic forms: waypoint 0 is {forms[0]} (it "
                f"gives {first}), this one {forms[k]}; give every waypoint in one form",
                file=file,
                key=f"waypoints[{k}].{here}",
                value=getattr(w, here),
            )
    if forms[0] == "NED":
        return np.array([[w.x, w.y, w.z] for w in spec.waypoints], dtype=float)
    if spec.origin is None:
        raise ConfigError(
            "geodetic waypoints need the mission's origin: add an [origin] table with "
            "latitude, longitude (and depth) where the NED frame is",
            file=file,
            key="waypoints[0].latitude",
            value=spec.waypoints[0].latitude,
        )
    o = spec.origin
    wps = spec.waypoints
    try:
        return geodetic_to_ned(
            [w.latitude for w in wps],
            [w.longitude for w in wps],
            [w.depth for w in wps],
            GeodeticOrigin(o.latitude, o.longitude, o.depth),
        )
    except ConfigError as exc:  # pymap3d not installed: say which file needs it
        raise ConfigError(exc.problem, file=file, key="waypoints[0].latitude") from None


def _resolve_times(
    spec: MissionSpec, pos: np.ndarray, file: str | None
) -> tuple[np.ndarray, np.ndarray]:
    wps = spec.waypoints
    n = len(wps)
    arr = np.zeros(n)
    dep = np.zeros(n)
    first = wps[0]
    for name in ("speed", "duration"):
        if getattr(first, name) is not None:
            raise ConfigError(
                "the first waypoint starts the mission: it takes only 'time' (default 0)",
                file=file,
                key=f"waypoints[0].{name}",
                value=getattr(first, name),
            )
    arr[0] = first.time if first.time is not None else 0.0
    dep[0] = arr[0] + first.hold
    for k in range(1, n):
        wp = wps[k]
        given = [name for name in ("time", "speed", "duration") if getattr(wp, name) is not None]
        if not given:
            raise ConfigError(
                "no timing: give exactly one of 'time' (arrival [s]), 'speed' (mean speed on "
                "the leg [m/s]) or 'duration' (leg duration [s])",
                file=file,
                key=f"waypoints[{k}].time",
                has_value=False,
            )
        if len(given) > 1:
            raise ConfigError(
                f"give exactly one of 'time', 'speed', 'duration' (got {', '.join(given)})",
                file=file,
                key=f"waypoints[{k}].{given[1]}",
                value=getattr(wp, given[1]),
            )
        p_prev, p_here = pos[k - 1], pos[k]
        if wp.time is not None:
            if not wp.time > dep[k - 1]:
                prev = wps[k - 1]
                via = f" (arrival {arr[k - 1]:g} s + hold {prev.hold:g} s)" if prev.hold > 0 else ""
                raise ConfigError(
                    f"arrival time must be after the departure from waypoint {k - 1} at "
                    f"{dep[k - 1]:g} s{via}: times must increase",
                    file=file,
                    key=f"waypoints[{k}].time",
                    value=wp.time,
                )
            arr[k] = wp.time
        elif wp.duration is not None:
            arr[k] = dep[k - 1] + wp.duration
        else:
            assert wp.speed is not None
            chord = float(np.linalg.norm(p_here - p_prev))
            if chord < _MIN_TRAVEL:
                raise ConfigError(
                    f"the leg from waypoint {k - 1} has no translation ({chord:.3g} m): a "
                    "speed cannot time it; give 'time' or 'duration'",
                    file=file,
                    key=f"waypoints[{k}].speed",
                    value=wp.speed,
                )
            arr[k] = dep[k - 1] + chord / wp.speed
        dep[k] = arr[k] + wp.hold
    return arr, dep


def _bearing(d: np.ndarray) -> float | None:
    return math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > _MIN_TRAVEL else None


def _resolve_poses(
    spec: MissionSpec, pos: np.ndarray, stops: set[int], file: str | None
) -> np.ndarray:
    """Poses (n, 6) in radians, travel yaw resolved, yaw unwrapped along the waypoints."""
    wps = spec.waypoints
    n = len(wps)
    limit = 90.0 - spec.limits.pitch_margin_deg
    poses = np.zeros((n, 6))
    poses[:, :3] = pos
    for k, w in enumerate(wps):
        if abs(w.pitch_deg) > limit:
            raise ConfigError(
                f"|pitch| must be at most 90 - limits.pitch_margin_deg = {limit:g} deg (Euler "
                "angles are singular at +-90 deg)",
                file=file,
                key=f"waypoints[{k}].pitch_deg",
                value=w.pitch_deg,
            )
        poses[k, 3] = math.radians(w.roll_deg)
        poses[k, 4] = math.radians(w.pitch_deg)

    def ahead(k: int) -> float | None:
        for j in range(k, n - 1):
            b = _bearing(pos[j + 1] - pos[j])
            if b is not None:
                return b
        return None

    prev: float | None = None
    for k, w in enumerate(wps):
        if w.yaw_deg != "travel":
            yaw = math.radians(float(w.yaw_deg))
        else:
            cand = None
            if k not in stops:
                cand = _bearing(pos[k + 1] - pos[k - 1])
            if cand is None and k > 0:
                cand = _bearing(pos[k] - pos[k - 1])
            if cand is None:
                cand = ahead(k)
            if cand is None:
                cand = prev if prev is not None else 0.0
            yaw = cand
        if prev is not None:
            yaw = prev + math.remainder(yaw - prev, 2.0 * math.pi)
        poses[k, 5] = yaw
        prev = yaw
    return poses


def _build_path(
    arr: np.ndarray, dep: np.ndarray, poses: np.ndarray, stops: list[int], holds: np.ndarray
) -> Reference:
    pieces: list[Reference] = []
    if holds[0] > 0.0:
        pieces.append(hold(poses[0], holds[0], t_start=arr[0]))
    for a, b in itertools.pairwise(stops):
        knots = np.concatenate([[dep[a]], arr[a + 1 : b + 1]])
        pieces.append(waypoint_spline(knots, poses[a : b + 1]))
        if holds[b] > 0.0:
            pieces.append(hold(poses[b], holds[b], t_start=arr[b]))
    return concatenate(pieces, tol=1e-7)


def _check_limits(ctx: _Context, ref: Reference) -> None:
    """Every leg of the compiled path against ``limits``; errors name the arriving waypoint."""
    lim = ctx.spec.limits
    pitch_max = math.radians(90.0 - lim.pitch_margin_deg)
    for k in range(1, len(ctx.spec.waypoints)):
        t0, t1 = float(ctx.departure[k - 1]), float(ctx.arrival[k])
        ts = np.linspace(t0, t1, _SAMPLES_PER_LEG)
        d = ref.derivatives_many(ts)
        leg = f"on the leg from waypoint {k - 1} to waypoint {k} (t = {t0:g} to {t1:g} s)"
        wp = ctx.spec.waypoints[k]
        tkey = _timing_key(wp)
        key = f"waypoints[{k}].{tkey}"
        value = getattr(wp, tkey)
        t_leg = t1 - t0
        pitch = float(np.max(np.abs(d[:, 0, 4])))
        if pitch > pitch_max * (1.0 + 1e-12):
            raise ctx.error(
                f"pitch reaches {math.degrees(pitch):.4g} deg {leg}; allowed |pitch| <= "
                f"90 - limits.pitch_margin_deg = {90.0 - lim.pitch_margin_deg:g} deg",
                f"waypoints[{k}].pitch_deg",
                wp.pitch_deg,
            )
        # peaks in the units of the limits (degrees for the angular ones)
        checks = (
            (
                "speed",
                float(np.max(np.linalg.norm(d[:, 1, :3], axis=1))),
                lim.max_speed,
                "limits.max_speed",
                "m/s",
                1,
            ),
            (
                "acceleration",
                float(np.max(np.linalg.norm(d[:, 2, :3], axis=1))),
                lim.max_acceleration,
                "limits.max_acceleration",
                "m/s^2",
                2,
            ),
            (
                "angular rate",
                math.degrees(float(np.max(np.abs(d[:, 1, 3:])))),
                lim.max_angular_rate_deg,
                "limits.max_angular_rate_deg",
                "deg/s",
                1,
            ),
            (
                "angular acceleration",
                math.degrees(float(np.max(np.abs(d[:, 2, 3:])))),
                lim.max_angular_acceleration_deg,
                "limits.max_angular_acceleration_deg",
                "deg/s^2",
                2,
            ),
        )
        for what, peak, allowed, name, unit, order in checks:
            if peak > allowed * (1.0 + 1e-9):
                # rates scale as 1/T, accelerations as 1/T^2 when a leg is stretched in time
                needed = t_leg * (peak / allowed) ** (1.0 / order)
                raise ctx.error(
                    f"timing unreachable: peak {what} {peak:.4g} {unit} {leg} exceeds "
                    f"{name} = {allowed:g} {unit}; the leg needs about {needed:.4g} s instead "
                    f"of {t_leg:.4g} s",
                    key,
                    value,
                )


def _waypoint_index(ctx: _Context, ref: int | str, key: str) -> int:
    wps = ctx.spec.waypoints
    n = len(wps)
    if isinstance(ref, str):
        names = [w.name for w in wps]
        if ref not in names:
            known = ", ".join(repr(x) for x in names if x is not None) or "none"
            raise ctx.error(f"no waypoint is named {ref!r} (names: {known})", key, ref)
        return names.index(ref)
    if not 0 <= ref < n:
        raise ctx.error(
            f"waypoint {ref} does not exist: the mission has {n} waypoints (indices 0 to {n - 1})",
            key,
            ref,
        )
    return int(ref)


def _event_time(ctx: _Context, ev: _TimedEvent, key: str) -> tuple[float, int | None, str]:
    """(instant [s], waypoint index or None, the key that sets the instant)."""
    if (ev.time is None) == (ev.waypoint is None):
        raise ctx.error(
            "give exactly one of 'time' [s] or 'waypoint' (index or name; the event happens "
            "at the arrival there plus 'delay')",
            f"{key}.time",
            ev.time,
            has_value=ev.time is not None,
        )
    if ev.time is not None:
        if ev.delay != 0.0:
            raise ctx.error("'delay' applies only with 'waypoint'", f"{key}.delay", ev.delay)
        t, wp, tkey = ev.time, None, f"{key}.time"
    else:
        assert ev.waypoint is not None
        wp = _waypoint_index(ctx, ev.waypoint, f"{key}.waypoint")
        t = float(ctx.arrival[wp]) + ev.delay
        tkey = f"{key}.delay" if ev.delay > 0 else f"{key}.waypoint"
    t_start, t_end = float(ctx.arrival[0]), float(ctx.departure[-1])
    if not t_start <= t <= t_end:
        raise ctx.error(
            f"event at t = {t:g} s lies outside the mission [{t_start:g}, {t_end:g}] s",
            tkey,
            getattr(ev, tkey.rsplit(".", 1)[1]),
        )
    return t, wp, tkey


def _change_ends(ctx: _Context, t: float, ramp: float, what: str, key: str) -> None:
    t_end = float(ctx.departure[-1])
    if t + ramp > t_end:
        raise ctx.error(
            f"the {what} ramp ends at {t + ramp:g} s (start {t:g} s + ramp {ramp:g} s), after "
            f"the end of the mission ({t_end:g} s)",
            f"{key}.ramp",
            ramp,
        )


def _resolve_event(
    ctx: _Context, ev: Event, key: str
) -> tuple[list[MissionEvent], EventObject, str]:
    """The records, the compiled object and the key that sets the instant of one event."""
    t, wp, tkey = _event_time(ctx, ev, key)
    if isinstance(ev, ThrusterFaultEvent):
        fault = ThrusterFault(
            time=t,
            thruster=ev.thruster,
            kind=ev.fault,
            efficiency=ev.efficiency,
            thrust=ev.thrust,
            ramp=ev.ramp,
        )
        check_fault(fault, key, ctx.file)
        if fault.ramp > 0.0:
            _change_ends(ctx, t, fault.ramp, "efficiency", key)
        label = ev.label or fault.describe()
        return [MissionEvent(t, "thruster_fault", label, key, wp, change=fault)], fault, tkey
    if isinstance(ev, CurrentEvent):
        _change_ends(ctx, t, ev.ramp, "current", key)
        cur = CurrentChange(time=t, velocity=ev.velocity, ramp=ev.ramp)
        vel = ", ".join(f"{v:g}" for v in ev.velocity)
        label = ev.label or f"current ({vel}) m/s"
        return [MissionEvent(t, "current", label, key, wp, change=cur)], cur, tkey
    if isinstance(ev, CableEvent):
        _change_ends(ctx, t, ev.ramp, "cable", key)
        lv = WrenchLevel(time=t, value=ev.wrench, ramp=ev.ramp)
        label = ev.label or f"cable force ({', '.join(f'{v:g}' for v in ev.wrench[:3])}) N"
        return [MissionEvent(t, "cable", label, key, wp, change=lv)], lv, tkey
    if isinstance(ev, SampleEvent):
        pickup = SamplePickup(time=t, mass=ev.mass, position=ev.position, volume=ev.volume)
        label = ev.label or f"sample {ev.mass:g} kg"
        return [MissionEvent(t, "sample", label, key, wp, pickup)], pickup, tkey
    # sloshing
    if (ev.duration is None) == (ev.until_waypoint is None):
        raise ctx.error(
            "give exactly one of 'duration' [s] or 'until_waypoint' (index or name)",
            f"{key}.duration",
            ev.duration,
            has_value=ev.duration is not None,
        )
    if ev.duration is not None:
        if ev.until_delay != 0.0:
            raise ctx.error(
                "'until_delay' applies only with 'until_waypoint'",
                f"{key}.until_delay",
                ev.until_delay,
            )
        stop, skey = t + ev.duration, f"{key}.duration"
        wp_stop: int | None = None
    else:
        assert ev.until_waypoint is not None
        wp_stop = _waypoint_index(ctx, ev.until_waypoint, f"{key}.until_waypoint")
        stop = float(ctx.arrival[wp_stop]) + ev.until_delay
        skey = f"{key}.until_waypoint"
    if not stop > t:
        raise ctx.error(
            f"sloshing must stop after it starts (start {t:g} s, stop {stop:g} s)",
            skey,
            getattr(ev, skey.rsplit(".", 1)[1]),
        )
    if stop > float(ctx.departure[-1]):
        raise ctx.error(
            f"sloshing stops at {stop:g} s, after the end of the mission "
            f"({float(ctx.departure[-1]):g} s)",
            skey,
            getattr(ev, skey.rsplit(".", 1)[1]),
        )
    direction = np.asarray(ev.direction, dtype=float)
    norm = float(np.linalg.norm(direction))
    if norm == 0.0:
        raise ctx.error("direction must be a non-zero vector", f"{key}.direction", ev.direction)
    unit = direction / norm
    slosh = Sloshing(
        start=t,
        stop=stop,
        mass=ev.mass,
        position=ev.position,
        direction=(float(unit[0]), float(unit[1]), float(unit[2])),
        amplitude=ev.amplitude,
        frequency_hz=ev.frequency_hz,
    )
    if slosh.effective_stop > float(ctx.departure[-1]):
        raise ctx.error(
            f"sloshing stops at {slosh.effective_stop:.6g} s (stop {stop:g} s rounded to a whole "
            f"number of periods of {1.0 / ev.frequency_hz:g} s, so that the liquid comes to rest "
            f"at its mean position), after the end of the mission "
            f"({float(ctx.departure[-1]):g} s)",
            skey,
            getattr(ev, skey.rsplit(".", 1)[1]),
        )
    label = ev.label or f"sloshing {ev.mass:g} kg"
    records = [
        MissionEvent(t, "slosh_start", label, key, wp, slosh),
        MissionEvent(slosh.effective_stop, "slosh_stop", f"{label} (end)", key, wp_stop, slosh),
    ]
    return records, slosh, tkey


def _check_no_overlap(
    ctx: _Context, items: list[tuple[float, int, CurrentChange | WrenchLevel, str]], what: str
) -> None:
    """Changes of one kind (sorted by time) must not share an instant or overlap."""
    for (_, i0, prev, _), (t, i, _, tkey) in itertools.pairwise(items):
        end = prev.end
        if not (t > prev.time and t >= end):
            step = ""
            if isinstance(prev, CurrentChange) and prev.ramp == 0.0:
                step = f" (a step of the current lasts {CURRENT_STEP_WINDOW:g} s)"
            raise ctx.error(
                f"this {what} change starts at {t:g} s, before the {what} change of "
                f"events[{i0}] (from {prev.time:g} s) has ended at {end:.9g} s{step}: {what} "
                "changes must not overlap",
                tkey,
                getattr(ctx.spec.events[i], tkey.rsplit(".", 1)[1]),
            )


def build_mission(spec: MissionSpec, *, file: str | Path | None = None) -> Mission:
    """Compile a validated mission file into a :class:`Mission`.

    Parameters
    ----------
    spec : MissionSpec
        The validated file.
    file : str or Path, optional
        Where it came from (named in errors).

    Raises
    ------
    ConfigError
        For times that do not increase, missing or doubled timing keys, legs faster than
        ``limits`` (speed, acceleration, angular rate and acceleration, checked on the
        compiled path), pitch beyond +-(90 - pitch_margin_deg), duplicate waypoint names,
        events at waypoints that do not exist or outside the mission, current or cable ramps
        that end after the mission or overlap the previous change of their kind, an unknown
        vehicle.
        The key names the waypoint or event and the field, e.g. ``waypoints[3].time``.
    """
    fname = None if file is None else str(file)
    if spec.vehicle is not None:
        from auvtrack.dynamics.vehicle import shipped_vehicles

        known = shipped_vehicles()
        if spec.vehicle not in known:
            raise ConfigError(
                f"unknown vehicle; shipped vehicles are {', '.join(known)}",
                file=fname,
                key="vehicle",
                value=spec.vehicle,
            )
    seen: dict[str, int] = {}
    for k, w in enumerate(spec.waypoints):
        if w.name is not None:
            if w.name in seen:
                raise ConfigError(
                    f"waypoint names must be unique ({w.name!r} is also waypoint {seen[w.name]})",
                    file=fname,
                    key=f"waypoints[{k}].name",
                    value=w.name,
                )
            seen[w.name] = k
    pos = _positions(spec, fname)
    arr, dep = _resolve_times(spec, pos, fname)
    n = len(spec.waypoints)
    stop_set = {0, n - 1} | {k for k, w in enumerate(spec.waypoints) if w.stop or w.hold > 0.0}
    poses = _resolve_poses(spec, pos, stop_set, fname)
    stops = sorted(stop_set)
    holds = np.array([w.hold for w in spec.waypoints])
    ref = _build_path(arr, dep, poses, stops, holds)
    ctx = _Context(fname, spec, arr, dep)
    _check_limits(ctx, ref)
    records: list[MissionEvent] = []
    variations: list[tuple[float, int, SamplePickup | Sloshing]] = []
    currents: list[tuple[float, int, CurrentChange | WrenchLevel, str]] = []
    cables: list[tuple[float, int, CurrentChange | WrenchLevel, str]] = []
    faults: list[tuple[float, int, ThrusterFault, str]] = []
    for i, ev in enumerate(spec.events):
        recs, obj, tkey = _resolve_event(ctx, ev, f"events[{i}]")
        records += recs
        t = recs[0].time
        if isinstance(obj, CurrentChange):
            currents.append((t, i, obj, tkey))
        elif isinstance(obj, WrenchLevel):
            cables.append((t, i, obj, tkey))
        elif isinstance(obj, ThrusterFault):
            faults.append((t, i, obj, f"events[{i}]"))
        else:
            variations.append((t, i, obj))
    records.sort(key=lambda r: r.time)
    variations.sort(key=lambda item: (item[0], item[1]))
    currents.sort(key=lambda item: (item[0], item[1]))
    cables.sort(key=lambda item: (item[0], item[1]))
    _check_no_overlap(ctx, currents, "current")
    _check_no_overlap(ctx, cables, "cable")
    faults.sort(key=lambda item: (item[0], item[1]))
    check_no_conflict([f for _, _, f, _ in faults], [k for *_, k in faults], [fname] * len(faults))
    return Mission(
        spec=spec,
        reference=ref,
        arrival_times=arr,
        departure_times=dep,
        waypoint_poses=poses,
        stops=tuple(stops),
        events=tuple(records),
        source_file=fname,
        _variations=tuple(v for _, _, v in variations),
        _current_changes=tuple(c for _, _, c, _ in currents if isinstance(c, CurrentChange)),
        _cable_changes=tuple(c for _, _, c, _ in cables if isinstance(c, WrenchLevel)),
        _thruster_faults=tuple(f for _, _, f, _ in faults),
        _thruster_fault_keys=tuple(k for *_, k in faults),
    )


def parse_mission(data: dict[str, Any], *, file: str | Path | None = None) -> Mission:
    """Validate a mission given as a dict (a parsed TOML file) and compile it.

    Raises
    ------
    ConfigError
        On any problem, naming ``file``, the dotted key and the value.
    """
    return build_mission(validate(MissionSpec, data, file=file), file=file)


def shipped_missions() -> dict[str, Path]:
    """Names and files of the missions shipped with the package ({name: path})."""
    return shipped_files("missions")


def load_mission(name_or_path: str | Path) -> Mission:
    """Load a shipped mission by name (``sampling``, ``excitation``) or a mission file by path.

    Raises
    ------
    ConfigError
        If the name is unknown, the file is missing or not TOML, or anything in it is invalid;
        the message names the file, the key and the value.
    """
    path = resolve_file(name_or_path, "missions", "mission")
    return parse_mission(read_toml(path), file=path)
