"""Geodetic missions (issue 21, item 5; auvtrack.guidance.geodetic, docs/missions.md).

The oracle is PROJ (pyproj), which the implementation (pymap3d) does not use: a WGS84
geodetic -> geocentric (ECEF) transform by PROJ (EPSG:4979 -> EPSG:4978), and the ECEF ->
NED rotation at the origin written here (Fossen 2021, eq. 2.91: the rows of R_ne are the
north, east and down unit vectors). Positions to 1 mm, with the origin at 78 N and waypoints
tens of kilometres away.
"""

from __future__ import annotations

import math
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pyproj")
pytest.importorskip("pymap3d")

import pyproj

from auvtrack.errors import ConfigError
from auvtrack.guidance.geodetic import (
    GeodeticOrigin,
    geodetic_to_ned,
    iso_utc,
    ned_to_geodetic,
    time_units,
    unix_ns,
)
from auvtrack.guidance.mission import load_mission, parse_mission

#: WGS84 (for the radii of curvature of the closed-form estimates).
A_WGS84 = 6378137.0
F_WGS84 = 1.0 / 298.257223563
E2 = F_WGS84 * (2.0 - F_WGS84)

ORIGIN = {"latitude": 78.2, "longitude": 15.6, "depth": 12.0}
#: Waypoints tens of km from the origin (up to ~45 km north, ~40 km east and west).
POINTS = [
    (78.2, 15.6, 12.0),
    (78.3, 15.6, 40.0),
    (78.6, 15.6, 40.0),
    (78.6, 17.0, 80.0),
    (78.4, 17.4, 80.0),
    (78.0, 13.9, 5.0),
]
TO_ECEF = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
TO_GEODETIC = pyproj.Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)


def r_ne(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rows: north, east, down unit vectors at (lat, lon) in ECEF (ECEF -> NED)."""
    p, lam = math.radians(lat_deg), math.radians(lon_deg)
    sp, cp, sl, cl = math.sin(p), math.cos(p), math.sin(lam), math.cos(lam)
    return np.array(
        [
            [-sp * cl, -sp * sl, cp],
            [-sl, cl, 0.0],
            [-cp * cl, -cp * sl, -sp],
        ]
    )


def proj_ned(points: list[tuple[float, float, float]], origin: dict[str, float]) -> np.ndarray:
    """NED of (lat, lon, depth) points by PROJ: ECEF of each at height -depth, minus the ECEF
    of the origin's surface point (height 0: z is depth on the origin's vertical), rotated."""
    lat, lon, depth = (np.array(c, dtype=float) for c in zip(*points, strict=True))
    xyz = np.stack(TO_ECEF.transform(lon, lat, -depth), axis=-1)
    o = np.array(TO_ECEF.transform(origin["longitude"], origin["latitude"], 0.0))
    return (xyz - o) @ r_ne(origin["latitude"], origin["longitude"]).T


def proj_geodetic(ned: np.ndarray, origin: dict[str, float]) -> np.ndarray:
    """(lat, lon, height) of NED positions by PROJ (the inverse of :func:`proj_ned`)."""
    o = np.array(TO_ECEF.transform(origin["longitude"], origin["latitude"], 0.0))
    xyz = o + ned @ r_ne(origin["latitude"], origin["longitude"])
    lon, lat, h = TO_GEODETIC.transform(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    return np.stack([lat, lon, h], axis=-1)


def geo_origin(o: dict[str, float] = ORIGIN) -> GeodeticOrigin:
    return GeodeticOrigin(o["latitude"], o["longitude"], o["depth"])


def mission_data(points: list[tuple[float, float, float]] = POINTS, **top: Any) -> dict[str, Any]:
    """A geodetic mission through ``points``, 20 000 s a leg (slow enough for the limits)."""
    wps: list[dict[str, Any]] = []
    for k, (lat, lon, depth) in enumerate(points):
        wp: dict[str, Any] = {"latitude": lat, "longitude": lon, "depth": depth}
        wp["time"] = 20000.0 * k
        wps.append(wp)
    data: dict[str, Any] = {
        "name": "geo",
        "origin": dict(ORIGIN),
        "start_time": "2026-03-01T12:00:00Z",
        # fast enough for legs of tens of km in 20 000 s
        "limits": {"max_speed": 10.0, "max_acceleration": 1.0},
        "waypoints": wps,
    }
    data.update(top)
    return data


# ---------------------------------------------------------------------- the conversion


def test_ned_offsets_equal_proj_to_a_millimetre_far_from_the_equator() -> None:
    ned = geodetic_to_ned(*zip(*POINTS, strict=True), geo_origin())
    ref = proj_ned(POINTS, ORIGIN)
    assert np.max(np.linalg.norm(ref[:, :2], axis=1)) > 4e4  # tens of km away
    np.testing.assert_allclose(ned, ref, rtol=0.0, atol=1e-3)


def test_a_mission_s_waypoints_are_those_ned_positions() -> None:
    mission = parse_mission(mission_data(), file="geo.toml")
    np.testing.assert_allclose(
        mission.waypoint_poses[:, :3], proj_ned(POINTS, ORIGIN), rtol=0.0, atol=1e-3
    )
    # the path passes through them, at their arrival times
    eta, _, _ = mission.evaluate_many(mission.arrival_times)
    np.testing.assert_allclose(eta[:, :3], proj_ned(POINTS, ORIGIN), rtol=0.0, atol=1e-3)


def test_the_check_fails_with_a_flat_earth_or_a_sphere() -> None:
    """The 1 mm comparison tells a wrong geodesy apart: a local flat earth (equirectangular
    offsets, z = depth) and a spherical earth (R = 6371 km) both miss by far more."""
    ned = geodetic_to_ned(*zip(*POINTS, strict=True), geo_origin())
    lat, lon, depth = (np.array(c) for c in zip(*POINTS, strict=True))
    m_per_deg = math.pi / 180.0 * A_WGS84
    flat = np.stack(
        [
            (lat - ORIGIN["latitude"]) * m_per_deg,
            (lon - ORIGIN["longitude"]) * m_per_deg * math.cos(math.radians(ORIGIN["latitude"])),
            depth,
        ],
        axis=-1,
    )
    assert np.max(np.abs(flat - ned)) > 1.0
    r = 6371e3

    def sphere(la: np.ndarray, lo: np.ndarray, h: np.ndarray) -> np.ndarray:
        la, lo = np.radians(la), np.radians(lo)
        return (r + h)[:, None] * np.stack(
            [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1
        )

    o = sphere(np.array([ORIGIN["latitude"]]), np.array([ORIGIN["longitude"]]), np.zeros(1))
    spherical = (sphere(lat, lon, -depth) - o) @ r_ne(ORIGIN["latitude"], ORIGIN["longitude"]).T
    assert np.max(np.abs(spherical - ned)) > 1.0


def test_depth_is_held_and_z_drifts_from_it_by_d2_over_2r() -> None:
    """A waypoint keeps its depth (geodetic height -depth, by PROJ), while its NED z grows
    by about d^2 / (2 R): 7.8 m at 10 km north of 78 N, R the meridian's radius of curvature.
    Holding z instead (z = depth) would put it 7.8 m too shallow."""
    lat0 = ORIGIN["latitude"]
    o = {"latitude": lat0, "longitude": 15.6, "depth": 0.0}
    s = math.sin(math.radians(lat0))
    m_radius = A_WGS84 * (1 - E2) / (1 - E2 * s * s) ** 1.5
    d = 10e3
    dlat = math.degrees(d / m_radius)  # 10 km north along the meridian
    ned = geodetic_to_ned([lat0 + dlat], [15.6], [30.0], geo_origin(o))[0]
    back = proj_geodetic(ned[None, :], o)[0]
    assert back[2] == pytest.approx(-30.0, abs=1e-6)  # the depth held, by PROJ
    drift = ned[0] ** 2 / (2 * m_radius)
    assert ned[2] - 30.0 == pytest.approx(drift, rel=2e-3)
    assert 7.7 < ned[2] - 30.0 < 7.9
    assert math.hypot(ned[0], ned[1]) == pytest.approx(d, rel=1e-4)


def test_ned_to_geodetic_round_trips_and_equals_proj() -> None:
    rng = np.random.default_rng(21)
    ned = rng.uniform(-5e4, 5e4, (200, 3)) * np.array([1.0, 1.0, 1e-3]) + [0.0, 0.0, 50.0]
    lat, lon, h = ned_to_geodetic(ned, geo_origin())
    ref = proj_geodetic(ned, ORIGIN)
    np.testing.assert_allclose(lat, ref[:, 0], rtol=0.0, atol=1e-9)  # 0.1 mm
    np.testing.assert_allclose(lon, ref[:, 1], rtol=0.0, atol=1e-9 / 0.2)  # cos 78 deg
    np.testing.assert_allclose(h, ref[:, 2], rtol=0.0, atol=1e-4)
    again = geodetic_to_ned(lat, lon, -h, geo_origin())
    np.testing.assert_allclose(again, ned, rtol=0.0, atol=1e-6)


def test_longitude_is_wrapped_across_the_antimeridian() -> None:
    o = {"latitude": -60.0, "longitude": 179.9, "depth": 0.0}
    ned = geodetic_to_ned([-60.0, -60.0], [179.9, -179.9], [10.0, 10.0], geo_origin(o))
    assert ned[1, 1] > 0.0  # east of the origin, across the antimeridian
    np.testing.assert_allclose(
        ned, proj_ned([(-60.0, 179.9, 10.0), (-60.0, -179.9, 10.0)], o), rtol=0.0, atol=1e-3
    )
    _, lon, _ = ned_to_geodetic(ned, geo_origin(o))
    np.testing.assert_allclose(lon, [179.9, -179.9], rtol=0.0, atol=1e-9)


# ---------------------------------------------------------------------- time


def test_start_time_is_utc_and_its_epoch_offsets_are_exact() -> None:
    m = parse_mission(mission_data(start_time="2026-03-01T13:30:00.25+01:30"), file="geo.toml")
    assert m.start_time == datetime(2026, 3, 1, 12, 0, 0, 250000, tzinfo=UTC)
    assert iso_utc(m.start_time) == "2026-03-01T12:00:00.250000Z"
    assert time_units(m.start_time) == "seconds since 2026-03-01 12:00:00.250000"
    assert unix_ns(m.start_time) == int(m.start_time.timestamp() * 1e6) * 1000
    assert m.geodetic_record() == {"origin": ORIGIN, "start_time": "2026-03-01T12:00:00.250000Z"}


def test_a_toml_offset_datetime_is_accepted(tmp_path: Path) -> None:
    lines = ['name = "geo"', "start_time = 2026-03-01T12:00:00Z"]
    for k in range(2):
        lines += ["[[waypoints]]", f"x = {10.0 * k}", "y = 0.0", "z = 5.0", f"time = {60.0 * k}"]
    path = tmp_path / "geo.toml"
    path.write_text("\n".join(lines) + "\n")
    m = load_mission(path)
    assert m.start_time == datetime(2026, 3, 1, 12, tzinfo=UTC)
    assert m.origin is None  # dated, but not placed on the earth


def test_a_mission_without_origin_or_start_time_records_none() -> None:
    assert load_mission("sampling").geodetic_record() is None


def test_the_shipped_geodetic_mission_loads() -> None:
    m = load_mission("isfjorden-transect")
    assert m.origin == GeodeticOrigin(78.23, 15.40, 0.0)
    pts = [(w.latitude, w.longitude, w.depth) for w in m.spec.waypoints]
    np.testing.assert_allclose(
        m.waypoint_poses[:, :3], proj_ned(pts, m.origin.record()), rtol=0.0, atol=1e-3
    )


# ---------------------------------------------------------------------- bad input


def _key(dotted: str) -> str:
    return "key '" + dotted.replace("[", r"\[").replace("]", r"\]") + "'"


@pytest.mark.parametrize(
    ("change", "key", "words"),
    [
        (
            lambda d: d["origin"].update(latitude=90.5),
            "origin.latitude",
            "less than or equal to 90",
        ),
        (
            lambda d: d["origin"].update(longitude=-181.0),
            "origin.longitude",
            "greater than or equal",
        ),
        (lambda d: d["waypoints"][2].update(latitude=-91.0), "waypoints[2].latitude", "-90"),
        (lambda d: d["waypoints"][3].update(longitude=180.5), "waypoints[3].longitude", "180"),
        (lambda d: d.update(start_time="2026-03-01T12:00:00"), "start_time", "no time zone"),
        (lambda d: d.update(start_time="noon on Sunday"), "start_time", "not an ISO 8601"),
        (lambda d: d.update(start_time=datetime(2026, 3, 1, 12)), "start_time", "no time zone"),
        (
            lambda d: d.update(start_time=datetime(2026, 3, 1).date()),
            "start_time",
            "not an instant",
        ),
        (lambda d: d["origin"].update(altitude=3.0), "origin.altitude", "unknown key"),
        (lambda d: d["waypoints"][1].update(x=3.0), "waypoints[1].latitude", "not both"),
        (lambda d: d["waypoints"][1].pop("depth"), "waypoints[1].depth", "required key"),
        (lambda d: d.pop("origin"), "waypoints[0].latitude", "need the mission's origin"),
    ],
)
def test_bad_geodetic_input_names_file_key_and_value(change: Any, key: str, words: str) -> None:
    data = mission_data()
    change(data)
    with pytest.raises(ConfigError, match=r"geo\.toml: " + _key(key) + ".*" + words):
        parse_mission(data, file="geo.toml")


def test_waypoints_mixing_the_two_forms_are_refused() -> None:
    data = mission_data()
    data["waypoints"][2] = {"x": 100.0, "y": 0.0, "z": 40.0, "time": 40000.0}
    with pytest.raises(ConfigError, match=_key("waypoints[2].x") + r": value 100\.0.*mix"):
        parse_mission(data, file="geo.toml")


def test_without_pymap3d_a_geodetic_mission_names_the_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "pymap3d", None)  # import pymap3d raises ImportError
    with pytest.raises(ConfigError, match=r"geo\.toml: .*auvtrack\[geo\]"):
        parse_mission(mission_data(), file="geo.toml")
    # a NED mission does not need it
    assert load_mission("sampling").origin is None
