"""The corpus of bad inputs (hardening issue, "Done when"; ``tests/cli/bad_inputs.py``):
every case gets the answer its class promises (exit code, no traceback, the file, key and
value named, no file left that looks like a finished result, nothing there before changed),
and the classifier that says so can tell each failure the issue found from a clear error."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from tests.cli.bad_inputs import (
    CASES,
    EARLIER,
    EXPECTED,
    FAILURES,
    Case,
    command,
    observe,
    scenario,
)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_each_bad_input_gets_the_answer_of_its_class(case: Case, tmp_path: Path) -> None:
    seen = observe(case, tmp_path)
    assert seen.klass == case.expect, (seen.klass, seen.why, seen.changed, seen.output)


def test_the_corpus_is_large_and_each_case_is_declared_once() -> None:
    assert len(CASES) >= 60
    ids = [c.id for c in CASES]
    assert len(set(ids)) == len(ids)
    assert {c.expect for c in CASES} == set(EXPECTED)
    assert {c.was for c in CASES if c.was} <= set(FAILURES)
    # every bad input names what it is about
    assert [c.id for c in CASES if not c.names] == []
    assert Counter(c.area for c in CASES).most_common(1)[0][1] < len(CASES) / 2


# ------------------------------------------------------- the classifier can fail


def test_a_good_input_declared_bad_is_a_silent_acceptance(tmp_path: Path) -> None:
    case = Case("good", "check", command("--version"), "bad input")
    assert observe(case, tmp_path).klass == "silent acceptance"


def test_a_message_without_the_names_is_vague(tmp_path: Path) -> None:
    case = Case(
        "vague", "check", scenario("durration = 10.0\n"), "bad input", ("no-such-word",)
    )
    seen = observe(case, tmp_path)
    assert seen.klass == "vague message" and "no-such-word" in seen.why
    # the same input with the key it names is a clear error
    clear = Case("clear", "check", scenario("durration = 10.0\n"), "bad input", ("durration",))
    assert observe(clear, tmp_path / "again").klass == "bad input"


def test_a_wrong_count_of_error_lines_is_vague(tmp_path: Path) -> None:
    case = Case("count", "check", scenario("durration = 10.0\n"), "bad input", (), lines=2)
    assert observe(case, tmp_path).klass == "vague message"


def test_a_traceback_is_seen(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import auvtrack.cli.run as cli_run

    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli_run, "preflight", broken)
    case = Case("bug", "check", command("run", "--dry-run", "-o", "{d}/out"), "bad input")
    assert observe(case, tmp_path).klass == "traceback"


def test_a_changed_earlier_file_is_a_destroyed_result(tmp_path: Path) -> None:
    """``--overwrite`` is told to replace the earlier run: the classifier must see it go
    (a refused run that did this would be a destroyed result)."""
    case = Case(
        "destroyed",
        "check",
        command(
            "simulate", "--duration", "0.1", "--overwrite", "-o", "{d}/out", files=EARLIER
        ),
        "bad input",
    )
    seen = observe(case, tmp_path)
    assert seen.klass == "destroyed result"
    assert "out/result.nc" in seen.changed


def test_a_hang_is_seen(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    import auvtrack.cli.run as cli_run

    monkeypatch.setattr(cli_run, "preflight", lambda *a, **k: time.sleep(30.0))
    case = Case("hang", "check", command("run", "--dry-run", "-o", "{d}/out"), "bad input")
    t0 = time.monotonic()
    assert observe(case, tmp_path, limit_s=0.5).klass == "hang"
    assert time.monotonic() - t0 < 5.0


def test_the_tally_in_the_docs_counts_the_corpus_as_it_is() -> None:
    """docs/bad-inputs.md's tally (scripts/bad_input_tally.py --write) is of this corpus:
    its case count and its counts by class and by the issue's classes (its times and
    commit are the run's own)."""
    doc = (Path(__file__).parents[2] / "docs" / "bad-inputs.md").read_text()
    tally = doc.split("<!-- tally: begin -->", 1)[1].split("<!-- tally: end -->", 1)[0]
    assert tally.lstrip().startswith(f"{len(CASES)} bad inputs, at commit ")
    for klass, n in Counter(c.expect for c in CASES).items():
        assert f"\n| {klass} | {n} | {n} | - |" in tally, klass
    for klass, n in Counter(c.was for c in CASES if c.was).items():
        assert f"\n| {klass} | {n} | bad input {n} |" in tally, klass
