"""The comparison table of the tutorial in docs/python-controllers.md, made by following the
tutorial: the two files are taken from the page as written (the code blocks headed
``# my-study/...``), put in a fresh folder, and the page's ``auvtrack compare`` command is
run there as the page gives it (the whole mission). Prints the table as the command
prints it; with ``--write`` it also replaces the table in the page (between its
``tutorial-compare`` markers) with the date, the version and the command that made it.

Run: python docs/scripts/tutorial_compare.py [--write]   (a minute or two once compiled)
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import shlex
import tempfile
import textwrap
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "python-controllers.md"
START, END = "<!-- tutorial-compare:start -->", "<!-- tutorial-compare:end -->"


def tutorial_files(text: str) -> dict[str, str]:
    """The files of the tutorial: name -> body of each code block whose first line is
    ``# my-study/NAME``."""
    blocks = re.findall(r"```(?:python|toml)\n(# my-study/(\S+)\n.*?)```", text, re.S)
    return {name: body for body, name in blocks}


def compare_command(text: str) -> list[str]:
    """The arguments of the page's ``auvtrack compare`` command (its bash block)."""
    found = re.findall(r"```bash\n(auvtrack compare [^\n]*)\n```", text)
    if len(found) != 1:
        raise SystemExit(f"expected one auvtrack compare block in {PAGE}, found {len(found)}")
    return shlex.split(found[0])[1:]


def table_of(output: str) -> str:
    """The table ``auvtrack compare`` printed: its lines up to the note under it."""
    lines = output.splitlines()
    end = next(i for i, line in enumerate(lines) if line.startswith("settle:"))
    return "\n".join(line.rstrip() for line in lines[:end])


def run_tutorial(extra: list[str] | None = None) -> tuple[list[str], str]:
    """Follow the tutorial in a temporary folder; the command's arguments and its table."""
    from typer.testing import CliRunner

    from auvtrack.cli.main import app

    text = PAGE.read_text(encoding="utf-8")
    args = compare_command(text) + list(extra or [])
    here = Path.cwd()
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "my-study").mkdir()
        for name, body in tutorial_files(text).items():
            (Path(tmp) / "my-study" / name).write_text(body, encoding="utf-8")
        os.chdir(tmp)
        try:
            res = CliRunner().invoke(app, [*args, "-o", "cmp"], env={"NO_COLOR": "1"})
        finally:
            os.chdir(here)
    if res.exit_code != 0:
        raise SystemExit(f"auvtrack {shlex.join(args)} failed:\n{res.output}")
    return args, table_of(res.output)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"put the table into {PAGE.name}")
    opts = parser.parse_args()
    import auvtrack

    args, table = run_tutorial()
    print(table)
    if not opts.write:
        return
    text = PAGE.read_text(encoding="utf-8")
    if text.count(START) != 1 or text.count(END) != 1:
        raise SystemExit(f"{PAGE} needs one {START} and one {END}")
    day = datetime.datetime.now(datetime.UTC).date().isoformat()
    said = textwrap.fill(
        f"`python docs/scripts/tutorial_compare.py --write` ran `auvtrack {shlex.join(args)}` "
        f"in a folder holding the two files above, as written, on {day} (auvtrack "
        f"{auvtrack.__version__}); it printed:",
        width=92,
        break_long_words=False,
        break_on_hyphens=False,
    )
    block = f"{START}\n{said}\n\n```text\n{table}\n```\n{END}"
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    PAGE.write_text(head + block + tail, encoding="utf-8")
    print(f"wrote the table into {PAGE}")


if __name__ == "__main__":
    main()
