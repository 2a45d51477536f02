"""The ``auvtrack`` command (auvtrack.cli.main): a thin shell over the library that lists
vehicles, writes results with a manifest, and signals failure by exit code
(0 ok, 1 run failed or diverged, 2 bad input; style.md rule 12)."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import auvtrack
from auvtrack.cli.main import app
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4
from auvtrack.sim.result import load_result

VEHICLE_DIR = Path(auvtrack.__file__).parent / "data" / "vehicles"
# A wide terminal so rich neither wraps nor truncates table cells and messages.
ENV = {"COLUMNS": "250", "NO_COLOR": "1"}


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def table_rows(output: str) -> dict[str, list[str]]:
    """Cells of the rows of a rich table, keyed by the first cell."""
    rows = {}
    for line in output.splitlines():
        cells = [c.strip() for c in re.split(r"[│┃|]", line)]
        cells = [c for c in cells if c]
        if len(cells) >= 2:
            rows[cells[0]] = cells[1:]
    return rows


def toml_mass(name: str) -> float:
    with (VEHICLE_DIR / f"{name}.toml").open("rb") as fh:
        return float(tomllib.load(fh)["rigid_body"]["mass"])


# ----------------------------------------------------------------------------- vehicles


def test_vehicles_lists_shipped_vehicles_with_their_masses(runner: CliRunner) -> None:
    result = runner.invoke(app, ["vehicles"], env=ENV)
    assert result.exit_code == 0, result.output
    rows = table_rows(result.output)
    names = {"rexrov", "rexrov2", "bluerov2-heavy"}
    assert names <= {p.stem for p in VEHICLE_DIR.glob("*.toml")}
    for name in names:
        assert name in rows, result.output
        # the mass column is printed with 2 decimals: within half a unit of the last digit
        assert float(rows[name][0]) == pytest.approx(toml_mass(name), abs=0.005 + 1e-9)
        n_thr = len(
            tomllib.loads((VEHICLE_DIR / f"{name}.toml").read_text())["thrusters"]["layout"]
        )
        assert rows[name][-1] == str(n_thr)


def test_vehicles_table_headers_keep_their_units(runner: CliRunner) -> None:
    """Headers are not rich markup: '[kg]' and '[m^3]' are printed, not taken as tags."""
    result = runner.invoke(app, ["vehicles"], env=ENV)
    assert result.exit_code == 0
    assert "mass [kg]" in result.output
    assert "volume [m^3]" in result.output


# ----------------------------------------------------------------------------- simulate


def test_simulate_writes_result_and_manifest(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "run"
    seed = 11
    args = ["simulate", "--duration", "2", "--thrust", "100,0,0,0,0,0", "--seed", str(seed)]
    result = runner.invoke(app, [*args, "-o", str(out)], env=ENV)
    assert result.exit_code == 0, result.output
    assert (out / "result.nc").is_file()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "completed"
    assert manifest["seed"] == seed
    assert manifest["auvtrack_version"] == auvtrack.__version__
    assert manifest["scenario"]["duration"] == 2.0
    saved = load_result(out / "result.nc")
    assert saved.status == "completed"
    assert saved.seed == seed
    assert saved.time[-1] == pytest.approx(2.0, abs=1e-12)
    # a thin shell: the same bits as calling the library with the same inputs
    direct = simulate(
        load_vehicle("rexrov"),
        duration=2.0,
        thrust=(100.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        integrator=RK4(dt=0.01),
        seed=seed,
    )
    np.testing.assert_array_equal(saved.time, direct.time)
    for name in ("eta_n", "nu_b", "tau_t_b"):
        np.testing.assert_array_equal(saved[name], direct[name])
    assert not list(out.glob("*.partial"))


def test_simulate_rejects_a_short_thrust_vector(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = runner.invoke(app, ["simulate", "--thrust", "1,2", "-o", str(out)], env=ENV)
    assert result.exit_code == 2
    assert re.search(
        r"error: key '--thrust': value '1,2': must be 6 comma-separated", result.output
    )
    assert not out.exists()


def test_simulate_error_message_is_printed_verbatim(runner: CliRunner, tmp_path: Path) -> None:
    """Error text is not rich markup: user input like '[/x]' neither crashes nor vanishes."""
    result = runner.invoke(app, ["simulate", "--thrust", "[/x]", "-o", str(tmp_path)], env=ENV)
    assert result.exit_code == 2
    assert "key '--thrust': value '[/x]'" in result.output


def test_vehicle_file_error_keeps_bracketed_units(runner: CliRunner, tmp_path: Path) -> None:
    text = (VEHICLE_DIR / "rexrov2.toml").read_text()
    bad = re.sub(r"(?m)^volume = .*$", "volume = 1.83826\nbuoyancy = 18000.0", text, count=1)
    assert bad != text
    path = tmp_path / "both.toml"
    path.write_text(bad)
    result = runner.invoke(app, ["simulate", str(path), "-o", str(tmp_path / "run")], env=ENV)
    assert result.exit_code == 2
    assert str(path) in result.output
    assert "key 'hydrostatics'" in result.output
    assert "give exactly one of 'volume' [m^3] or 'buoyancy' [N]" in result.output


def test_diverging_run_exits_1_and_keeps_only_the_diverged_file(
    runner: CliRunner, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    args = ["simulate", "--duration", "1", "--thrust", "1e308,0,0,0,0,0", "-o", str(out)]
    result = runner.invoke(app, args, env=ENV)
    assert result.exit_code == 1, result.output
    assert "diverged" in result.output
    assert not (out / "result.nc").exists()
    assert (out / "result-diverged.nc").is_file()
    saved = load_result(out / "result-diverged.nc")
    assert saved.status == "diverged"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "diverged"
    assert manifest["message"] == saved.message != ""
