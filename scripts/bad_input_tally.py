"""Tally the corpus of bad inputs (tests/cli/bad_inputs.py) by class.

Runs every case of the corpus in-process, as its test does, classifies what each got
(``tests.cli.bad_inputs.observe``) and prints, in Markdown: the cases by declared class and
by area with how many got their class, the cases that reproduce one of the hardening
issue's original findings (traceback, silent acceptance, hang, destroyed result, vague
message) with what they get now, and every case that did not get its class.

    python scripts/bad_input_tally.py            # print the tally
    python scripts/bad_input_tally.py --write    # and regenerate docs/bad-inputs.md's tally

Exits 1 when a case did not get its declared class. The first run after installing or
editing the package compiles the kernels that the run-failure cases need (minutes).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "src")]
DOC = ROOT / "docs" / "bad-inputs.md"
BEGIN, END = "<!-- tally: begin -->", "<!-- tally: end -->"


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def tally() -> tuple[str, int]:
    """The Markdown tally and the number of cases that did not get their class."""
    os.environ.setdefault("COLUMNS", "250")
    os.environ.setdefault("NO_COLOR", "1")
    from tests.cli.bad_inputs import CASES, EXPECTED, observe_all

    t0 = time.monotonic()
    seen = observe_all(CASES)
    wall = time.monotonic() - t0
    wrong = [(c, o) for c, o in seen if o.klass != c.expect]
    lines = [
        f"{len(CASES)} bad inputs, at commit {_commit()}, in {wall:.0f} s "
        "(`python scripts/bad_input_tally.py`).",
        "",
        "| class | cases | got it | got instead |",
        "|---|---|---|---|",
    ]
    for klass in EXPECTED:
        mine = [(c, o) for c, o in seen if c.expect == klass]
        got = sum(o.klass == klass for _, o in mine)
        other = Counter(o.klass for _, o in mine if o.klass != klass)
        lines.append(
            f"| {klass} | {len(mine)} | {got} | "
            + (", ".join(f"{k} {n}" for k, n in sorted(other.items())) or "-")
            + " |"
        )
    lines += ["", "| area | cases | got their class |", "|---|---|---|"]
    areas: dict[str, list[bool]] = defaultdict(list)
    for c, o in seen:
        areas[c.area].append(o.klass == c.expect)
    for area, oks in sorted(areas.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        lines.append(f"| {area} | {len(oks)} | {sum(oks)} |")
    was = [(c, o) for c, o in seen if c.was]
    lines += [
        "",
        f"Of these, {len(was)} reproduce a finding of the issue; found then as, and answered "
        "now with:",
        "",
        "| found then as | cases | now |",
        "|---|---|---|",
    ]
    by_was: dict[str, list[str]] = defaultdict(list)
    for c, o in was:
        assert c.was is not None
        by_was[c.was].append(o.klass)
    for klass, now in sorted(by_was.items()):
        got = ", ".join(f"{k} {n}" for k, n in sorted(Counter(now).items()))
        lines.append(f"| {klass} | {len(now)} | {got} |")
    if wrong:
        lines += ["", "Cases that did not get their class:", ""]
        for c, o in wrong:
            lines.append(f"- `{c.id}`: expected {c.expect}, got {o.klass} ({o.why})")
    return "\n".join(lines) + "\n", len(wrong)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"regenerate the tally in {DOC}")
    args = parser.parse_args()
    text, n_wrong = tally()
    print(text, end="")
    if args.write:
        doc = DOC.read_text()
        head, rest = doc.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        DOC.write_text(f"{head}{BEGIN}\n{text}{END}{tail}")
        print(f"wrote {DOC}", file=sys.stderr)
    return 1 if n_wrong else 0


if __name__ == "__main__":
    sys.exit(main())
