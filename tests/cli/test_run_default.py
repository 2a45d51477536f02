"""``auvtrack run`` with no arguments (issue 6): the paper's case study, the whole mission,
run as a user runs it (the installed command, in a fresh working directory), writes the
complete run directory ``runs/paper-case-study-<time>/`` there and exits 0.

This is the one full-length run of the suite (about a minute on two cores): everything
else uses ``--set duration=...``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import auvtrack
from auvtrack.experiments.scenario import build, load_scenario, shipped_scenarios
from auvtrack.plots.run import FIGURES, FORMATS
from auvtrack.sim.integrators import EXPONENTIAL_PRESETS
from auvtrack.sim.result import load_result

#: A guard against a hung run, not a measurement (the run takes about a minute).
HANG_S = 1800


def _command() -> list[str]:
    """The installed ``auvtrack`` script beside this interpreter, else the module."""
    script = Path(sys.executable).with_name("auvtrack")
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, "-m", "auvtrack.cli.main"]


def _git_head() -> str:
    out = subprocess.run(
        ["git", "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
        check=False,
        cwd=Path(auvtrack.__file__).resolve().parent,
    )
    return out.stdout.strip() or "unknown"


def _assert_file_values_kept(
    file_data: dict[str, Any], resolved: dict[str, Any], where: str = ""
) -> None:
    """Every value the scenario file sets is the value the manifest records; a gain preset
    named in the file is recorded as ``gains_source`` beside the resolved gains."""
    for key, value in file_data.items():
        path = f"{where}{key}"
        if isinstance(value, dict):
            assert isinstance(resolved.get(key), dict), path
            _assert_file_values_kept(value, resolved[key], path + ".")
        elif path == "controller.gains" and isinstance(resolved.get(key), dict):
            assert resolved.get("gains_source") == value, path
        else:
            assert resolved.get(key) == value, (path, resolved.get(key), value)


@pytest.fixture(scope="module")
def default_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, subprocess.CompletedProcess[str]]:
    cwd = tmp_path_factory.mktemp("fresh")
    env = {**os.environ, "COLUMNS": "250", "NO_COLOR": "1"}
    proc = subprocess.run(
        [*_command(), "run"],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=HANG_S,
        check=False,
    )
    return cwd, proc


@pytest.mark.slow
def test_auvtrack_run_with_no_arguments_writes_the_case_study(
    default_run: tuple[Path, subprocess.CompletedProcess[str]],
) -> None:
    cwd, proc = default_run
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "completed" in proc.stdout
    # the progress bar's last state: simulated time at the end, and the speed
    shown = re.findall(r"t =\s*([0-9.]+) / ([0-9.]+) s \((\d+)x real time\)", proc.stdout)
    assert shown, proc.stdout[-2000:]

    # the default directory, in the working directory, and nothing else written there
    assert [p.name for p in cwd.iterdir()] == ["runs"]
    (out,) = list((cwd / "runs").iterdir())
    assert re.fullmatch(r"paper-case-study-\d{8}-\d{6}", out.name), out.name

    # every file of the issue, and no partial result beside them
    names = [name for name, _, _ in FIGURES]
    assert {"shaft_rates", "thrust_error"} <= set(names)  # paper Figs. 4 and 5
    assert sorted(p.name for p in out.iterdir()) == [
        "figures",
        "manifest.json",
        "report.html",
        "result.nc",
    ]
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(
        f"{n}.{fmt}" for n in names for fmt in FORMATS
    )
    for n in names:
        with Image.open(out / "figures" / f"{n}.png") as im:
            im.verify()
            assert im.size[0] > 0 and im.size[1] > 0, n
        root = ET.parse(out / "figures" / f"{n}.svg").getroot()
        assert root.tag == "{http://www.w3.org/2000/svg}svg", n

    # the manifest: status, the scenario as resolved, seed, version, git hash,
    # integrator and timings
    manifest = json.loads((out / "manifest.json").read_text())
    spec, file = load_scenario()
    file_data = tomllib.loads(Path(file).read_text())
    parts = build(spec)
    assert manifest["status"] == "completed"
    assert manifest["scenario_file"] == str(shipped_scenarios()["paper-case-study"])
    assert manifest["overrides"] == []
    assert manifest["scenario"] == json.loads(json.dumps(parts["kwargs"]["scenario"]))
    _assert_file_values_kept(file_data, manifest["scenario"])
    assert manifest["seed"] == file_data["seed"]
    assert manifest["auvtrack_version"] == auvtrack.__version__
    assert manifest["git"] == _git_head()
    solver = manifest["solver"]
    assert manifest["scenario"]["integrator"]["kind"] == solver["name"] == "exponential_rk4"
    assert solver["step"] == manifest["scenario"]["integrator"]["dt"]
    assert solver["step"] == EXPONENTIAL_PRESETS["default"]
    assert solver["exponential_steps"] > 0.99 * solver["steps"]
    assert solver["verified_accuracy"]
    timings = manifest["timings"]
    assert timings["total_s"] >= timings["simulation_s"] == solver["wall_time_s"] > 0

    # the result: the whole mission, finite, with the channels of Figs. 4 and 5
    mission = parts["mission"]
    r = load_result(out / "result.nc")
    assert r.status == "completed" and r.seed == manifest["seed"]
    assert r.time[0] == pytest.approx(mission.t_start)
    assert r.time[-1] == pytest.approx(mission.t_end)
    assert mission.t_end - mission.t_start > 500.0  # the full case study, not a test stub
    t_shown, t_end_shown, _ = shown[-1]
    assert float(t_shown) == float(t_end_shown) == pytest.approx(mission.t_end, abs=0.05)
    for channel in ("eta_n", "eta_err", "n_thr", "n_ideal_g3", "delta_f", "f_thr", "V"):
        assert np.isfinite(r[channel]).all(), channel

    # the report: every figure embedded, the claim table present
    html = (out / "report.html").read_text(encoding="utf-8")
    for n in names:
        assert re.search(rf'data-figure="{n}" src="data:image/png;base64,', html), n
    assert 'id="claim-' in html
