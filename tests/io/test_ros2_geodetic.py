"""The ROS 2 export of a geodetic mission's run (issue 21, item 5; docs/ros2.md): stamps
from the mission's start time, and the vehicle's position as sensor_msgs/NavSatFix, read
back by rosbags' AnyReader and by mcap's reader with the mcap-ros2-support decoder.

The run is test_ros2's (random channels, no simulation) with a start time and an origin in
its scenario and the geodetic channels of :func:`auvtrack.experiments.scenario.with_geodetic`.
The stamps are compared with the start time's nanoseconds since the Unix epoch computed here
from Python's datetime arithmetic, plus t.
"""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import netCDF4
import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")
pytest.importorskip("pymap3d")

from auvtrack.cli.run import write_run
from auvtrack.experiments.scenario import with_geodetic
from auvtrack.guidance.mission import parse_mission
from auvtrack.io import ros2
from tests.io.test_ros2 import JAZZY, _result, read_bag, read_mcap, stamp_ns

START = datetime(2026, 6, 1, 8, 0, 0, 125000, tzinfo=UTC)
#: The start time in ns since the Unix epoch, by datetime arithmetic.
START_NS = (START - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


def geodetic_run() -> Any:
    mission = parse_mission(
        {
            "name": "geo",
            "origin": {"latitude": 78.23, "longitude": 15.4},
            "start_time": "2026-06-01T10:00:00.125+02:00",
            "waypoints": [
                {"latitude": 78.23, "longitude": 15.4, "depth": 5.0},
                {"latitude": 78.231, "longitude": 15.4, "depth": 5.0, "time": 600.0},
            ],
        },
        file="geo.toml",
    )
    bare = _result()
    bare = replace(bare, scenario={**bare.scenario, "geodetic": mission.geodetic_record()})
    return with_geodetic(bare, mission)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("georun")
    write_run(geodetic_run(), out, "test")
    return out


@pytest.fixture(scope="module", params=list(ros2.FORMATS))
def read_back(
    request: pytest.FixtureRequest, run_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, tuple[str, str, str]], str]:
    fmt = str(request.param)
    out = tmp_path_factory.mktemp(fmt) / ("bag" if fmt == "rosbag2" else "run.mcap")
    ros2.export_run(run_dir, out, fmt)
    msgs, types = (read_bag if fmt == "rosbag2" else read_mcap)(out)
    return msgs, types, fmt


def nc_values(run_dir: Path) -> dict[str, np.ndarray]:
    with netCDF4.Dataset(run_dir / "result.nc") as nc:
        nc.set_auto_mask(False)
        return {
            k: np.asarray(nc.variables[k][:]) for k in ("time", "latitude", "longitude", "height")
        }


def test_stamps_are_the_start_time_plus_t(read_back: Any, run_dir: Path) -> None:
    msgs, _, _ = read_back
    t = nc_values(run_dir)["time"]
    expect = START_NS + np.rint(t * 1e9).astype(np.int64)
    for topic in ("/auvtrack/odometry", "/tf", "/auvtrack/fix", "/auvtrack/wrench/applied"):
        log = np.array([ns for ns, _ in msgs[topic]], dtype=np.int64)
        np.testing.assert_array_equal(log, expect, err_msg=topic)
    for (ns, odom), (_, fix) in zip(msgs["/auvtrack/odometry"], msgs["/auvtrack/fix"], strict=True):
        assert stamp_ns(odom.header) == ns == stamp_ns(fix.header)
    # the events and the status are on the same clock: within [start, start + t_end]
    for topic in ("/auvtrack/events", "/auvtrack/status", "/auvtrack/metadata"):
        for ns, _ in msgs[topic]:
            assert expect[0] <= ns <= expect[-1], topic


def test_navsatfix_is_the_vehicle_s_geodetic_position(read_back: Any, run_dir: Path) -> None:
    msgs, types, fmt = read_back
    nc = nc_values(run_dir)
    fixes = [m for _, m in msgs["/auvtrack/fix"]]
    assert len(fixes) == nc["time"].shape[0]
    np.testing.assert_array_equal([f.latitude for f in fixes], nc["latitude"])
    np.testing.assert_array_equal([f.longitude for f in fixes], nc["longitude"])
    np.testing.assert_array_equal([f.altitude for f in fixes], nc["height"])
    status = JAZZY.types["sensor_msgs/msg/NavSatStatus"]
    fix_t = JAZZY.types["sensor_msgs/msg/NavSatFix"]
    for f in fixes:
        assert f.header.frame_id == "base_link"
        assert (f.status.status, f.status.service) == (status.STATUS_FIX, 0)
        assert f.position_covariance_type == fix_t.COVARIANCE_TYPE_KNOWN
        np.testing.assert_array_equal(np.asarray(f.position_covariance), np.zeros(9))
    msgtype, msgdef, third = types["/auvtrack/fix"]
    assert msgtype == "sensor_msgs/msg/NavSatFix"
    assert msgdef == JAZZY.generate_msgdef(msgtype, ros_version=2)[0]
    if fmt == "rosbag2":
        assert third == JAZZY.hash_rihs01(msgtype)


def test_the_metadata_names_the_start_time(read_back: Any) -> None:
    import json

    msgs, _, _ = read_back
    ((_, meta),) = msgs["/auvtrack/metadata"]
    time = json.loads(meta.data)["time"]
    assert time["start_time"] == "2026-06-01T08:00:00.125000Z"
    assert "start_time" in time["stamp"]


def test_a_run_without_geodetic_channels_has_no_fix_and_stamps_from_zero(tmp_path: Path) -> None:
    """The premise: without a start time the stamps are t from the epoch, without the
    channels there is no NavSatFix."""
    out = tmp_path / "plain"
    out.mkdir()
    write_run(_result(), out, "test")
    ros2.export_run(out, tmp_path / "run.mcap", "mcap")
    msgs, _ = read_mcap(tmp_path / "run.mcap")
    assert "/auvtrack/fix" not in msgs
    assert msgs["/auvtrack/odometry"][0][0] == 0
