"""Ctrl-C during a campaign on local Dask workers, for real (hardening issue, item 2): the
command runs as a subprocess in its own process group, as a terminal's foreground job, and
SIGINT goes to the whole group (the campaign's process and its workers) once some runs are
recorded. Until commit 1892130 this was tried by hand only; ``test_cli_faults`` covers a
serial campaign with a KeyboardInterrupt raised inside it.

What must hold: exit 130; one line saying how many runs are recorded (as many as the
results directory holds), where, and that the same command resumes; no traceback (from
the workers or the cluster); no process of the group left once the command has exited; and
a rerun that completes the campaign with the table of an uninterrupted serial run.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvtrack.errors import ExitCode
from auvtrack.experiments.campaign import PARTS, _finished, read_results, run_campaign
from tests.cli._cli import ENV, invoke
from tests.experiments._campaign import stable

ROOT = Path(__file__).resolve().parents[2]

#: Eight runs of 20 s of the case study, one per batch: each a part file of its own as it
#: finishes, long enough that the interrupt lands while runs are still to do. The same
#: actuators and integrator as the case study (their kernels cached by the other tests).
CAMPAIGN = """
name = "sigint"
scenario = "paper-case-study"
overrides = ["duration=20", "output.figures=false", "output.report=false"]
samples = 8
seed = 5

[[parameters]]
name = "mass"
distribution = "uniform"
low = 10.0
high = 60.0

[derived]
variations = '[{ kind = "sample_pickup", time = 5.0, mass = $mass, position = [1.0, 0.0, 0.4] }]'

[execution]
batch_size = 1
"""


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a process we may not signal is alive
        return True
    return True


def _group_members(pgid: int) -> str:
    out = subprocess.run(
        ["ps", "-o", "pid,pgid,args", "-e"], capture_output=True, text=True, check=False
    ).stdout
    return "\n".join(line for line in out.splitlines() if line.split()[1:2] == [str(pgid)])


@pytest.mark.slow
def test_sigint_to_a_campaign_on_two_workers(tmp_path: Path) -> None:
    camp = tmp_path / "sigint.toml"
    camp.write_text(CAMPAIGN)
    out = tmp_path / "results"
    env = {
        **os.environ,
        **ENV,
        "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)]),
    }
    cmd = [sys.executable, "-m", "auvtrack.cli.main", "campaign", str(camp), "-o", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "2"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    pgid = proc.pid
    try:
        parts = out / PARTS
        # the cluster's start and the warm-up (after an edit of the package, the kernels'
        # compilation: minutes)
        deadline = time.monotonic() + 900.0
        while time.monotonic() < deadline and proc.poll() is None:
            if parts.is_dir() and any(parts.glob("part-*.parquet")):
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()[0]
        assert parts.is_dir() and any(parts.glob("part-*.parquet")), "no run recorded in time"
        os.killpg(pgid, signal.SIGINT)  # what Ctrl-C in a terminal does
        output, _ = proc.communicate(timeout=60)
        # the workers and nannies go with the command; give them a moment to exit
        gone_by = time.monotonic() + 15.0
        while _group_alive(pgid) and time.monotonic() < gone_by:
            time.sleep(0.1)
        left = _group_members(pgid) if _group_alive(pgid) else ""
    finally:
        if proc.poll() is None or _group_alive(pgid):
            os.killpg(pgid, signal.SIGKILL)  # only the group started here
            proc.wait()
    assert not left, f"processes of the campaign left after it exited:\n{left}"
    assert proc.returncode == ExitCode.INTERRUPTED, output
    assert "Traceback" not in output, output
    assert "Exception ignored" not in output, output
    recorded = len(_finished(out / PARTS))
    assert 1 <= recorded < 8, output
    lines = [line for line in output.splitlines() if line.startswith("interrupted")]
    assert lines == [
        f"interrupted: {recorded} of 8 runs recorded in {out}; resumable: run the same "
        f"command again (auvtrack campaign {camp} -o {out}) to run the others"
    ], output

    # the same command resumes (serially here) and completes
    res = invoke("campaign", str(camp), "-o", str(out), "--workers", "0")
    assert res.exit_code == ExitCode.OK, res.output
    assert re.search(rf"executed now\W+{8 - recorded} \({recorded} done before\)", res.output)
    serial = run_campaign(camp, tmp_path / "serial", workers=0)
    assert serial.complete
    resumed = stable(read_results(out))
    assert len(resumed) == 8
    assert resumed.equals(stable(read_results(serial.directory))), (resumed, serial)


def test_the_interrupted_line_counts_what_the_directory_holds(tmp_path: Path) -> None:
    """The count of the line is the directory's, not the progress report's: a batch written
    just before the Ctrl-C and not yet reported counts (the first run of the test above
    read '0 of 8 runs recorded' with a part file written)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from auvtrack.cli.campaign import _recorded

    out = tmp_path / "results"
    assert _recorded(out, 0) == 0  # nothing there, nothing reported
    (out / PARTS).mkdir(parents=True)
    pq.write_table(pa.table({"index": [0, 1]}), out / PARTS / "part-0000000-0000001.parquet")
    assert _recorded(out, 0) == 2
    assert _recorded(out, 2) == 2
    (out / PARTS / "part-0000002-0000002.parquet").write_bytes(b"half written")
    assert _recorded(out, 1) == 1  # unreadable: as reported
