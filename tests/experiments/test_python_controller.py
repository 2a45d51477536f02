"""A controller written in plain Python, in a file next to its scenario, through
``auvtrack run``, ``auvtrack compare`` and a campaign (issue 18, item 4): the shipped
example (examples/sliding_mode.py) and controllers written here."""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import auvtrack
from auvtrack.cli.main import app
from auvtrack.control.base import PythonController, load_controller_class
from auvtrack.errors import ConfigError
from auvtrack.experiments.campaign import read_results, run_campaign
from auvtrack.experiments.compare import pickup_times, row
from auvtrack.experiments.scenario import build, load_scenario, run_scenario
from auvtrack.guidance import load_mission
from auvtrack.sim.integrators import RK4
from auvtrack.sim.result import load_result
from tests.experiments._campaign import stable

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "sliding-mode.toml"
ENV = {"COLUMNS": "250", "NO_COLOR": "1"}
SHORT = ["duration=4", 'actuators={ mode = "static" }', 'integrator={ kind = "rk4", dt = 0.01 }']


def test_the_example_runs_through_auvtrack_run_with_its_claims_marked(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = CliRunner().invoke(
        app, ["run", str(EXAMPLE), "--set", "duration=4", "-o", str(out)], env=ENV
    )
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "manifest.json").read_text())
    ctrl = manifest["scenario"]["controller"]
    assert ctrl["kind"] == "python" and ctrl["rate_hz"] == 100.0
    # the file is named as the scenario resolved it: next to the scenario file
    assert Path(ctrl["object"].rsplit(":", 1)[0]) == ROOT / "examples" / "sliding_mode.py"
    assert manifest["solver"]["controller_samples"] == 400
    r = load_result(out / "result.nc")
    assert r.ok and "ctrl.s" in r.channels
    # tracking as the design says: the error of the example's own law stays small
    assert np.linalg.norm(r["eta_err"][:, :3], axis=1).max() < 0.01
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.count("not applicable") >= 4  # the adaptive law's claims


def test_the_example_is_the_library_call_and_reproducible() -> None:
    """`auvtrack run`'s scenario path is simulate() with the example's object: same bits,
    twice (the controller is reset before each run)."""
    spec, _ = load_scenario(EXAMPLE, SHORT)
    a, b = run_scenario(spec), run_scenario(spec)
    cls = load_controller_class(str(ROOT / "examples" / "sliding_mode.py") + ":SlidingMode")
    parts = build(spec)
    params = dict(spec.controller.parameters)  # type: ignore[union-attr]
    direct = auvtrack.simulate(
        parts["vehicle"], parts["mission"], PythonController(cls(**params), rate_hz=100.0),
        **{**parts["kwargs"], "integrator": RK4(dt=0.01)},
    )
    for name in ("eta_n", "nu_b", "tau_cmd_b", "f_thr", "ctrl.s"):
        assert np.array_equal(a[name], b[name]) and np.array_equal(a[name], direct[name])


def test_a_scenario_reads_its_controller_file_relative_to_itself(tmp_path: Path) -> None:
    (tmp_path / "ctl").mkdir()
    (tmp_path / "ctl" / "mine.py").write_text(
        "import numpy as np\n"
        "class Mine:\n"
        "    def __init__(self, gain):\n        self.gain = gain\n"
        "    def reset(self, setup):\n        pass\n"
        "    def update(self, t, m):\n"
        "        return -self.gain * (m.eta_n - m.eta_r_n)\n"
    )
    scen = tmp_path / "ctl" / "s.toml"
    scen.write_text(
        'name = "mine"\n[controller]\nkind = "python"\nobject = "mine.py:Mine"\n'
        "rate_hz = 20.0\n[controller.parameters]\ngain = 1000.0\n"
    )
    spec, _ = load_scenario(scen, SHORT)
    assert spec.controller.object.startswith(str(tmp_path.resolve()))  # type: ignore[union-attr]
    ctrl = build(spec)["controller"]
    assert ctrl.obj.gain == 1000.0 and ctrl.rate_hz == 20.0
    # bad parameters, a missing class, a missing rate: each names its key
    with pytest.raises(ConfigError, match="could not be constructed") as exc:
        build(load_scenario(scen, ["controller.parameters.other=1"])[0])
    assert exc.value.key == "controller.parameters"
    # (on the command line a relative path is the working directory's)
    with pytest.raises(ConfigError, match="defines no class 'Nope'") as exc:
        build(load_scenario(scen, [f'controller.object="{tmp_path}/ctl/mine.py:Nope"'])[0])
    assert exc.value.key == "controller.object"
    data = scen.read_text().replace("rate_hz = 20.0\n", "")
    scen.write_text(data)
    with pytest.raises(ConfigError, match="required key is missing") as exc:
        load_scenario(scen)
    assert exc.value.key == "controller.rate_hz"


def _row_metrics(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in ("name", "description")}


def test_compare_rows_are_auvtrack_runs_of_their_scenarios_on_full_thrusters(
    tmp_path: Path,
) -> None:
    """`auvtrack compare --controller FILE --actuators full`: each row is what `auvtrack
    run` gives for the scenario with that contender's controller table on the comparison's
    vehicle, actuators and engine (exponential RK4 at 10 ms, full thruster chains), to the
    bit: the paper's law (a compiled law) from a scenario written here, and the example's
    plain-Python controller from its own file with the comparison's actuators."""
    out = tmp_path / "cmp"
    res = CliRunner().invoke(
        app,
        ["compare", "--controller", str(EXAMPLE), "--controllers", "adaptive",
         "--actuators", "full", "--dt", "0.01", "--duration", "3", "-o", str(out)],
        env=ENV,
    )
    assert res.exit_code == 0, res.output
    info = json.loads((out / "compare.json").read_text())
    rows = {r["name"]: r for r in info["rows"]}
    assert list(rows) == ["adaptive", "sliding-mode"]
    assert all(r["status"] == "completed" for r in rows.values())
    assert info["actuators"] == "full" and "exponential" in info["integrator"]
    assert info["controllers"]["sliding-mode"]["kind"] == "python"
    scen = tmp_path / "paper.toml"
    scen.write_text(
        'name = "paper"\nvehicle = "rexrov"\nduration = 3.0\n[controller]\n'
        'kind = "speed_gradient"\n[actuators]\nmode = "full"\n[integrator]\n'
        'kind = "exponential_rk4"\ndt = 0.01\n'
    )
    runs = {
        "adaptive": [str(scen)],
        # the example's own file; its actuators table replaced by the comparison's
        "sliding-mode": [str(EXAMPLE), "--set", 'actuators={ mode = "full" }', "--set",
                         "duration=3"],
    }
    for name, args in runs.items():
        d = tmp_path / name
        ran = CliRunner().invoke(app, ["run", *args, "--no-report", "-o", str(d)], env=ENV)
        assert ran.exit_code == 0, ran.output
        r = load_result(d / "result.nc")
        mine = asdict(row(name, "", r, pickup_times(load_mission(r.scenario["mission"]))))
        # json keeps every float64 exactly (repr round-trips); tuples come back as lists
        mine = json.loads(json.dumps(mine))
        assert _row_metrics(mine) == _row_metrics(rows[name]), name
    # and the check can fail: the same scenario at compare's step without --dt (5 ms)
    # is another run
    d = tmp_path / "other-step"
    ran = CliRunner().invoke(
        app, ["run", *runs["sliding-mode"], "--set", "integrator.dt=0.005", "--no-report", "-o",
              str(d)],
        env=ENV,
    )
    assert ran.exit_code == 0, ran.output
    r = load_result(d / "result.nc")
    other = json.loads(json.dumps(asdict(row("x", "", r, []))))
    assert _row_metrics(other) != _row_metrics(rows["sliding-mode"])


def test_compare_takes_run_s_engines(tmp_path: Path) -> None:
    """`--engine` names the integrator as for `auvtrack run` (multirate RK4 at 5 ms, the
    chains at 0.25 ms); `--dt` with the reference engine and an unknown engine are bad
    input, naming the option."""
    out = tmp_path / "mr"
    res = CliRunner().invoke(
        app,
        ["compare", "--controllers", "adaptive", "--actuators", "full", "--engine",
         "multirate", "--duration", "0.2", "-o", str(out)],
        env=ENV,
    )
    assert res.exit_code == 0, res.output
    info = json.loads((out / "compare.json").read_text())
    assert info["base"]["integrator"] == {"kind": "multirate_rk4", "dt": 0.005, "substeps": 20}
    assert "multirate" in info["integrator"]
    bad = CliRunner().invoke(
        app, ["compare", "--engine", "reference", "--dt", "0.01", "-o", str(tmp_path / "b")],
        env=ENV,
    )
    assert bad.exit_code == 2 and "--dt" in bad.output, bad.output
    warp = CliRunner().invoke(
        app, ["compare", "--engine", "warp", "-o", str(tmp_path / "w")], env=ENV
    )
    assert warp.exit_code == 2 and "--engine" in warp.output and "multirate" in warp.output
    assert not (tmp_path / "b").exists() and not (tmp_path / "w").exists()


FAILING = """\
import numpy as np


def gain_for(t, fail_at):
    if t >= fail_at:
        raise ZeroDivisionError("my gain table has no entry")
    return 1000.0


class Failing:
    def __init__(self, fail_at):
        self.fail_at = fail_at

    def reset(self, setup):
        pass

    def update(self, t, m):
        return -gain_for(t, self.fail_at) * (m.eta_n - m.eta_r_n)
"""


@pytest.mark.parametrize("fail_at", [0.3, 1e9])
def test_a_python_controller_that_raises_fails_the_run_with_its_own_traceback(
    tmp_path: Path, fail_at: float
) -> None:
    """`auvtrack run` of a scenario whose controller raises at t = 0.3 s exits with
    ExitCode.RUN_FAILED, leaves only a result named for its status (nothing that looks
    finished) and a manifest saying so, and prints the frames of the user's file (file and
    line of the raise and of the call to it), none of auvtrack's. The same controller
    that does not raise (fail_at far away) completes: the failure is the controller's."""
    from auvtrack.errors import ExitCode

    (tmp_path / "failing.py").write_text(FAILING)
    scen = tmp_path / "failing.toml"
    scen.write_text(
        'name = "failing"\n[controller]\nkind = "python"\nobject = "failing.py:Failing"\n'
        f"rate_hz = 10.0\n[controller.parameters]\nfail_at = {fail_at!r}\n"
    )
    out = tmp_path / "run"
    short = [a for o in SHORT[1:] for a in ("--set", o)]  # static thrusters, RK4 10 ms
    res = CliRunner().invoke(
        app,
        ["run", str(scen), "--no-report", "--set", "duration=1", *short, "-o", str(out)],
        env=ENV,
    )
    if fail_at > 1.0:
        assert res.exit_code == ExitCode.OK, res.output
        assert (out / "result.nc").exists()
        return
    assert res.exit_code == ExitCode.RUN_FAILED, res.output
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "result-controller_failed.nc"
    ]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "controller_failed"
    r = load_result(out / "result-controller_failed.nc")
    assert r.status == "controller_failed" and r.time[-1] == pytest.approx(0.3)
    assert re.search(
        r"controller \S*Failing raised at t = 0\.3 s: ZeroDivisionError: my gain table has "
        "no entry", res.output
    ), res.output
    # the user's frames: their file, the line of the raise and of the call in update
    lines = FAILING.splitlines()
    raise_line = 1 + next(i for i, x in enumerate(lines) if "raise ZeroDivisionError" in x)
    call_line = 1 + next(i for i, x in enumerate(lines) if "gain_for(t, self" in x)
    user = str(tmp_path / "failing.py")
    flat = " ".join(res.output.split())  # the console may wrap a long line
    for line in (call_line, raise_line):
        assert f'File "{user}", line {line}' in flat, res.output
    assert "Traceback" not in res.output
    src = str(Path(auvtrack.__file__).parent)
    assert src not in flat and "sampled.py" not in flat and "engine.py" not in flat


CAMPAIGN = """
name = "smc-tiny"
scenario = "{scenario}"
overrides = [
  "duration=3",
  'actuators={{ mode = "static" }}',
  'integrator={{ kind = "rk4", dt = 0.01 }}',
  "output.figures=false",
]
samples = 2
seed = 5

[[parameters]]
name = "mass"
distribution = "uniform"
low = 20.0
high = 80.0

[derived]
variations = '''[{{ kind = "sample_pickup", time = 1.0, mass = $mass, position = [1.0, 0.0, 0.4] }}]'''
"""  # noqa: E501 (an inline TOML table is one line)


@pytest.mark.slow
def test_a_campaign_of_a_python_controller_is_the_same_serially_and_on_two_workers(
    tmp_path: Path,
) -> None:
    """The campaign's workers import the controller's file as the scenario names it; the
    results equal the serial ones."""
    d = tmp_path / "examples"
    shutil.copytree(ROOT / "examples", d)
    file = tmp_path / "c.toml"
    file.write_text(CAMPAIGN.format(scenario=d / "sliding-mode.toml"))
    serial = run_campaign(file, tmp_path / "serial", workers=0)
    parallel = run_campaign(file, tmp_path / "parallel", workers=2)
    assert serial.complete and parallel.complete and parallel.timings["mode"] != "serial"
    a, b = read_results(serial.directory), read_results(parallel.directory)
    assert len(a) == 2 and (a["status"] == "completed").all()
    pd.testing.assert_frame_equal(stable(a), stable(b))


def _tutorial_script() -> Any:
    """docs/scripts/tutorial_compare.py, the script that made the page's table."""
    import importlib.util

    path = ROOT / "docs" / "scripts" / "tutorial_compare.py"
    spec = importlib.util.spec_from_file_location("tutorial_compare", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_tutorial_runs_as_written(tmp_path: Path) -> None:
    """docs/python-controllers.md's two files, taken from the page as they are, run
    through `auvtrack run` (cut to 3 s) and keep the vehicle near its path; the page's
    `auvtrack compare` command, as written (cut to 3 s and to the paper's law, by the
    script that printed the page's table), puts the controller next to the paper's law,
    and the page's table was printed by that command: its title (vehicle, mission,
    actuators, engine) is the one the command prints, its rows are every built-in
    contender and the tutorial's controller."""
    text = (ROOT / "docs" / "python-controllers.md").read_text()
    blocks = re.findall(r"```(?:python|toml)\n(# my-study/(\S+)\n.*?)```", text, re.S)
    assert sorted(name for _, name in blocks) == ["my-pd.toml", "my_pd.py"]
    (tmp_path / "my-study").mkdir()
    for body, name in blocks:
        (tmp_path / "my-study" / name).write_text(body)
    out = tmp_path / "run"
    res = CliRunner().invoke(
        app,
        ["run", str(tmp_path / "my-study" / "my-pd.toml"), "--set", "duration=3", "-o", str(out)],
        env=ENV,
    )
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenario"]["controller"]["delay"] == 0.02
    assert manifest["solver"]["controller_samples"] == 150
    r = load_result(out / "result.nc")
    assert np.linalg.norm(r["eta_err"][:, :3], axis=1).max() < 0.05
    script = _tutorial_script()
    args, printed = script.run_tutorial(["--duration", "3", "--controllers", "adaptive"])
    assert args[:3] == ["compare", "--controller", "my-study/my-pd.toml"]
    lines = printed.splitlines()
    def first_cells(table: str) -> list[str]:  # the controller column, folded lines left out
        cells = [x.split("│")[1].strip() for x in table.splitlines() if x.count("│") > 2]
        return [c for c in cells if c]

    names = first_cells(printed)
    assert names == ["adaptive", "my-pd"] and printed.count("completed") == 2, printed
    page = text.split(script.START, 1)[1].split(script.END, 1)[0]
    shown = page.split("```text\n", 1)[1].split("```", 1)[0]
    assert shown.splitlines()[0].strip() == lines[0].strip()  # the title
    shown_names = first_cells(shown)
    from auvtrack.experiments.compare import CONTENDERS

    assert shown_names == [*CONTENDERS, "my-pd"], shown
    assert shown.count("completed") == len(CONTENDERS) + 1


def test_a_scenario_runs_the_papers_law_sampled_with_rate_and_delay() -> None:
    """`controller.rate_hz` on a compiled law: Sampled(law) from the scenario, recorded in
    the manifest's scenario; a delay without a rate is an error naming the key."""
    from auvtrack.control.base import Sampled

    spec, _ = load_scenario(
        "paper-case-study", [*SHORT, "controller.rate_hz=50.0", "controller.delay=0.02"]
    )
    parts = build(spec)
    ctrl = parts["controller"]
    assert isinstance(ctrl, Sampled) and ctrl.rate_hz == 50.0 and ctrl.delay == 0.02
    r = run_scenario(spec)
    assert r.ok and r.solver["controller_samples"] == 200
    assert r.scenario["controller"]["rate_hz"] == 50.0
    assert r.scenario["controller"]["gains"]["K_v"][0] == 5e4  # the gains resolved as before
    with pytest.raises(ConfigError, match="a delay needs a sample rate") as exc:
        load_scenario("paper-case-study", ["controller.delay=0.02"])
    assert exc.value.key == "controller"
