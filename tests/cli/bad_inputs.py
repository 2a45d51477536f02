"""The corpus of bad inputs a user can give ``auvtrack`` (hardening issue, "Done when": a
tally of the bad inputs tried, by class), in one table.

Each :class:`Case` writes its input files into an empty folder, gives the command line, and
declares the class of answer it must get:

* ``bad input``: exit 2 (:attr:`~auvtrack.errors.ExitCode.BAD_INPUT`) and one ``error:``
  line (more where the input has several problems) holding what it must name: the file, the
  key, the value;
* ``usage error``: exit 2 from the command-line parser (click's ``Error`` box), naming the
  option, the argument or the command;
* ``run failed``: exit 1 (:attr:`~auvtrack.errors.ExitCode.RUN_FAILED`), the status and its
  reason in one line, only the partial result ``result-<status>.nc`` left.

:func:`observe` runs a case in-process (``tests/cli/_cli.py``'s environment) and classifies
what came back, independently of the declared class, into one of those three or one of the
failure classes the issue found (:data:`FAILURES`): a traceback, a silent acceptance (exit
0), a hang (no answer within :data:`LIMIT_S`), a destroyed result (a file that was there
before changed or gone), a left result (a file that looks finished written by a refused
command), a vague message (the right code without the names), or another exit code. The
corpus test (``test_bad_input_corpus.py``) asserts that every case gets its declared class;
``scripts/bad_input_tally.py`` prints the tally (docs/bad-inputs.md).

``was`` records, for a case that reproduces one of the issue's original findings, the class
it was found in then (before the hardening commits named there).
"""

from __future__ import annotations

import signal
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.cli._cli import error_lines, invoke

#: The answers a bad input may get.
EXPECTED = ("bad input", "usage error", "run failed")
#: What the issue found instead (and what :func:`observe` can report).
FAILURES = (
    "traceback",
    "silent acceptance",
    "hang",
    "destroyed result",
    "left result",
    "vague message",
    "other exit code",
)
#: Seconds a case may take before it counts as a hang (a refused input takes well under 1 s;
#: the cases that run take a few seconds once the kernels are compiled, minutes before).
LIMIT_S = 600.0
#: Files that look like a finished result, which a refused command must not leave.
FINISHED = (
    "result.nc",
    "manifest.json",
    "report.html",
    "results.parquet",
    "compare.json",
    "compare.png",
    "mission.png",
    "series.zarr",
    "campaign.json",
    "run.mcap",
)


@dataclass(frozen=True)
class Case:
    """One bad input.

    Attributes
    ----------
    id : str
        Short name (the test id).
    area : str
        What kind of input it is (scenario, vehicle, mission, campaign, --set, paths, names,
        controller, faults, options, run directory).
    make : callable
        ``make(folder) -> argv``: writes the input files into ``folder`` and gives the
        command line.
    expect : str
        One of :data:`EXPECTED`.
    names : tuple of str
        What the message must hold (``{d}``: the folder), as written.
    was : str, optional
        The class of :data:`FAILURES` the issue found this input in, if it is one of them.
    lines : int
        ``error:`` lines expected (a file with several problems lists each).
    """

    id: str
    area: str
    make: Callable[[Path], list[str]]
    expect: str
    names: tuple[str, ...] = ()
    was: str | None = None
    lines: int = 1


@dataclass
class Observed:
    """What a case got: its class (one of :data:`EXPECTED` or :data:`FAILURES`), the exit
    code, the output, and why it is that class."""

    klass: str
    code: int | None
    output: str
    why: str = ""
    changed: list[str] = field(default_factory=list)


class _Hung(BaseException):
    """Raised by the timer in a case that takes too long (a BaseException: the command's
    own guard, which catches Exception, lets it through)."""


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for p in folder.rglob("*"):
        rel = str(p.relative_to(folder))
        out[rel] = p.read_bytes() if p.is_file() else None
    return out


def _looks_finished(rel: str) -> bool:
    parts = Path(rel).parts
    return any(part in FINISHED for part in parts) or (
        "figures" in parts and rel.endswith((".png", ".svg"))
    )


def observe(case: Case, folder: Path, limit_s: float = LIMIT_S) -> Observed:
    """Run ``case`` in ``folder`` (empty) and classify what it got."""
    argv = case.make(folder)
    before = _snapshot(folder)
    previous = signal.signal(signal.SIGALRM, _raise_hung)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    try:
        res = invoke(*argv)
    except _Hung:
        return Observed("hang", None, "", f"no answer within {limit_s:g} s")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    code, output = int(res.exit_code), str(res.output)
    after = _snapshot(folder)
    escaped = res.exception is not None and not isinstance(res.exception, SystemExit)
    if "Traceback" in output or code == 70 or escaped:
        return Observed("traceback", code, output, repr(res.exception))
    destroyed = [k for k, v in before.items() if after.get(k, b"\0gone") != v]
    if destroyed:
        return Observed("destroyed result", code, output, "", destroyed)
    if code == 0:
        return Observed("silent acceptance", code, output, "exit 0")
    new = [k for k in after if k not in before]
    # a failed run keeps its manifest beside result-<status>.nc
    left = [k for k in new if _looks_finished(k) and not (code == 1 and k.endswith(".json"))]
    if left:
        return Observed("left result", code, output, "", left)
    names = [n.format(d=folder) for n in case.names]
    if code == 2 and "Usage:" in output and "Error" in output:
        klass, text = "usage error", " ".join(output.split())
        lines_ok = True
    elif code == 2:
        klass = "bad input"
        lines = error_lines(output)
        text = "\n".join(lines)
        lines_ok = len(lines) == case.lines
    elif code == 1:
        klass = "run failed"
        lines = [x for x in output.splitlines() if x.split(":", 1)[0] in STATUSES]
        text = "\n".join(lines)
        lines_ok = len(lines) == 1 and any(Path(k).name.startswith("result-") for k in new)
    else:
        return Observed("other exit code", code, output, f"exit {code}")
    missing = [n for n in names if n not in text]
    if missing or not lines_ok:
        why = f"missing {missing}" if missing else "not the expected number of lines"
        return Observed("vague message", code, output, why)
    return Observed(klass, code, output)


def _raise_hung(signum: int, frame: Any) -> None:
    raise _Hung


#: Statuses of a run that did not complete (auvtrack.sim.result).
STATUSES = ("diverged", "failed", "non_finite", "stopped")


def observe_all(cases: list[Case] | None = None) -> list[tuple[Case, Observed]]:
    """Every case of the corpus, each in a folder of its own."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, case in enumerate(cases if cases is not None else CASES):
            folder = Path(tmp) / f"{k:03d}"
            folder.mkdir()
            out.append((case, observe(case, folder)))
    return out


# ----------------------------------------------------------------------------- builders


def _write(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


#: A run short enough to take a second if a case's input were accepted.
SHORT = "duration = 0.2\n"
NO_FILES = "[output]\nfigures = false\nreport = false\n"


def scenario(text: str | bytes, *args: str, name: str = "s.toml") -> Callable[[Path], list[str]]:
    """``auvtrack run s.toml -o out --no-report`` with ``text`` as the file."""

    def make(d: Path) -> list[str]:
        path = _write(d, name, text)
        return ["run", str(path), "-o", str(d / "out"), "--no-report", *args]

    return make


def sets(*overrides: str, extra: tuple[str, ...] = ()) -> Callable[[Path], list[str]]:
    """``auvtrack run --set ...`` on a short copy of the case study."""

    def make(d: Path) -> list[str]:
        argv = ["run", "--duration", "0.2", "-o", str(d / "out"), "--no-report", *extra]
        for o in overrides:
            argv += ["--set", o]
        return argv

    return make


def shipped(kind: str, name: str) -> str:
    import auvtrack

    return (Path(auvtrack.__file__).parent / "data" / kind / f"{name}.toml").read_text()


def vehicle(old: str, new: str, base: str = "bluerov2-heavy") -> Callable[[Path], list[str]]:
    """``auvtrack simulate v.toml`` on a copy of a shipped vehicle with ``old`` replaced."""

    def make(d: Path) -> list[str]:
        text = shipped("vehicles", base)
        assert old in text, old
        path = _write(d, "v.toml", text.replace(old, new, 1))
        return ["simulate", str(path), "--duration", "0.1", "-o", str(d / "out")]

    return make


def mission(old: str, new: str, base: str = "bluerov2-sampling") -> Callable[[Path], list[str]]:
    """``auvtrack track --mission m.toml`` on a copy of a shipped mission."""

    def make(d: Path) -> list[str]:
        text = shipped("missions", base)
        assert old in text, old
        path = _write(d, "m.toml", text.replace(old, new, 1))
        return ["track", "bluerov2-heavy", "--mission", str(path), "-o", str(d / "out")]

    return make


CAMPAIGN = (
    'name = "c"\nscenario = "paper-case-study"\n'
    'overrides = ["duration=0.2", "output.figures=false", "output.report=false"]\n'
    "samples = 2\n"
)


def campaign(text: str | bytes, *args: str) -> Callable[[Path], list[str]]:
    """``auvtrack campaign c.toml -o out --workers 0`` with ``text`` as the file."""

    def make(d: Path) -> list[str]:
        path = _write(d, "c.toml", text)
        return ["campaign", str(path), "-o", str(d / "out"), "--workers", "0", *args]

    return make


def command(*argv: str, files: Any = None) -> Callable[[Path], list[str]]:
    """Any command line, ``{d}`` standing for the folder; ``files`` written first (a name
    ending in ``/`` is a folder)."""

    def make(d: Path) -> list[str]:
        for name, text in (files or {}).items():
            if name.endswith("/"):
                (d / name).mkdir(parents=True, exist_ok=True)
            else:
                _write(d, name, text)
        return [a.format(d=d) for a in argv]

    return make


#: An earlier run's files, as a run directory holds them (contents are markers: a refused
#: command must leave them as they are).
EARLIER = {
    "out/result.nc": b"earlier result",
    "out/manifest.json": b'{"earlier": true}',
    "out/report.html": b"<p>earlier</p>",
}

PY_CONTROLLER = '''
import numpy as np


class Hold:
    def __init__(self, gain=1.0):
        self.gain = gain

    def reset(self, setup):
        pass

    def update(self, t, m):
        return np.zeros(6)
'''


def python_controller(
    obj: str, code: str | None = PY_CONTROLLER, extra: str = ""
) -> Callable[[Path], list[str]]:
    text = (
        f'{SHORT}[controller]\nkind = "python"\nobject = "{obj}"\nrate_hz = 20.0\n{extra}'
        f"{NO_FILES}"
    )

    def make(d: Path) -> list[str]:
        if code is not None:
            _write(d, "ctl.py", code)
        return scenario(text)(d)

    return make


# ----------------------------------------------------------------------------- the corpus

S = "{d}/s.toml"  # the scenario file of scenario(...)
V = "{d}/v.toml"
M = "{d}/m.toml"
C = "{d}/c.toml"

CASES: list[Case] = [
    # --- scenario files: keys, types, values
    Case("scenario-unknown-key", "scenario", scenario(f"durration = 10.0\n{NO_FILES}"),
         "bad input", (S, "durration", "duration")),
    Case("scenario-unknown-nested-key", "scenario",
         scenario(f"{SHORT}[integrator]\ndtt = 0.01\n{NO_FILES}"),
         "bad input", (S, "integrator.dtt")),
    Case("scenario-duration-string", "scenario", scenario(f'duration = "long"\n{NO_FILES}'),
         "bad input", (S, "duration", "'long'")),
    Case("scenario-duration-negative", "scenario", scenario(f"duration = -5.0\n{NO_FILES}"),
         "bad input", (S, "duration", "-5.0")),
    Case("scenario-duration-nan", "scenario", scenario(f"duration = nan\n{NO_FILES}"),
         "bad input", (S, "duration", "nan")),
    Case("scenario-integrator-kind", "scenario",
         scenario(f'{SHORT}[integrator]\nkind = "euler"\n{NO_FILES}'),
         "bad input", (S, "integrator.kind", "euler")),
    Case("scenario-log-interval-zero", "scenario",
         scenario(f"{SHORT}[integrator]\nlog_interval = 0.0\n{NO_FILES}"),
         "bad input", (S, "integrator.log_interval")),
    Case("scenario-dt-and-preset", "scenario",
         scenario(f'{SHORT}[integrator]\ndt = 0.01\npreset = "fast"\n{NO_FILES}'),
         "bad input", (S, "integrator", "preset")),
    Case("scenario-negative-seed", "scenario", scenario(f"{SHORT}seed = -1\n{NO_FILES}"),
         "bad input", (S, "seed", "-1"), was="silent acceptance"),
    Case("scenario-initial-eta-length", "scenario",
         scenario(f"{SHORT}[initial]\neta = [0.0, 0.0, 0.0, 0.0, 0.0]\n{NO_FILES}"),
         "bad input", (S, "initial.eta")),
    Case("scenario-initial-nu-without-eta", "scenario",
         scenario(f"{SHORT}[initial]\nnu = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]\n{NO_FILES}"),
         "bad input", (S, "initial.nu"), was="silent acceptance"),
    Case("scenario-initial-offset-nan", "scenario",
         scenario(f"{SHORT}[initial]\noffset_eta = [0.0, nan, 0.0, 0.0, 0.0, 0.0]\n{NO_FILES}"),
         "bad input", (S, "initial.offset_eta", "nan"), was="silent acceptance"),
    Case("scenario-variation-after-end", "scenario",
         scenario(f'{SHORT}[[variations]]\nparameter = "mass"\nkind = "constant"\ndelta = 10.0\n'
                  f"start = 700.0\n{NO_FILES}"),
         "bad input", (S, "variations[0].start", "700"), was="silent acceptance"),
    Case("scenario-variation-negative-mass", "scenario",
         scenario(f'{SHORT}[[variations]]\nparameter = "mass"\nkind = "constant"\n'
                  f"delta = -5000.0\n{NO_FILES}"),
         "bad input", (S, "variations[0].delta", "mass")),
    Case("scenario-variation-unknown-kind", "scenario",
         scenario(f"{SHORT}[[variations]]\nkind = \"teleport\"\ntime = 0.1\n{NO_FILES}"),
         "bad input", (S, "variations[0]", "teleport")),
    Case("scenario-toml-syntax", "scenario", scenario("duration = = 3\n"),
         "bad input", (S, "line 1")),
    Case("scenario-not-utf8", "scenario", scenario(b'description = "caf\xe9"\n'),
         "bad input", (S, "UTF-8", "0xe9"), was="traceback"),
    Case("scenario-is-a-directory", "paths", command("run", "{d}/s.toml", "-o", "{d}/out",
                                                     files={"s.toml/": ""}),
         "bad input", (S, "directory"), was="traceback"),
    Case("scenario-missing-file", "paths", command("run", "{d}/nothere.toml", "-o", "{d}/out"),
         "bad input", ("{d}/nothere.toml",)),
    Case("scenario-unknown-shipped-name", "names", command("run", "no-such-scenario"),
         "bad input", ("no-such-scenario", "paper-case-study")),
    Case("scenario-table-is-a-number", "scenario", scenario(f"{SHORT}integrator = 3\n"),
         "bad input", (S, "integrator", "3")),
    # --- names that become paths
    Case("scenario-name-escapes", "names",
         scenario(f'name = "../../escaped"\n{SHORT}{NO_FILES}'),
         "bad input", (S, "name", "../../escaped"), was="silent acceptance"),
    Case("scenario-name-control-character", "names",
         scenario(f'name = "a\\u0007b"\n{SHORT}{NO_FILES}'),
         "bad input", (S, "name")),
    Case("scenario-stem-is-not-a-name", "names",
         scenario(f"{SHORT}{NO_FILES}", name=".hidden.toml"),
         "bad input", ("name", ".hidden")),
    # --- the files a scenario names
    Case("scenario-unknown-vehicle", "scenario",
         scenario(f'vehicle = "nautilus"\n{SHORT}{NO_FILES}'),
         "bad input", ("nautilus", "rexrov")),
    Case("scenario-vehicle-file-missing", "paths",
         scenario(f'vehicle = "sub/v.toml"\n{SHORT}{NO_FILES}'),
         "bad input", ("{d}/sub/v.toml",)),
    Case("scenario-vehicle-is-a-directory", "paths",
         command("run", "{d}/s.toml", "-o", "{d}/out",
                 files={"v.toml/": "", "s.toml": f'vehicle = "v.toml"\n{SHORT}'}),
         "bad input", ("{d}/v.toml", "directory"), was="traceback"),
    Case("scenario-unknown-mission", "scenario",
         scenario(f'mission = "moonwalk"\n{SHORT}{NO_FILES}'),
         "bad input", ("moonwalk", "sampling")),
    Case("scenario-heavy-samples-on-a-small-vehicle", "scenario",
         scenario(f'vehicle = "bluerov2-heavy"\nmission = "sampling"\n{SHORT}{NO_FILES}'),
         "bad input", ("sampling.toml", "events[", "mass"), was="silent acceptance"),
    Case("scenario-unknown-gains-preset", "controller",
         scenario(f'{SHORT}[controller]\ngains = "turbo"\n{NO_FILES}'),
         "bad input", ("turbo", "controller.gains")),
    Case("scenario-gains-file-unknown-key", "controller",
         command("run", "{d}/s.toml", "-o", "{d}/out", "--no-report",
                 files={"g.toml": 'name = "g"\nK_pp = 1.0\n',
                        "s.toml": f'{SHORT}[controller]\ngains = "g.toml"\n'}),
         "bad input", ("{d}/g.toml", "K_pp")),
    Case("scenario-unknown-thruster-model", "scenario",
         scenario(f'{SHORT}[actuators]\nmode = "full"\n[actuators.full]\n'
                  f'thruster_model = "warp-drive"\n{NO_FILES}'),
         "bad input", ("warp-drive", "t200")),
    # --- controllers
    Case("controller-unknown-kind", "controller",
         scenario(f'{SHORT}[controller]\nkind = "lqr"\n{NO_FILES}'),
         "bad input", (S, "controller", "lqr")),
    Case("controller-negative-gamma-scale", "controller",
         scenario(f"{SHORT}[controller]\ngamma_scale = -1.0\n{NO_FILES}"),
         "bad input", (S, "controller.gamma_scale", "-1.0")),
    Case("controller-python-file-missing", "controller", python_controller("nope.py:Hold", None),
         "bad input", ("{d}/nope.py", "controller.object")),
    Case("controller-python-no-class", "controller", python_controller("ctl.py"),
         "bad input", ("controller.object", "ctl.py")),
    Case("controller-python-class-missing", "controller", python_controller("ctl.py:Nothing"),
         "bad input", ("{d}/ctl.py", "Nothing")),
    Case("controller-python-syntax-error", "controller",
         python_controller("ctl.py:Hold", "def broken(:\n"),
         "bad input", ("{d}/ctl.py", "line 1")),
    Case("controller-python-import-fails", "controller",
         python_controller("ctl.py:Hold", "import no_such_module_here\n"),
         "bad input", ("{d}/ctl.py", "no_such_module_here", "line 1"), lines=3),
    Case("controller-python-constructor-fails", "controller",
         python_controller("ctl.py:Hold", "class Hold:\n    def __init__(self):\n"
                           "        raise ValueError('needs a tether')\n"),
         "bad input", ("ctl.py:Hold", "needs a tether")),
    Case("controller-python-unknown-parameter", "controller",
         python_controller("ctl.py:Hold", extra="[controller.parameters]\ngian = 2.0\n"),
         "bad input", ("controller.parameters", "gian")),
    Case("controller-python-without-rate", "controller",
         scenario(f'{SHORT}[controller]\nkind = "python"\nobject = "ctl.py:Hold"\n{NO_FILES}'),
         "bad input", (S, "controller.rate_hz")),
    # --- actuators and thrust limits (item 9)
    Case("actuators-unknown-mode", "scenario",
         scenario(f'{SHORT}[actuators]\nmode = "magic"\n{NO_FILES}'),
         "bad input", (S, "actuators.mode", "magic")),
    Case("actuators-weighted-without-weights", "scenario",
         scenario(f'{SHORT}[actuators]\nmode = "allocated"\n[actuators.allocation]\n'
                  f'method = "weighted"\n{NO_FILES}'),
         "bad input", (S, "actuators.allocation", "weights")),
    Case("actuators-full-unsaturated", "scenario",
         sets('actuators.allocation.saturation="none"'),
         "bad input", ("actuators.allocation.saturation", "'none'", "2000 N"),
         was="silent acceptance"),
    Case("actuators-limit-above-the-chain", "scenario",
         sets("actuators.allocation.max_thrust=2500.0"),
         "bad input", ("actuators.allocation.max_thrust", "2500", "2000 N")),
    Case("actuators-thruster-model-of-another-vehicle", "scenario",
         sets('vehicle="bluerov2-heavy"', 'actuators.full.thruster_model="rexrov-2kn"'),
         "bad input", ("rexrov-2kn", "35 N", "t200"), was="silent acceptance"),
    Case("actuators-full-with-rk4", "scenario", sets('integrator.kind="rk4"'),
         "bad input", ("integrator.kind", "rk4")),
    # --- faults
    Case("fault-thruster-out-of-range", "faults",
         scenario(f'{SHORT}[actuators]\nmode = "allocated"\n[[faults]]\ntime = 0.1\n'
                  f'thruster = 8\nkind = "off"\n{NO_FILES}'),
         "bad input", ("faults[0].thruster", "8")),
    Case("fault-efficiency-above-one", "faults",
         scenario(f'{SHORT}[actuators]\nmode = "allocated"\n[[faults]]\ntime = 0.1\n'
                  f'thruster = 0\nkind = "efficiency"\nefficiency = 1.5\n{NO_FILES}'),
         "bad input", (S, "faults[0].efficiency", "1.5")),
    Case("fault-unknown-kind", "faults",
         scenario(f'{SHORT}[[faults]]\ntime = 0.1\nthruster = 0\nkind = "explode"\n{NO_FILES}'),
         "bad input", (S, "faults[0].kind", "explode")),
    Case("fault-negative-time", "faults",
         scenario(f'{SHORT}[actuators]\nmode = "allocated"\n[[faults]]\ntime = -1.0\n'
                  f'thruster = 0\nkind = "off"\n{NO_FILES}'),
         "bad input", (S, "faults[0].time")),
    Case("fault-detector-without-thrusters", "faults",
         scenario(f'{SHORT}[actuators.detector]\nkind = "ideal"\n{NO_FILES}'),
         "bad input", (S, "actuators", "detector")),
    # --- environment, checks, output
    Case("environment-unknown-key", "scenario",
         scenario(f"{SHORT}[environment.current]\nspeeed = 0.2\n{NO_FILES}"),
         "bad input", (S, "environment.current.speeed")),
    Case("checks-fraction-above-one", "scenario",
         scenario(f"{SHORT}[checks]\nmax_saturated_fraction = 2.0\n{NO_FILES}"),
         "bad input", (S, "checks.max_saturated_fraction", "2.0")),
    Case("output-unknown-format", "scenario",
         scenario(f'{SHORT}[output]\nformats = ["jpg"]\n'),
         "bad input", (S, "output.formats", "jpg")),
    Case("scenario-three-problems", "scenario",
         scenario(f'duration = -1.0\nseed = "x"\n{NO_FILES}[integrator]\nkind = "euler"\n'),
         "bad input", ("duration", "seed", "integrator.kind"), was="vague message", lines=3),
    # --- --set expressions
    Case("set-without-equals", "--set", sets("seed"),
         "bad input", ("--set", "'seed'", "key=value")),
    Case("set-empty-key", "--set", sets("=3"), "bad input", ("--set", "=3")),
    Case("set-empty-key-part", "--set", sets("integrator..dt=0.01"),
         "bad input", ("--set", "integrator..dt")),
    Case("set-unknown-key", "--set", sets("integrator.dtt=0.01"),
         "bad input", ("integrator.dtt",)),
    Case("set-into-a-value", "--set", sets("seed.x=1"), "bad input", ("--set", "seed")),
    Case("set-bare-word-for-a-number", "--set", sets("integrator.dt=fast"),
         "bad input", ("integrator.dt", "fast")),
    Case("set-gamma-scale-without-controller-table", "--set",
         command("run", "{d}/s.toml", "--set", "controller.gamma_scale=-2", "-o", "{d}/out",
                 files={"s.toml": SHORT}),
         "bad input", ("controller.gamma_scale", "-2")),
    # --- vehicle files
    Case("vehicle-unknown-key", "vehicle", vehicle("[rigid_body]\n", "[rigid_body]\nmas = 3.0\n"),
         "bad input", (V, "rigid_body.mas", "mass")),
    Case("vehicle-negative-mass", "vehicle", vehicle("mass = 13.5", "mass = -13.5"),
         "bad input", (V, "rigid_body.mass", "-13.5")),
    Case("vehicle-inertia-two-rows", "vehicle",
         vehicle("    [0.0, 0.0, 0.37],\n", ""), "bad input", (V, "rigid_body.inertia")),
    Case("vehicle-indefinite-inertia", "vehicle",
         vehicle("[0.26, 0.0, 0.0]", "[-0.26, 0.0, 0.0]"),
         "bad input", (V, "rigid_body.inertia")),
    Case("vehicle-thruster-direction-not-unit", "vehicle",
         vehicle("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, -2.0]"),
         "bad input", (V, "thrusters.layout[4].direction")),
    Case("vehicle-misspelt-table", "vehicle", vehicle("[damping]\n", "[dampin]\n"),
         "bad input", (V, "dampin", "did you mean 'damping'", "'damping': required key"),
         lines=2),
    Case("vehicle-unknown-shipped-name", "names",
         command("simulate", "nautilus", "-o", "{d}/out"), "bad input", ("nautilus", "rexrov")),
    # --- mission files
    Case("mission-unknown-key", "mission", mission("max_speed = 0.2", "max_sped = 0.2"),
         "bad input", (M, "limits.max_sped")),
    Case("mission-negative-speed", "mission", mission("speed = 0.1", "speed = -0.1"),
         "bad input", (M, "waypoints[2].speed", "-0.1")),
    Case("mission-name-escapes", "names",
         mission('name = "bluerov2-sampling"', 'name = "../up"'),
         "bad input", (M, "name", "../up")),
    Case("mission-unknown-shipped-name", "names",
         command("track", "--mission", "moonwalk", "-o", "{d}/out"),
         "bad input", ("moonwalk", "sampling")),
    Case("plot-mission-output-under-a-file", "paths",
         command("plot-mission", "sampling", "-o", "{d}/f/mission.png", files={"f": "x"}),
         "bad input", ("{d}/f", "is a file")),
    # --- campaign files
    Case("campaign-unknown-key", "campaign", campaign(CAMPAIGN + "sampels = 3\n"),
         "bad input", (C, "sampels")),
    Case("campaign-zero-samples", "campaign",
         campaign(CAMPAIGN.replace("samples = 2", "samples = 0")),
         "bad input", (C, "samples", "0")),
    Case("campaign-missing-scenario", "campaign",
         campaign(CAMPAIGN.replace('"paper-case-study"', '"nope.toml"')),
         "bad input", ("{d}/nope.toml",)),
    Case("campaign-name-escapes", "names", campaign(CAMPAIGN.replace('"c"', '"../c"')),
         "bad input", (C, "name", "../c")),
    Case("campaign-bad-override", "campaign",
         campaign(CAMPAIGN.replace('"duration=0.2"', '"duration=-1"')),
         "bad input", ("duration", "-1", "overrides")),
    Case("campaign-parameter-unknown-key", "campaign",
         campaign(CAMPAIGN + '[[parameters]]\nname = "g"\nkey = "controller.gamma_scale"\n'
                  'distribution = "grid"\nvalues = [1.0, -1.0]\n'),
         "bad input", ("controller.gamma_scale", "-1")),
    Case("campaign-parameter-low-above-high", "campaign",
         campaign(CAMPAIGN + '[[parameters]]\nname = "m"\nkey = "seed"\n'
                  'distribution = "uniform"\nlow = 5.0\nhigh = 1.0\n'),
         "bad input", (C, "parameters[0]")),
    Case("campaign-is-a-directory", "paths",
         command("campaign", "{d}/c.toml", "-o", "{d}/out", "--workers", "0",
                 files={"c.toml/": ""}),
         "bad input", (C, "directory"), was="traceback"),
    Case("campaign-not-utf8", "paths", campaign(b"name = '\xff'\n"),
         "bad input", (C, "UTF-8", "0xff"), was="traceback"),
    Case("campaign-output-is-a-file", "paths",
         command("campaign", "{d}/c.toml", "-o", "{d}/out", "--workers", "0",
                 files={"c.toml": CAMPAIGN, "out": "x"}),
         "bad input", ("{d}/out",)),
    Case("campaign-report-empty-directory", "run directory",
         command("campaign-report", "{d}/empty", files={"empty/": ""}),
         "bad input", ("{d}/empty",)),
    # --- output paths and run directories
    Case("run-output-is-a-file", "paths",
         command("run", "--duration", "0.2", "-o", "{d}/out", files={"out": "x"}),
         "bad input", ("{d}/out",), was="traceback"),
    Case("run-output-under-a-file", "paths",
         command("run", "--duration", "0.2", "-o", "{d}/f/out", files={"f": "x"}),
         "bad input", ("{d}/f",), was="traceback"),
    Case("run-directory-holds-an-earlier-run", "run directory",
         command("run", "--duration", "0.2", "-o", "{d}/out", files=EARLIER),
         "bad input", ("{d}/out", "--overwrite"), was="destroyed result"),
    Case("run-figures-entry-is-a-file", "paths",
         command("run", "--duration", "0.2", "-o", "{d}/out", files={"out/figures": "x"}),
         "bad input", ("{d}/out/figures",), was="traceback"),
    Case("simulate-directory-holds-an-earlier-result", "run directory",
         command("simulate", "--duration", "0.1", "-o", "{d}/out", files=EARLIER),
         "bad input", ("{d}/out", "--overwrite")),
    Case("report-without-a-result", "run directory",
         command("report", "{d}/out", files={"out/manifest.json": "{}"}),
         "bad input", ("{d}/out", "result"), was="silent acceptance"),
    Case("plot-missing-directory", "run directory", command("plot", "{d}/none"),
         "bad input", ("{d}/none",)),
    Case("export-without-a-run", "run directory",
         command("export", "{d}/empty", "--format", "mcap", files={"empty/": ""}),
         "bad input", ("{d}/empty",)),
    # --- runs that would never finish: refused by the preflight, with the numbers
    Case("run-absurd-step-count", "preflight",
         command("run", "--duration", "20", "--set", "integrator.dt=1e-8", "-o", "{d}/out"),
         "bad input", ("integrator.dt", "2e+09 steps", "1e+09"), was="hang"),
    Case("campaign-absurd-step-count", "preflight",
         campaign(CAMPAIGN.replace('"duration=0.2"', '"duration=20", "integrator.dt=1e-8"')),
         "bad input", ("run 0", "integrator.dt", "steps"), was="hang"),
    # --- runs that fail (exit 1): the partial result kept under its status
    Case("simulate-thrust-that-diverges", "run failure",
         command("simulate", "--duration", "1", "--thrust", "1e308,0,0,0,0,0", "-o", "{d}/out"),
         "run failed", ("diverged",)),
    Case("simulate-torque-that-diverges", "run failure",
         command("simulate", "--duration", "1", "--thrust", "0,0,0,0,0,1e308", "-o", "{d}/out"),
         "run failed", ("diverged",)),
    # --- command-line options
    Case("run-unknown-engine", "options", command("run", "--engine", "warp", "-o", "{d}/out"),
         "bad input", ("--engine", "warp")),
    Case("run-duration-and-set-duration", "options",
         command("run", "--duration", "1", "--set", "duration=2", "-o", "{d}/out"),
         "bad input", ("--duration",)),
    Case("run-duration-zero", "options", command("run", "--duration", "0", "-o", "{d}/out"),
         "bad input", ("duration", "0")),
    Case("run-duration-not-a-number", "options", command("run", "--duration", "soon"),
         "usage error", ("--duration", "valid number")),
    Case("run-unknown-option", "options", command("run", "--frobnicate"),
         "usage error", ("--frobnicate",)),
    Case("unknown-command", "options", command("frobnicate"), "usage error", ("frobnicate",)),
    Case("simulate-short-thrust", "options",
         command("simulate", "--thrust", "1,2", "-o", "{d}/out"),
         "bad input", ("--thrust", "1,2")),
    Case("simulate-eta0-not-numbers", "options",
         command("simulate", "--eta0", "a,b,c,d,e,f", "-o", "{d}/out"),
         "bad input", ("--eta0", "a,b,c,d,e,f")),
    Case("simulate-sample-short", "options",
         command("simulate", "--sample", "10,5", "-o", "{d}/out"),
         "bad input", ("--sample", "10,5")),
    Case("simulate-zero-step", "options",
         command("simulate", "--dt", "0", "--duration", "0.1", "-o", "{d}/out"),
         "bad input", ("--dt", "0.0", "RK4 step")),
    Case("simulate-zero-duration", "options",
         command("simulate", "--duration", "0", "-o", "{d}/out"),
         "bad input", ("--duration", "0.0")),
    Case("simulate-nan-duration", "options",
         command("simulate", "--duration", "nan", "-o", "{d}/out"),
         "bad input", ("--duration", "nan")),
    Case("compare-unknown-actuators", "options",
         command("compare", "--actuators", "magic", "-o", "{d}/out"),
         "bad input", ("--actuators", "magic")),
    Case("compare-unknown-contender", "options",
         command("compare", "--controllers", "pid,oracle", "-o", "{d}/out"),
         "bad input", ("--controllers", "pid,oracle", "unknown contender", "adaptive")),
    Case("compare-no-contender", "options",
         command("compare", "--controllers", ",", "-o", "{d}/out"),
         "bad input", ("--controllers", "','", "names no contender")),
    Case("compare-zero-step", "options",
         command("compare", "--dt", "0", "-o", "{d}/out"), "bad input", ("--dt", "0.0")),
    Case("track-negative-step", "options",
         command("track", "--dt", "-0.01", "-o", "{d}/out"), "bad input", ("--dt", "-0.01")),
    Case("campaign-negative-workers", "options",
         command("campaign", "mass-and-sloshing", "--workers", "-1"),
         "usage error", ("--workers", "greater than or equal to 0")),
    Case("plot-unknown-format", "options",
         command("plot", "{d}/out", "--format", "jpg", files=EARLIER),
         "bad input", ("--format", "jpg")),
    Case("export-unknown-format", "options",
         command("export", "{d}/out", "--format", "bag3", files=EARLIER),
         "bad input", ("--format", "bag3")),
]
