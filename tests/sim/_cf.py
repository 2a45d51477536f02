"""What the CF tests share: the pinned standard-name table, the ``cf:1.10`` check of
IOOS compliance-checker, and the channel-by-channel comparison of two runs.

Here rather than in tests/sim/test_cf.py so that the faulted, constrained run's check
lives in tests/sim/test_fault_allocation.py, beside the other runs of the constrained
allocator in the loop: numba compiles that variant of the loop (about two minutes from
an empty cache) once per test worker that runs one, and the worker takes a test file
whole (``--dist loadfile``).
"""

from __future__ import annotations

import importlib.resources
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from auvtrack.sim.result import SimulationResult

compliance_checker = pytest.importorskip("compliance_checker")

#: The table compliance-checker packages; the suite reads it, never the network.
TABLE = importlib.resources.files("compliance_checker") / "data" / "cf-standard-name-table.xml"
HIGH, MEDIUM = 3, 2


def pinned_table() -> Iterator[Path]:
    """The standard-name table compliance-checker reads: its own, pinned (the suite
    downloads another only for a ``standard_name_vocabulary`` it does not package, which
    the files do not carry)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("CF_STANDARD_NAME_TABLE", str(TABLE))
    yield Path(str(TABLE))
    mp.undo()


def cf_check(path: Path, *, may_raise: bool = False) -> list[tuple[int, str, list[str]]]:
    """The checks of compliance-checker's ``cf:1.10`` suite that ``path`` does not pass:
    (weight, name, messages); a check that raised fails the test unless ``may_raise``
    (it is then a high-level failure, named by its method)."""
    from compliance_checker.runner import CheckSuite

    assert os.environ["CF_STANDARD_NAME_TABLE"] == str(TABLE)
    suite = CheckSuite()
    suite.load_all_available_checkers()
    ds = suite.load_dataset(str(path))
    try:
        groups, errors = suite.run_all(ds, ["cf:1.10"], skip_checks=[])["cf:1.10"]
    finally:
        ds.close()
    assert may_raise or not errors, f"checks that raised: {errors}"
    failed = [(HIGH, name, [repr(exc[0])]) for name, exc in errors.items()]
    for r in groups:
        score, out_of = r.value if isinstance(r.value, tuple) else (int(bool(r.value)), 1)
        if score < out_of:
            failed.append((int(r.weight), str(r.name), [str(m) for m in r.msgs]))
    return failed


def assert_same_channels(
    a: SimulationResult, b: SimulationResult, *, same_scenario: bool = True,
    added: frozenset[str] = frozenset(),
) -> None:
    """a and b hold the same channels bit for bit; ``added``: channels a may hold beyond
    b's (channels the code gained after b's file was written)."""
    np.testing.assert_array_equal(a.time, b.time)
    assert [n for n in a.channels if n not in added] == list(b.channels)
    for name in b.channels:
        x, y = a.channels[name], b.channels[name]
        np.testing.assert_array_equal(x.data, y.data, err_msg=name)
        assert x.data.dtype == y.data.dtype, name
        assert (x.units, x.dims, x.description) == (y.units, y.dims, y.description), name
        if x.time is None:
            assert y.time is None, name
        else:
            np.testing.assert_array_equal(x.time, np.asarray(y.time), err_msg=name)
    assert a.coords == b.coords
    assert (a.status, a.message, a.seed) == (b.status, b.message, b.seed)
    if same_scenario:
        assert a.scenario == b.scenario
