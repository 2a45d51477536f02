"""A geodetic mission's result (issue 21, item 5; docs/results.md, docs/missions.md): the
latitude, longitude and height channels, and the time coordinate in seconds since the
mission's start time, in a saved and in a streamed file.

No simulation: a result made here from poses drawn around the origin (78 N), given the
channels as :func:`auvtrack.experiments.scenario.with_geodetic` gives a run. References:
PROJ (pyproj, not used by the implementation) for the geodetic positions, and the time
decoding of xarray and cftime (the standard readers) for the absolute time; IOOS
compliance-checker (the ``cf:1.10`` suite, offline) for the file.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

pytest.importorskip("pyproj")
pytest.importorskip("pymap3d")

import cftime

from auvtrack.experiments.scenario import with_geodetic
from auvtrack.guidance.mission import Mission, parse_mission
from auvtrack.sim import cf
from auvtrack.sim.result import (
    Channel,
    ResultWriter,
    SimulationResult,
    channel_dataset,
    load_result,
)
from tests.guidance.test_guidance_geodetic import proj_geodetic
from tests.sim._cf import HIGH, cf_check, pinned_table

START = datetime(2026, 3, 1, 12, 0, 0, 250000, tzinfo=UTC)
ORIGIN = {"latitude": 78.2, "longitude": 15.6, "depth": 0.0}
N = 61


def mission() -> Mission:
    data = {
        "name": "geo",
        "origin": ORIGIN,
        "start_time": "2026-03-01T12:00:00.25Z",
        "waypoints": [
            {"latitude": 78.2, "longitude": 15.6, "depth": 5.0},
            {"latitude": 78.21, "longitude": 15.6, "depth": 5.0, "time": 3000.0},
        ],
    }
    return parse_mission(data, file="geo.toml")


def bare_result() -> SimulationResult:
    """A result as the engine returns it for that mission (before the geodetic channels)."""
    rng = np.random.default_rng(5)
    t = np.round(np.linspace(0.0, 6.0, N), 12)
    eta = np.zeros((N, 6))
    eta[:, :2] = rng.uniform(-3e4, 3e4, (N, 2))
    eta[:, 2] = rng.uniform(0.0, 200.0, N)
    eta[:, 3:] = rng.uniform(-1.0, 1.0, (N, 3))
    channels = {
        "eta_n": Channel(eta, "m,m,m,rad,rad,rad", ("pose",), "vehicle pose"),
        "nu_b": Channel(rng.normal(size=(N, 6)), "m/s,m/s,m/s,rad/s,rad/s,rad/s", ("twist",)),
        "U": Channel(
            rng.normal(size=(N // 5 + 1, 2)), "SI", ("u2",), "own instants", time=t[::5].copy()
        ),
    }
    scenario = {"name": "geo-test", "geodetic": mission().geodetic_record()}
    return SimulationResult(
        time=t,
        channels=channels,
        status="completed",
        message="",
        scenario=scenario,
        seed=3,
        solver={"description": "made by the test"},
        coords={"u2": ["a", "b"]},
    )


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return with_geodetic(bare_result(), mission())


@pytest.fixture(scope="module")
def saved(result: SimulationResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return result.save(tmp_path_factory.mktemp("geo") / "result.nc")


@pytest.fixture(scope="module")
def streamed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bare result streamed as the engine streams a run (ResultWriter, then close with
    the result's attributes), the geodetic channels appended, then saved."""
    bare = bare_result()
    path = tmp_path_factory.mktemp("stream") / ".run.partial"
    writer = ResultWriter(path, bare.coords).sized(N, {"U": bare.channels["U"].data.shape[0]})
    writer.add(bare.time, dict(bare.channels))
    channels, t = writer.result()
    writer.close(bare._attrs())
    from dataclasses import replace

    on_disk = replace(bare, channels=channels, time=t)
    done = with_geodetic(on_disk, mission())
    assert done.file == path  # still the streamed file, with the channels added
    return done.save(path.with_name("result.nc"))


@pytest.fixture(scope="module")
def packaged_table() -> Iterator[Path]:
    yield from pinned_table()


def test_the_channels_are_the_positions_by_proj(result: SimulationResult) -> None:
    ref = proj_geodetic(result["eta_n"][:, :3], ORIGIN)
    np.testing.assert_allclose(result["latitude"], ref[:, 0], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(result["longitude"], ref[:, 1], rtol=0.0, atol=5e-9)
    np.testing.assert_allclose(result["height"], ref[:, 2], rtol=0.0, atol=1e-4)
    assert result.channels["latitude"].units == "degrees_north"


@pytest.mark.parametrize("which", ["saved", "streamed"])
def test_the_file_dates_its_time_from_the_start_and_loads_back(
    which: str, result: SimulationResult, saved: Path, streamed: Path
) -> None:
    path = saved if which == "saved" else streamed
    with netCDF4.Dataset(path) as nc:
        for name in ("time", "time_U"):
            var = nc.variables[name]
            assert var.units == "seconds since 2026-03-01 12:00:00.250000"
            # cftime (the netCDF4 library's decoder): t seconds after the start
            when = cftime.num2date(var[:], var.units, var.calendar, only_use_cftime_datetimes=False)
            expect = [START.replace(tzinfo=None) + timedelta(seconds=float(s)) for s in var[:]]
            assert list(when) == expect
        assert nc.variables["latitude"].standard_name == "latitude"
        assert nc.variables["longitude"].units == "degrees_east"
        assert nc.variables["height"].standard_name == "height_above_reference_ellipsoid"
        assert "start_time" in nc.getncattr("comment")
    # xarray's decoder (pandas): the same instants, to the nanosecond
    with xr.open_dataset(path, engine="netcdf4") as ds:
        offset = (ds["time"].values - np.datetime64("2026-03-01T12:00:00.250", "ns")).astype(
            "timedelta64[ns]"
        )
        # (xarray truncates t * 1e9 where it rounds below: 4.1 s -> 4099999999 ns)
        late = offset.astype(np.int64) - np.rint(result.time * 1e9).astype(np.int64)
        assert np.all(np.abs(late) <= 1)
        # decoded instants go back to the run's seconds (from the file's own epoch)
        np.testing.assert_allclose(channel_dataset(ds)["time"].values, result.time, atol=1e-9)
    back = load_result(path)
    np.testing.assert_array_equal(back.time, result.time)
    for name in ("latitude", "longitude", "height", "eta_n", "U"):
        np.testing.assert_array_equal(back[name], result[name], err_msg=name)
    assert back.scenario["geodetic"]["start_time"] == "2026-03-01T12:00:00.250000Z"


def test_without_a_start_time_the_epoch_is_kept(result: SimulationResult, tmp_path: Path) -> None:
    """The premise: the units come from the start time (a result without one keeps 1970)."""
    plain = SimulationResult(
        time=result.time,
        channels={"eta_n": result.channels["eta_n"]},
        status="completed",
        message="",
        scenario={"name": "plain"},
        seed=0,
        solver={},
    )
    with netCDF4.Dataset(plain.save(tmp_path / "plain.nc")) as nc:
        assert nc.variables["time"].units == cf.TIME_UNITS == "seconds since 1970-01-01 00:00:00"
        assert "latitude" not in nc.variables


@pytest.mark.parametrize("which", ["saved", "streamed"])
def test_compliance_checker_finds_no_high_failure(
    which: str, saved: Path, streamed: Path, packaged_table: Path
) -> None:
    failed = cf_check(saved if which == "saved" else streamed)
    assert [f for f in failed if f[0] == HIGH] == []


def test_a_channel_already_there_is_refused(result: SimulationResult) -> None:
    with pytest.raises(ValueError, match="channel 'latitude' is already in the result"):
        with_geodetic(result, mission())


def test_a_geodetic_mission_runs(tmp_path: Path, packaged_table: Path) -> None:
    """The paper's case study on the shipped geodetic mission, streamed as ``auvtrack run``
    streams it: the file has the geodetic channels (PROJ's positions of eta_n), dated time
    and no high-level CF failure."""
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    spec, _ = load_scenario("paper-case-study", ["duration=1.0", 'mission="isfjorden-transect"'])
    res = run_scenario(spec, stream=tmp_path / ".run.partial")
    assert res.ok, res.message
    path = res.save(tmp_path / "result.nc")
    back = load_result(path)
    ref = proj_geodetic(back["eta_n"][:, :3], {"latitude": 78.23, "longitude": 15.4, "depth": 0})
    np.testing.assert_allclose(back["latitude"], ref[:, 0], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(back["longitude"], ref[:, 1], rtol=0.0, atol=5e-9)
    np.testing.assert_allclose(back["height"], ref[:, 2], rtol=0.0, atol=1e-4)
    with netCDF4.Dataset(path) as nc:
        assert nc.variables["time"].units == "seconds since 2026-06-01 08:00:00"
    assert [f for f in cf_check(path) if f[0] == HIGH] == []
