"""Six combinations of controller, actuators and engine against channels stored when the
loop was restructured (issue 18): exact on the machine and compiler versions that recorded
them, to 1e-12 relative elsewhere. Regenerate (after a change that is meant to change
results, and say so): ``python benchmarks/bit_identity.py references
tests/sim/data/loop_references.npz``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from benchmarks.bit_identity import REFERENCE_CHANNELS, REFERENCES, _case, versions

DATA = Path(__file__).parent / "data" / "loop_references.npz"


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(DATA) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize(("ctrl", "act", "eng"), REFERENCES)
def test_the_loop_reproduces_its_stored_channels(
    stored: dict[str, np.ndarray], ctrl: str, act: str, eng: str
) -> None:
    exact = str(stored["_versions"]) == versions()
    r = _case(ctrl, act, eng)
    assert r.ok
    key = f"{ctrl}|{act}|{eng}"
    np.testing.assert_array_equal(r.time, stored[f"{key}|time"])
    compared = 0
    for ch in REFERENCE_CHANNELS:
        ref = stored.get(f"{key}|{ch}")
        if ref is None:
            assert ch not in r.channels, ch  # a channel the run did not have then
            continue
        got = np.asarray(r[ch])
        compared += 1
        if exact:
            assert np.array_equal(got, ref), ch
        else:
            scale = max(float(np.abs(ref).max()), 1e-300)
            np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12 * scale, err_msg=ch)
    assert compared >= 4
