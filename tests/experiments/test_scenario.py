"""Scenario files, --set overrides, and `auvtrack run` end to end."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from auvtrack.cli.main import app
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import (
    apply_overrides,
    build,
    load_scenario,
    parse_override,
    run_scenario,
    shipped_scenarios,
)
from auvtrack.sim.engine import simulate
from auvtrack.sim.result import load_result

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}


def test_overrides_are_read_as_toml_values() -> None:
    assert parse_override("integrator.dt=0.01") == (["integrator", "dt"], 0.01)
    assert parse_override("controller.known_current=true") == (
        ["controller", "known_current"], True)
    assert parse_override("initial.offset_eta=[0.1, 0, 0, 0, 0, 0]")[1] == [0.1, 0, 0, 0, 0, 0]
    assert parse_override("controller.kind=pid") == (["controller", "kind"], "pid")
    assert parse_override('name="x y"') == (["name"], "x y")
    for bad in ("novalue", "=3", "a..b=1"):
        with pytest.raises(ConfigError, match="key=value"):
            parse_override(bad)


def test_apply_overrides_creates_tables_and_refuses_to_descend_into_values() -> None:
    data = {"a": {"b": 1}, "c": 2}
    out = apply_overrides(data, ["a.b=3", "d.e.f=4"])
    assert out == {"a": {"b": 3}, "c": 2, "d": {"e": {"f": 4}}}
    assert data == {"a": {"b": 1}, "c": 2}  # the input is not changed
    with pytest.raises(ConfigError, match="'c' is a value"):
        apply_overrides(data, ["c.x=1"])


def test_the_paper_case_study_is_shipped_and_valid() -> None:
    assert "paper-case-study" in shipped_scenarios()
    spec, file = load_scenario()
    assert spec.name == "paper-case-study"
    assert spec.controller.kind == "speed_gradient"
    assert file.endswith("paper-case-study.toml")


def test_unknown_and_bad_keys_name_the_file_and_key() -> None:
    with pytest.raises(ConfigError, match=r"integrator\.dtt.*did you mean 'dt'") as exc:
        load_scenario("paper-case-study", ["integrator.dtt=0.01"])
    assert exc.value.file is not None and exc.value.file.endswith("paper-case-study.toml")
    with pytest.raises(ConfigError, match=r"integrator\.dt"):
        load_scenario("paper-case-study", ["integrator.dt=-1"])
    with pytest.raises(ConfigError, match=r"controller\.kind"):
        load_scenario("paper-case-study", ["controller.kind=lqr"])
    with pytest.raises(ConfigError, match=r"controller\.gains"):
        build(load_scenario("paper-case-study", ["controller.gains=no-such-preset"])[0])


def test_a_run_is_reproducible_from_scenario_and_seed() -> None:
    over = ["duration=4", "environment.current.kind=gauss_markov",
            "environment.current.sigma=[0.05, 0.05, 0.02]", "environment.current.time_constant=2.0"]
    spec, _ = load_scenario("paper-case-study", over)
    a = run_scenario(spec)
    b = run_scenario(spec)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a["eta_n"], b["eta_n"])
    c = run_scenario(load_scenario("paper-case-study", [*over, "seed=1"])[0])
    assert np.abs(c["vc_n"] - a["vc_n"]).max() > 0.0  # another seed, another current


def test_the_scenario_run_is_the_library_call() -> None:
    """run_scenario is simulate() on the built pieces; taking the run in chunks for the
    progress bar changes nothing, bit for bit."""
    spec, _ = load_scenario("paper-case-study", ["duration=6", "controller.kind=pid"])
    seen: list[float] = []
    r = run_scenario(spec, progress=lambda t, t_end: seen.append(t))
    parts = build(spec)
    kw = dict(parts["kwargs"], progress_every=1e9)
    direct = simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)
    np.testing.assert_array_equal(r["eta_n"], direct["eta_n"])
    np.testing.assert_array_equal(r.time, direct.time)
    assert seen and seen[-1] == pytest.approx(r.time[-1])


def test_auvtrack_run_writes_a_complete_run_directory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", "--set", "duration=5", "-o", str(out)], env=ENV)
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "completed"
    assert manifest["scenario"]["name"] == "paper-case-study"
    assert manifest["overrides"] == ["duration=5"]
    assert manifest["seed"] == 0 and "git" in manifest and "auvtrack_version" in manifest
    assert "verified_accuracy" in manifest["solver"]
    r = load_result(out / "result.nc")
    assert r.time[-1] == pytest.approx(5.0)
    assert any((out / "figures").glob("*.png")) and any((out / "figures").glob("*.svg"))
    # the report embeds the PNG files just written, byte for byte (each figure drawn once)
    html = (out / "report.html").read_text(encoding="utf-8")
    embedded = dict(re.findall(r'data-figure="([^"]+)" src="data:image/png;base64,([^"]+)"', html))
    pngs = {p.stem: p.read_bytes() for p in (out / "figures").glob("*.png")}
    assert embedded and sorted(embedded) == sorted(pngs)
    for name, data in embedded.items():
        assert base64.b64decode(data) == pngs[name], name


def test_a_diverging_run_exits_1_and_leaves_no_finished_result(tmp_path: Path) -> None:
    """RK4 at 0.2 s is unstable with the paper's K_v (modes up to 63 1/s) and ideal
    actuators (saturating thrusters would bound it): the run diverges, keeps its partial
    result as result-diverged.nc, a manifest saying so, and a report."""
    out = tmp_path / "bad"
    res = CliRunner().invoke(
        app, ["run", "--set", "integrator.dt=0.2", "--set", "integrator.log_interval=0.2",
              "--set", "actuators.mode=ideal",
              "--set", "initial.offset_nu=[0.05, 0, 0, 0, 0, 0]", "-o", str(out)], env=ENV)
    assert res.exit_code == 1, res.output
    assert not (out / "result.nc").exists()
    assert (out / "result-diverged.nc").exists()
    # the file the run streamed into was renamed: nothing unfinished is left beside it
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "diverged" and "non-finite" in manifest["message"]
    assert "FAILED" in (out / "report.html").read_text() or "failed" in (
        out / "report.html").read_text()


def test_a_diverging_run_into_a_used_directory_leaves_only_its_own_result(
    tmp_path: Path,
) -> None:
    """The directory held a completed run, replaced with --overwrite: its result.nc goes
    with the new manifest, so the diverged run leaves nothing that looks finished (load_run
    would prefer result.nc)."""
    out = tmp_path / "reused"
    first = CliRunner().invoke(
        app, ["run", "--no-report", "--set", "duration=0.2", "-o", str(out)], env=ENV
    )
    assert first.exit_code == 0, first.output
    assert (out / "result.nc").exists()
    res = CliRunner().invoke(
        app, ["run", "--no-report", "--set", "integrator.dt=0.2", "--set",
              "integrator.log_interval=0.2", "--set", "actuators.mode=ideal", "--set",
              "initial.offset_nu=[0.05, 0, 0, 0, 0, 0]", "--overwrite", "-o", str(out)],
        env=ENV)
    assert res.exit_code == 1, res.output
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "result-diverged.nc"]
    assert json.loads((out / "manifest.json").read_text())["status"] == "diverged"


def test_bad_input_exits_2(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["run", "--set", "integrator.dtt=1", "-o", str(tmp_path)],
                             env=ENV)
    assert res.exit_code == 2
    assert "did you mean 'dt'" in " ".join(res.output.split())  # however the console wraps
