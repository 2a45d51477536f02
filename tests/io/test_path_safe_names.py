"""Names that become paths (issue 23, items 6 and 10): the ``name`` of a scenario, a
campaign and a mission is one path component (``auvtrack.io.config.PathSafeName``), so a
scenario named ``../../escaped`` cannot put its run directory outside ``runs/``; a scenario
file without ``name`` takes its file's stem, checked by the same rule.

Every bad file is the shipped one with only its top-level ``name`` changed, so each error
comes from the name; the error is a ConfigError naming the file, the key ``name``, the value
and what is allowed.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from auvtrack.cli.main import app
from auvtrack.cli.run import default_output
from auvtrack.errors import ConfigError
from auvtrack.experiments.campaign import load_campaign, shipped_campaigns
from auvtrack.experiments.scenario import ScenarioSpec, load_scenario, shipped_scenarios
from auvtrack.guidance.mission import load_mission, shipped_missions
from auvtrack.io.config import NAME_MAX_BYTES, NAME_MAX_CHARS, NAME_RULE

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}

#: kind -> (a shipped file, its loader returning the loaded name)
KINDS: dict[str, tuple[Path, Callable[[Path], str]]] = {
    "scenario": (shipped_scenarios()["paper-case-study"], lambda p: load_scenario(p)[0].name),
    "campaign": (shipped_campaigns()["mass-and-sloshing"], lambda p: load_campaign(p)[0].name),
    "mission": (shipped_missions()["sampling"], lambda p: load_mission(p).name),
}

#: (name, the start of the problem the error states): one per rule
BAD = [
    ("", "empty"),
    ("x" * (NAME_MAX_CHARS + 1), f"too long ({NAME_MAX_CHARS + 1} characters"),
    ("\u00e9" * (NAME_MAX_BYTES // 2 + 1), f"too long ({NAME_MAX_BYTES // 2 + 1} characters"),
    ("../../escaped", "contains '/'"),
    ("runs/x", "contains '/'"),
    ("/abs", "contains '/'"),
    ("a\\b", "contains '\\\\'"),
    ("C:x", "contains ':'"),
    ("..", "contains '..'"),
    ("a..b", "contains '..'"),
    (".", "starts with '.'"),
    (".hidden", "starts with '.'"),
    ("-rf", "starts with '-'"),
    (" lead", "has leading or trailing whitespace"),
    ("trail ", "has leading or trailing whitespace"),
    ("tab\there", "contains the control or format character '\\t'"),
    ("esc\u001bhere", "contains the control or format character '\\x1b'"),
    ("zero\u200bwidth", "contains the control or format character '\\u200b'"),
    ("bidi\u202eflip", "contains the control or format character '\\u202e'"),
]
GOOD = [
    "paper-case-study",
    "bluerov2 case 2",
    "Pr\u00fcfung_1.v2",
    "x" * NAME_MAX_CHARS,
    "\u00e9" * (NAME_MAX_BYTES // 2),
]


def _with_name(kind: str, name: str | None, folder: Path, stem: str = "case") -> Path:
    """The shipped file of ``kind`` with its top-level ``name`` set to ``name`` (left out
    for None), written to ``folder/<stem>.toml``."""
    shipped, _ = KINDS[kind]
    text = shipped.read_text(encoding="utf-8")
    line = re.search(r"^name = .*$", text, flags=re.MULTILINE)
    # the top-level one: no table header above it
    assert line is not None and not re.search(r"^\s*\[", text[: line.start()], re.M), shipped
    # a JSON string with only ASCII in it is a TOML basic string with the same value
    new = "" if name is None else f"name = {json.dumps(name)}"
    path = folder / f"{stem}.toml"
    path.write_text(text[: line.start()] + new + text[line.end() :], encoding="utf-8")
    return path


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize(("name", "problem"), BAD, ids=[repr(n)[:24] for n, _ in BAD])
def test_a_name_that_is_not_one_path_component_is_refused(
    kind: str, name: str, problem: str, tmp_path: Path
) -> None:
    path = _with_name(kind, name, tmp_path)
    with pytest.raises(ConfigError, match=re.escape(problem) + ".*" + re.escape(NAME_RULE)) as exc:
        KINDS[kind][1](path)
    assert (exc.value.file, exc.value.key, exc.value.value) == (str(path), "name", name)
    assert str(exc.value).startswith(f"{path}: key 'name': value ")


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("name", GOOD)
def test_names_with_spaces_dots_and_letters_beyond_ascii_pass(
    kind: str, name: str, tmp_path: Path
) -> None:
    assert KINDS[kind][1](_with_name(kind, name, tmp_path)) == name


def test_the_shipped_scenarios_campaigns_and_missions_all_load() -> None:
    for name in shipped_scenarios():
        assert load_scenario(name)[0].name == name
    for name in shipped_campaigns():
        assert load_campaign(name)[0].name == name
    for name in shipped_missions():
        assert load_mission(name).name == name


def test_a_scenario_without_a_name_takes_its_file_stem(tmp_path: Path) -> None:
    path = _with_name("scenario", None, tmp_path, stem="bluerov2 case 2")
    spec, file = load_scenario(path)
    assert (spec.name, file) == ("bluerov2 case 2", str(path))
    # an explicit name, and --set name=..., still win over the stem
    assert load_scenario(_with_name("scenario", "mine", tmp_path))[0].name == "mine"
    assert load_scenario(path, ["name=other"])[0].name == "other"


@pytest.mark.parametrize(
    ("stem", "problem"),
    [(".hidden", "starts with '.'"), ("-rf", "starts with '-'"), ("a..b", "contains '..'")],
)
def test_a_file_stem_taken_as_the_name_obeys_the_same_rule(
    stem: str, problem: str, tmp_path: Path
) -> None:
    path = _with_name("scenario", None, tmp_path, stem=stem)
    with pytest.raises(ConfigError, match=re.escape(f"key 'name': value '{stem}': {problem}")):
        load_scenario(path)


def test_a_name_set_from_the_command_line_obeys_the_rule(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=re.escape("key 'name': value '../up': contains '/'")):
        load_scenario("paper-case-study", ["name=../up"])


def test_auvtrack_run_refuses_an_escaping_name_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a short run: without the rule it would finish quickly and write ../../escaped-<time>
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    path = _with_name("scenario", "../../escaped", cwd, stem="escape")
    before = sorted(tmp_path.rglob("*"))
    monkeypatch.chdir(cwd)
    res = CliRunner().invoke(
        app, ["run", "--no-report", "--set", "duration=0.2", path.name], env=ENV
    )
    assert res.exit_code == 2, res.output
    assert "key 'name': value '../../escaped': contains '/'" in res.output
    assert "a name becomes a file or directory name" in res.output
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("name", ["../x", "a/b", "/abs", "..", "a\\b"])
def test_default_output_refuses_a_directory_not_directly_inside_runs(name: str) -> None:
    # a spec built without validation: default_output's own check is the last guard
    spec = ScenarioSpec.model_construct(name=name)
    with pytest.raises(ConfigError, match=r"would not be directly inside runs/") as exc:
        default_output(spec)
    assert (exc.value.key, exc.value.value) == ("name", name)


def test_default_output_is_one_directory_inside_runs() -> None:
    out = default_output(load_scenario()[0])
    assert out.parent == Path("runs") and out.name.startswith("paper-case-study-")
