"""``auvtrack run --engine``: the integrator chosen on the command line reaches the run and
its manifest; an unknown name exits 2 naming the option and the allowed names."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from auvtrack.cli.main import ENGINES, app
from auvtrack.sim.result import load_result

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}


def run_cli(tmp_path: Path, *args: str) -> tuple[dict, Path]:
    out = tmp_path / "run"
    res = CliRunner().invoke(
        app,
        ["run", "--no-report", "-o", str(out), "--set", "duration=0.2", *args],
        env=ENV,
    )
    assert res.exit_code == 0, res.output
    return json.loads((out / "manifest.json").read_text()), out


@pytest.mark.parametrize(
    ("engine", "name"),
    [("fast", "exponential_rk4"), ("multirate", "multirate_rk4"), ("reference", "solve_ivp")],
)
def test_engine_option_reaches_the_run(tmp_path: Path, engine: str, name: str) -> None:
    manifest, out = run_cli(tmp_path, "--engine", engine)
    assert manifest["solver"]["name"] == name
    assert manifest["scenario"]["integrator"]["kind"] == {
        "fast": "exponential_rk4",
        "multirate": "multirate_rk4",
        "reference": "reference",
    }[engine]
    if engine == "reference":
        assert manifest["solver"]["method"] == "Radau" and manifest["solver"]["njev"] > 0
    assert np.all(np.isfinite(load_result(out / "result.nc")["eta_n"]))


def test_an_explicit_set_wins_over_the_engine(tmp_path: Path) -> None:
    manifest, _ = run_cli(tmp_path, "--engine", "multirate", "--set", "integrator.dt=0.01")
    assert manifest["solver"]["name"] == "multirate_rk4" and manifest["solver"]["step"] == 0.01


def test_unknown_engine_exits_2_naming_the_option(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["run", "--engine", "warp", "-o", str(tmp_path)], env=ENV)
    assert res.exit_code == 2
    assert "--engine" in res.output and "warp" in res.output
    assert all(name in res.output for name in ENGINES)
    assert not any(tmp_path.iterdir())  # nothing written
