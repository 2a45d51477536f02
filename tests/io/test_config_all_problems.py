"""A configuration error lists every problem of the file, one a line, each with the file, the
dotted key, the value and what is allowed (io.config.validate; style.md rule 5); the
exception's ``file``, ``key`` and ``value`` are those of the first line."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any

import pytest

from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec, load_scenario
from auvtrack.io.config import validate
from tests.io.test_config_errors import _Scene, base_data, dump_toml


def _lines(err: ConfigError) -> list[str]:
    return str(err).splitlines()


def test_a_vehicle_file_with_three_problems_lists_all_three(tmp_path: Path) -> None:
    data = copy.deepcopy(base_data())
    data["rigid_body"]["mass"] = -5.0
    data["rigid_body"]["r_g"] = [0.0, math.nan, 0.0]
    data["colour"] = "red"
    path = tmp_path / "bad.toml"
    path.write_text(dump_toml(data))
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    err = info.value
    lines = _lines(err)
    assert len(lines) == 3, str(err)
    # the unknown key first (it explains a "missing" one beside it), then the file's order
    assert lines[0].startswith(f"{path}: key 'colour': value 'red': unknown key; allowed keys")
    assert lines[1].startswith(f"{path}: key 'rigid_body.mass': value -5.0: ")
    assert "greater than 0" in lines[1]
    assert lines[2].startswith(f"{path}: key 'rigid_body.r_g': value [0.0, nan, 0.0]: ")
    assert "finite" in lines[2]
    assert "more problem" not in str(err)
    # the attributes are the first problem's
    assert (err.file, err.key, err.value) == (str(path), "colour", "red")


def test_every_override_that_is_wrong_is_named() -> None:
    sets = ["integrator.dtt=0.01", "seed='a'", "integrator.log_interval=-1"]
    with pytest.raises(ConfigError) as info:
        load_scenario("paper-case-study", sets)
    lines = _lines(info.value)
    assert len(lines) == 3, str(info.value)
    assert re.search(r"'integrator\.dtt': value 0\.01: unknown key.*did you mean 'dt'", lines[0])
    keys = [re.findall(r"key '([^']+)'", line)[0] for line in lines]
    assert keys == ["integrator.dtt", "seed", "integrator.log_interval"]
    assert "value 'a'" in lines[1] and "valid integer" in lines[1]
    assert "value -1" in lines[2] and "greater than 0" in lines[2]
    assert all(line.startswith(info.value.file or "?") for line in lines)


def test_the_missing_entries_of_a_sequence_are_one_problem() -> None:
    data: dict[str, Any] = {"name": "x", "initial": {"offset_eta": [1, 2]}}
    with pytest.raises(ConfigError) as info:
        validate(ScenarioSpec, data, file="s.toml")
    assert str(info.value) == (
        "s.toml: key 'initial.offset_eta': value [1, 2]: "
        "too few entries: entries [2], [3], [4], [5] are missing"
    )
    data["initial"]["offset_eta"] = [1, 2, 3, 4, 5]
    single = r"^s\.toml: .*too few entries: entry \[5\] is missing$"
    with pytest.raises(ConfigError, match=single):
        validate(ScenarioSpec, data, file="s.toml")


def test_the_members_of_a_union_of_plain_types_are_alternatives_on_one_line() -> None:
    with pytest.raises(ConfigError) as info:
        validate(_Scene, {"size": "big"}, file="scene.toml")
    (line,) = _lines(info.value)
    assert line.startswith("scene.toml: key 'size': value 'big': ")
    assert re.search(r"valid number.*; or .*valid list", line), line


def test_problems_in_several_entries_of_a_list_and_a_union() -> None:
    data = {
        "shapes": [{"kind": "cone"}, {"radius": 1.0}],
        "main": {"kind": "circle", "radius": -2.0},  # the box member's errors are not listed
    }
    with pytest.raises(ConfigError) as info:
        validate(_Scene, data, file="scene.toml")
    assert _lines(info.value) == [
        "scene.toml: key 'shapes[0].kind': value 'cone': unknown kind; allowed: 'circle', "
        "'box', 'crate'",
        "scene.toml: key 'shapes[1].kind': required key is missing: 'kind' says which entry "
        "this is ('circle', 'box', 'crate')",
        "scene.toml: key 'main.radius': value -2.0: Input should be greater than 0",
    ]
    assert info.value.key == "shapes[0].kind" and info.value.value == "cone"


def test_the_problem_attribute_holds_every_problem_on_one_line() -> None:
    """What a caller that words its own message around ``problem`` (a campaign's "run 3:
    ... (set by ...)") gets: the first problem, then the others in parentheses."""
    with pytest.raises(ConfigError) as info:
        validate(ScenarioSpec, {"name": "x", "seed": "a", "colour": 1}, file="s.toml")
    err = info.value
    assert "\n" not in err.problem
    assert err.problem.startswith("unknown key; allowed keys here: name, description")
    assert err.problem.endswith(
        " (1 more problem: key 'seed': value 'a': Input should be a valid integer, unable to "
        "parse string as an integer)"
    )
    assert str(err).splitlines()[1] == (
        "s.toml: key 'seed': value 'a': Input should be a valid integer, unable to parse "
        "string as an integer"
    )
    with pytest.raises(ConfigError) as info:
        validate(ScenarioSpec, {"name": "x", "seed": "a"}, file="s.toml")
    assert (
        info.value.problem
        == "Input should be a valid integer, unable to parse string as an integer"
    )
