"""Geodetic missions: an origin on the WGS84 ellipsoid, waypoints in latitude, longitude and
depth, and an absolute (UTC) start time (issue 21, item 5; docs/missions.md, "Geodetic
missions").

The vehicle model works in a flat, non-rotating earth frame NED (Fossen 2021, ch. 2). A
geodetic mission places that frame on the earth: its axes are north, east and down (along
the ellipsoid normal) at the origin's latitude and longitude, and its origin is the point of
the ellipsoid (geodetic height 0, taken as the sea surface) straight above the mission's
``origin``, so that ``z`` is the depth on the origin's vertical, as everywhere in auvtrack.
The mission's ``origin.depth`` is the depth of the origin point itself (its NED position is
(0, 0, depth)); the conversions below are written about that point (height ``-depth``) and
shifted by it, which is the same frame.

A waypoint given by (latitude, longitude, depth) is the point at geodetic height
``h = -depth``; its NED position is that point's, by pymap3d's ``geodetic2ned`` (WGS84,
through earth-centred earth-fixed coordinates, exact to rounding). Away from the origin the
tangent plane rises above the curved surface: a point at a constant depth lies lower in NED
by about d^2 / (2 R) at a horizontal distance d (7.8 m at 10 km), so its ``z`` is larger than
its depth. That is what is held: the waypoint's depth (its geodetic height), not its ``z``.
Between waypoints the reference is the spline in NED; docs/missions.md gives how far its
depth departs from the waypoints' (the sag of a chord, about L^2 / (8 R) for a leg of length
L at one depth).

Positions go back the same way (:func:`ned_to_geodetic`, pymap3d's ``ned2geodetic``): the
latitude, longitude and height channels of a result (:func:`geodetic_channels`).

pymap3d is the optional extra ``geo`` (``pip install 'auvtrack[geo]'``); a geodetic mission
without it is a :class:`~auvtrack.errors.ConfigError` that says so. The tests check it
against PROJ (pyproj), which this module does not use.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np

from auvtrack.errors import ConfigError

__all__ = [
    "EPOCH",
    "GeodeticOrigin",
    "geodetic_channels",
    "geodetic_to_ned",
    "iso_utc",
    "ned_to_geodetic",
    "parse_start_time",
    "pymap3d",
    "time_units",
    "unix_ns",
]

#: The Unix epoch, UTC (ROS time counts from it).
EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


def pymap3d() -> Any:
    """The pymap3d module.

    Raises
    ------
    ConfigError
        When pymap3d is not installed: the ``geo`` extra is needed.
    """
    try:
        import pymap3d as pm
    except ImportError:
        raise ConfigError(
            "a geodetic mission (origin, latitude/longitude waypoints) needs pymap3d: "
            "pip install 'auvtrack[geo]'"
        ) from None
    return pm


@dataclass(frozen=True)
class GeodeticOrigin:
    """Where a mission's NED frame is on the earth (module docstring).

    Attributes
    ----------
    latitude_deg : float
        Geodetic latitude (WGS84) [deg], in [-90, 90].
    longitude_deg : float
        Longitude [deg], in [-180, 180].
    depth : float
        Depth of the origin point [m] (its geodetic height is ``-depth``); its NED position is
        (0, 0, depth).
    """

    latitude_deg: float
    longitude_deg: float
    depth: float = 0.0

    def record(self) -> dict[str, float]:
        """As the mission file writes it (``origin`` table)."""
        return {
            "latitude": self.latitude_deg,
            "longitude": self.longitude_deg,
            "depth": self.depth,
        }


def geodetic_to_ned(
    latitude_deg: Any, longitude_deg: Any, depth: Any, origin: GeodeticOrigin
) -> np.ndarray:
    """NED positions of points given by latitude, longitude and depth (module docstring).

    Parameters
    ----------
    latitude_deg, longitude_deg : (n,) float
        Geodetic latitude and longitude, WGS84 [deg].
    depth : (n,) float
        Depth [m]: the point is at geodetic height ``-depth``.
    origin : GeodeticOrigin

    Returns
    -------
    (n, 3) float
        x north, y east, z down [m] in the mission's NED frame (z = origin.depth + the NED
        down offset from the origin point).
    """
    pm = pymap3d()
    lat = np.atleast_1d(np.asarray(latitude_deg, dtype=float))
    lon = np.atleast_1d(np.asarray(longitude_deg, dtype=float))
    h = -np.atleast_1d(np.asarray(depth, dtype=float))
    n, e, d = pm.geodetic2ned(
        lat, lon, h, origin.latitude_deg, origin.longitude_deg, -origin.depth, deg=True
    )
    return np.stack([n, e, np.asarray(d) + origin.depth], axis=-1)


def ned_to_geodetic(xyz_n: Any, origin: GeodeticOrigin) -> tuple[np.ndarray, ...]:
    """Latitude, longitude and geodetic height of NED positions (the inverse of
    :func:`geodetic_to_ned`).

    Parameters
    ----------
    xyz_n : (n, 3) float
        Positions in the mission's NED frame [m].
    origin : GeodeticOrigin

    Returns
    -------
    latitude_deg, longitude_deg : (n,) float
        WGS84 [deg]; longitude in [-180, 180].
    height : (n,) float
        Height above the WGS84 ellipsoid [m] (minus the depth).
    """
    pm = pymap3d()
    p = np.asarray(xyz_n, dtype=float).reshape(-1, 3)
    lat, lon, h = pm.ned2geodetic(
        p[:, 0],
        p[:, 1],
        p[:, 2] - origin.depth,
        origin.latitude_deg,
        origin.longitude_deg,
        -origin.depth,
        deg=True,
    )
    lon = (np.asarray(lon, dtype=float) + 180.0) % 360.0 - 180.0
    return np.asarray(lat, dtype=float), lon, np.asarray(h, dtype=float)


def parse_start_time(text: str) -> datetime:
    """A UTC instant from ISO 8601 text with a time zone (``2026-03-01T12:00:00Z``,
    ``...+01:00``).

    Raises
    ------
    ValueError
        Text that is not ISO 8601, or has no time zone (an instant needs one).
    """
    try:
        when = datetime.fromisoformat(text)
    except (TypeError, ValueError):
        raise ValueError(
            f"not an ISO 8601 date and time: {text!r}; write e.g. '2026-03-01T12:00:00Z'"
        ) from None
    if when.tzinfo is None or when.utcoffset() is None:
        raise ValueError(
            f"no time zone in {text!r}: give the instant in UTC ('...Z') or with its offset "
            "('...+01:00')"
        )
    return when.astimezone(UTC)


def iso_utc(when: datetime) -> str:
    """``when`` as ISO 8601 UTC text, ``YYYY-MM-DDTHH:MM:SS[.ffffff]Z``."""
    text = when.astimezone(UTC).replace(tzinfo=None).isoformat()
    return f"{text}Z"


def time_units(when: datetime) -> str:
    """The CF (UDUNITS) units of a time coordinate counted in seconds from ``when`` (UTC):
    ``seconds since YYYY-MM-DD HH:MM:SS[.ffffff]``."""
    return "seconds since " + when.astimezone(UTC).replace(tzinfo=None).isoformat(sep=" ")


def unix_ns(when: datetime) -> int:
    """Nanoseconds from the Unix epoch to ``when`` (exact: datetimes hold microseconds)."""
    return ((when - EPOCH) // timedelta(microseconds=1)) * 1000


#: The result channels of a geodetic mission: name -> (units, description).
GEODETIC_CHANNELS: dict[str, tuple[str, str]] = {
    "latitude": ("degrees_north", "vehicle latitude, WGS84 (from eta_n through ned2geodetic)"),
    "longitude": ("degrees_east", "vehicle longitude, WGS84 (from eta_n through ned2geodetic)"),
    "height": (
        "m",
        "vehicle height above the WGS84 ellipsoid, minus the depth (from eta_n through "
        "ned2geodetic)",
    ),
}


def geodetic_channels(eta_n: Any, origin: GeodeticOrigin) -> dict[str, np.ndarray]:
    """The data of :data:`GEODETIC_CHANNELS` for the poses ``eta_n`` (n, 6) [m, rad]."""
    eta = np.asarray(eta_n, dtype=float).reshape(-1, 6)
    lat, lon, h = ned_to_geodetic(eta[:, :3], origin)
    return {"latitude": lat, "longitude": lon, "height": h}
