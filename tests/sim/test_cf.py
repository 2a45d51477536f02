"""Result files follow CF-1.10 (auvtrack.sim.cf, docs/results.md), checked by clients
auvtrack did not write: IOOS compliance-checker's ``cf:1.10`` suite (offline, on the
standard-name table it packages), cf_xarray, and UDUNITS-2 through cf_units; and
``load_result`` reads both these files and those written before them
(tests/sim/data/result-before-cf.nc: ``auvtrack run paper-case-study --duration 0.5
--no-report`` at commit cb3aef7) to the same channels.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import netCDF4
import numpy as np
import pytest
import xarray as xr

from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim import cf
from auvtrack.sim import result as result_module
from auvtrack.sim.engine import simulate
from auvtrack.sim.result import (
    Channel,
    SimulationResult,
    channel_dataset,
    load_result,
    read_dataset,
)
from tests.sim._cf import HIGH, MEDIUM, TABLE, assert_same_channels, cf_check, pinned_table

cf_units = pytest.importorskip("cf_units")
cf_xarray = pytest.importorskip("cf_xarray")
compliance_checker = pytest.importorskip("compliance_checker")

OLD_FILE = Path(__file__).parent / "data" / "result-before-cf.nc"
#: Solver entries that are wall-clock times (they differ between two runs).
TIMINGS = ("wall_time_s", "monitors_s")


def case_study(overrides: list[str], **kwargs: Any) -> SimulationResult:
    spec, _ = load_scenario("paper-case-study", overrides)
    parts = build(spec)
    return simulate(
        parts["vehicle"], parts["mission"], parts["controller"], **parts["kwargs"], **kwargs
    )


@pytest.fixture(scope="module")
def in_memory() -> SimulationResult:
    return case_study(["duration=1.0"])


@pytest.fixture(scope="module")
def saved(in_memory: SimulationResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return in_memory.save(tmp_path_factory.mktemp("saved") / "result.nc")


@pytest.fixture(scope="module")
def streamed(tmp_path_factory: pytest.TempPathFactory) -> SimulationResult:
    # storage chunks of 4 rows: rows are carried over between buffers, the last is partial
    mp = pytest.MonkeyPatch()
    mp.setattr(result_module.ResultWriter, "MAX_ROWS", 4)
    try:
        path = tmp_path_factory.mktemp("stream") / ".run.partial"
        res = case_study(["duration=1.0"], stream=path, progress_every=0.3)
    finally:
        mp.undo()
    return res


@pytest.fixture(scope="module")
def streamed_file(streamed: SimulationResult) -> Path:
    return streamed.save(streamed.file.with_name("result.nc"))  # type: ignore[union-attr]


@pytest.fixture(scope="module")
def packaged_table() -> Iterator[Path]:
    yield from pinned_table()


def table_entries() -> dict[str, str]:
    """Standard name -> canonical units, from the packaged table itself."""
    root = ET.parse(str(TABLE)).getroot()
    units = {e.get("id", ""): e.findtext("canonical_units", "") for e in root.iter("entry")}
    for alias in root.iter("alias"):
        units[alias.get("id", "")] = units.get(alias.findtext("entry_id", ""), "")
    return units


def assert_contained(old: Any, new: Any, where: str = "scenario") -> None:
    """Every key of the ``old`` record is in ``new`` with the same value (a scenario
    recorded before a release that added keys with defaults, such as
    ``actuators.detector``)."""
    if isinstance(old, dict):
        assert isinstance(new, dict), where
        for k, v in old.items():
            assert k in new, f"{where}.{k}"
            assert_contained(v, new[k], f"{where}.{k}")
    else:
        assert old == new, where


# ------------------------------------------------------------------------ the CF check


@pytest.mark.parametrize("which", ["saved", "streamed"])
def test_compliance_checker_finds_no_high_failure_and_at_medium_only_the_dimension_order(
    which: str, saved: Path, streamed_file: Path, packaged_table: Path
) -> None:
    """The file ``auvtrack run`` writes (streamed: time unlimited) fails no check at any
    level; a saved in-memory result (time of fixed length) fails only CF's recommended
    dimension order (medium: further dimensions left of T), the departure of
    docs/results.md."""
    failed = cf_check(saved if which == "saved" else streamed_file)
    if which == "streamed":
        assert failed == []
    else:
        assert [(f[0], f[1]) for f in failed] == [(MEDIUM, "§2.4 Dimensions")]
        assert all("further dimensions are not located left of" in m for m in failed[0][2])


def test_the_check_fails_on_a_broken_units_attribute(
    saved: Path, tmp_path: Path, packaged_table: Path
) -> None:
    """The check can fail: units per component in one attribute (what the files had
    before), or a unit UDUNITS does not know, are high-level failures."""
    broken = tmp_path / "broken.nc"
    shutil.copyfile(saved, broken)
    with netCDF4.Dataset(broken, "a") as nc:
        nc.variables["nu_err_p"].units = "m/s,m/s,m/s,rad/s,rad/s,rad/s"
        nc.variables["f_thr"].units = "newtons of thrust"
    high = [f for f in cf_check(broken) if f[0] == HIGH]
    text = " ".join(m for f in high for m in f[2])
    assert "nu_err_p" in text and "f_thr" in text
    assert "eta_n" not in text  # only what was broken


def test_files_written_before_cf_fail_the_check(packaged_table: Path) -> None:
    """The premise: the old layout (a pose with m and rad in one units attribute) is what
    CF cannot describe."""
    high = [f for f in cf_check(OLD_FILE, may_raise=True) if f[0] == HIGH]
    assert any("eta_n" in m for f in high for m in f[2])
    # its string-valued coordinate variables (named as their dimensions) break the check
    assert any(f[1] == "check_coordinate_variables_strict_monotonicity" for f in high)


# ------------------------------------------------------------- attributes, cf_xarray


def test_cf_xarray_finds_time_and_the_standard_names(saved: Path) -> None:
    with xr.open_dataset(saved, engine="netcdf4") as ds:  # times decoded, as a user opens it
        t = ds.cf["time"]
        assert t.name == "time" and ds.cf.axes["T"] == ["time"]
        assert np.issubdtype(t.dtype, np.datetime64)  # CF time, decoded by xarray
        names = ds.cf.standard_names
    want: dict[str, list[str]] = {"time": ["time"]}
    for (channel, label), std in cf.STANDARD_NAMES.items():
        want.setdefault(std, []).append(f"{channel}_{label}")
    assert {k: sorted(v) for k, v in names.items()} == {k: sorted(v) for k, v in want.items()}


def test_every_variable_has_a_long_name_and_udunits_units(saved: Path) -> None:
    """Every variable has a long_name; every units attribute is one UDUNITS-2 reads
    (cf_units), convertible to the canonical units of its standard name in the table."""
    table = table_entries()
    with netCDF4.Dataset(saved) as nc:
        assert nc.Conventions == "CF-1.10"
        for attr in ("title", "source", "history", "references", "comment"):
            assert str(nc.getncattr(attr)).strip(), attr
        assert "IFAC 2007" in nc.references and "Bustamante" in nc.references
        assert nc.auvtrack_version in nc.source and nc.integrator in nc.source
        for name, var in nc.variables.items():
            attrs = var.ncattrs()
            assert "long_name" in attrs or "standard_name" in attrs, name
            if "units" in attrs and name not in ("time",):
                unit = cf_units.Unit(var.units)
                assert not unit.is_unknown(), (name, var.units)
            if "standard_name" in attrs and var.standard_name != "time":  # a reference time
                canonical = cf_units.Unit(table[var.standard_name])
                assert cf_units.Unit(var.units).is_convertible(canonical), name
            if "auvtrack_channel" in attrs and var.auvtrack_units not in cf.UNDESCRIBED_UNITS:
                assert "units" in attrs, name
        time = nc.variables["time"]
        assert (time.units, time.calendar, time.axis) == (cf.TIME_UNITS, "standard", "T")
        assert "_FillValue" not in time.ncattrs()


@pytest.mark.parametrize(
    ("ours", "udunits_spelling"),
    [
        ("m", "m"),
        ("rad/s", "rad s-1"),
        ("m/s", "m s-1"),
        ("m/s^2", "m s-2"),
        ("N m", "N m"),
        ("m s", "m s"),
        ("rad s", "rad s"),
        ("kg m^2", "kg m2"),
        ("-", "1"),
        ("1", "1"),
        ("%", "percent"),
        ("J", "J"),
        ("W", "W"),
        ("V", "V"),
        ("1/s", "s-1"),
    ],
)
def test_udunits_spelling_is_the_same_unit_for_udunits(ours: str, udunits_spelling: str) -> None:
    """The written unit is UDUNITS' own reading of ours (UDUNITS-2 parses both spellings:
    equal units), spelled as CF's examples spell units."""
    assert cf.udunits(ours) == udunits_spelling
    reference = cf_units.Unit("1" if ours == "-" else ours)
    assert cf_units.Unit(udunits_spelling) == reference


def test_every_unit_a_run_logs_is_written_as_udunits(in_memory: SimulationResult) -> None:
    for name, ch in in_memory.channels.items():
        for unit in ch.units.split(","):
            written = cf.udunits(unit)
            if unit.strip() in cf.UNDESCRIBED_UNITS:
                assert written is None, name
            else:
                assert written is not None and not cf_units.Unit(written).is_unknown(), name


@pytest.mark.parametrize("bad", ["m//s", "m/s/s", "m/", "3 m", "m^x"])
def test_unreadable_units_are_errors(bad: str) -> None:
    with pytest.raises(ValueError, match=r"unit '.*'"):
        cf.udunits(bad)


def test_units_per_component_must_match_the_dimension() -> None:
    with pytest.raises(ValueError, match=r"channel 'e': 3 units 'm,m,rad' .* pose of 6"):
        cf.channel_variables("e", "m,m,rad", ("pose",), "", result_module.DIMS)


def test_file_names_of_two_channels_must_differ() -> None:
    ch = Channel(np.zeros((2, 1)), "m", (), "")
    res = SimulationResult(
        time=np.arange(2.0),
        channels={"ctrl.e": ch, "ctrl_e": ch},
        status="completed",
        message="",
        scenario={},
        seed=0,
        solver={},
    )
    with pytest.raises(ValueError, match=r"channel 'ctrl_e': its file variable 'ctrl_e'"):
        res.to_cf()


# ----------------------------------------------------------------------- round trips


def test_saved_file_loads_to_the_run(in_memory: SimulationResult, saved: Path) -> None:
    back = load_result(saved)
    assert_same_channels(in_memory, back)
    assert back.solver == in_memory.solver
    xr.testing.assert_identical(read_dataset(saved), in_memory.to_xarray())


def test_streamed_file_loads_to_the_run(
    in_memory: SimulationResult, streamed: SimulationResult, streamed_file: Path
) -> None:
    assert_same_channels(in_memory, streamed)  # read from the file, channel by channel
    assert_same_channels(in_memory, load_result(streamed_file))
    a, b = read_dataset(streamed_file), in_memory.to_xarray()
    for ds in (a, b):
        ds.attrs["solver"] = ""  # wall-clock times differ between two runs
    xr.testing.assert_identical(a, b)


def test_the_file_stores_components_as_the_channel_has_them(
    in_memory: SimulationResult, saved: Path
) -> None:
    """Read with netCDF4 alone: each component variable is its column of the channel."""
    with netCDF4.Dataset(saved) as nc:
        for i, label in enumerate(result_module.DIMS["pose"]):
            var = nc.variables[f"eta_n_{label}"]
            np.testing.assert_array_equal(var[:].filled(np.nan), in_memory["eta_n"][:, i])
            assert var.auvtrack_component == label and var.auvtrack_channel == "eta_n"
        assert nc.variables["eta_n_z"].units == "m"
        assert nc.variables["eta_n_psi"].units == "rad"
        assert nc.variables["nu_b_r"].units == "rad s-1"
        assert nc.variables["tau_t_b_N"].units == "N m"
        assert nc.variables["f_thr"].coordinates == "thruster_label"
        assert list(nc.variables["thruster_label"][:]) == in_memory.coords["thruster"]


def test_save_writes_what_xarray_writes_of_to_cf(
    in_memory: SimulationResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    history = "2000-01-01T00:00:00Z written by auvtrack: test"
    monkeypatch.setattr(result_module, "_history", lambda: history)
    ours = in_memory.save(tmp_path / "ours.nc")
    theirs = tmp_path / "xarray.nc"
    ds = in_memory.to_cf(history)
    ds.to_netcdf(theirs, engine="netcdf4", encoding={t: {"_FillValue": None} for t in ("time",)})
    with (
        xr.open_dataset(ours, engine="netcdf4", decode_times=False) as a,
        xr.open_dataset(theirs, engine="netcdf4", decode_times=False) as b,
    ):
        xr.testing.assert_identical(a.load(), b.load())
        xr.testing.assert_identical(a, ds)


def test_files_written_before_cf_still_load(tmp_path: Path) -> None:
    """The old file's channels are its variables (read with netCDF4 alone), and the same
    scenario run again gives them bit for bit; saved again, the file is CF and loads to
    the same channels."""
    old = load_result(OLD_FILE)
    with netCDF4.Dataset(OLD_FILE) as nc:
        assert "Conventions" not in nc.ncattrs()
        for name, ch in old.channels.items():
            var = nc.variables[name]
            var.set_auto_mask(False)
            np.testing.assert_array_equal(ch.data, var[...], err_msg=name)
            assert (ch.units, ch.description) == (var.units, var.description)
            assert ch.dims == var.dimensions[1:]
    assert old.channels["eta_n"].units == "m,m,m,rad,rad,rad"
    again = case_study(["duration=0.5"])
    # the channels bit for bit; the scenario record has gained keys since (their defaults),
    # and the run the channel u_norm (||U_k||_F per group, robust adaptation's monitor)
    assert_same_channels(again, old, same_scenario=False, added=frozenset({"u_norm"}))
    assert_contained(old.scenario, again.scenario)
    resaved = load_result(old.save(tmp_path / "result.nc"))
    assert_same_channels(old, resaved)
    with xr.open_dataset(OLD_FILE, engine="netcdf4") as ds:
        assert channel_dataset(ds) is ds  # already the channels' layout


def test_a_file_missing_a_component_is_an_error(saved: Path, tmp_path: Path) -> None:
    with xr.open_dataset(saved, engine="netcdf4", decode_times=False) as ds:
        cut = ds.load().drop_vars("eta_n_theta")
    with pytest.raises(ValueError, match=r"channel 'eta_n': the file has the components"):
        channel_dataset(cut)
