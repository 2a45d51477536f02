"""The report's gains claim compares every field of the gains (issue 23, item 7): the
adaptation flags and the leakage as well as K_p, K_v and Gamma, so that a run of another law
cannot read 'holds'."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from auvtrack.control.speed_gradient import SpeedGradientGains, paper_gains
from auvtrack.experiments import measure_run, paper_claims, run_events
from auvtrack.experiments.claims import (
    HOLDS,
    NOT_HOLD,
    NOT_MEASURED,
    PAPER_GAINS,
    Claim,
    gain_arrays,
)
from tests.experiments._runs import synthetic_dataset


def gains_claim(gains: dict[str, Any]) -> Claim:
    ds = synthetic_dataset(gains=gains)
    sc = json.loads(ds.attrs["scenario"])
    return next(
        c for c in paper_claims(measure_run(ds, run_events(ds), sc), sc) if c.key == "gains"
    )


def paper_record() -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in PAPER_GAINS.items()}


#: One alteration per field of SpeedGradientGains, and the words that must name it. A field
#: added to the gains without an entry here fails test_every_field_has_an_alteration.
ALTERED: dict[str, tuple[Any, str]] = {
    "K_p": ([1.0, 1.0, 1.0, 3.0, 2.0, 1.0], "K_p = diag(1, 1, 1, 3, 2, 1)"),
    "K_v": (
        [5e4, 5e4, 7.5e4, 5e4, 1e5, 2.6e4],
        "K_v = diag(50000, 50000, 75000, 50000, 100000, 26000)",
    ),
    "gamma": ([4.0] * 13 + [100.0, 200.0, 40.0, 0.16], "Gamma_14 = 100 I"),
    "adapt": ([True] * 2 + [False] + [True] * 14, "adaptation off for U_3"),
    "leakage": ([0.0] * 4 + [0.1] + [0.0] * 12, "leakage sigma_5 = 0.1"),
    "e_modification": ([0.0] * 6 + [0.5] + [0.0] * 10, "e-modification nu_7 = 0.5"),
    "dead_zone": (0.002, "dead zone d0 = 0.002 m/s"),
    "projection_radius": ([100.0] * 17, "M_16 = 100"),
}


def test_the_paper_gains_are_every_field_of_the_paper_preset() -> None:
    assert set(PAPER_GAINS) == set(SpeedGradientGains.model_fields)
    ours = gain_arrays(SpeedGradientGains.model_validate(PAPER_GAINS))
    for name, arr in gain_arrays(paper_gains()).items():
        np.testing.assert_array_equal(ours[name], arr)
    assert gains_claim(paper_record()).verdict == HOLDS


def test_every_field_has_an_alteration() -> None:
    assert set(ALTERED) == set(SpeedGradientGains.model_fields)


@pytest.mark.parametrize("field", list(SpeedGradientGains.model_fields))
def test_the_gains_claim_fails_for_each_altered_field(field: str) -> None:
    value, words = ALTERED[field]
    gains = paper_record()
    gains[field] = value
    c = gains_claim(gains)
    assert c.verdict == NOT_HOLD
    assert words in c.measured
    others = set(SpeedGradientGains.model_fields) - {field}
    # only the altered field is named (gamma's entries read Gamma_k)
    named = {
        "K_p": "K_p",
        "K_v": "K_v",
        "gamma": "Gamma_",
        "adapt": "adaptation",
        "leakage": "leakage",
        "e_modification": "e-modification",
        "dead_zone": "dead zone",
        "projection_radius": "projection",
    }
    assert not any(named[o] in c.measured for o in others)


@pytest.mark.parametrize("field", ["adapt", "leakage"])
def test_a_record_without_a_field_is_not_measured_rather_than_taken_as_the_default(
    field: str,
) -> None:
    gains = paper_record()
    del gains[field]
    c = gains_claim(gains)
    assert c.verdict == NOT_MEASURED
    assert f"record no {field}" in c.measured


def test_a_record_from_before_the_robust_modifications_holds() -> None:
    """Records written before e_modification, dead_zone and projection_radius existed lack
    them: those runs had them off, so the claim is judged on the other fields."""
    gains = paper_record()
    for field in ("e_modification", "dead_zone", "projection_radius"):
        del gains[field]
    assert gains_claim(gains).verdict == HOLDS
    gains["leakage"] = ALTERED["leakage"][0]
    assert gains_claim(gains).verdict == NOT_HOLD


def test_the_same_gains_written_as_full_matrices_hold() -> None:
    gains = paper_record()
    gains["K_p"] = np.diag(PAPER_GAINS["K_p"]).tolist()
    gains["gamma"] = [float(g) * np.eye(6) for g in PAPER_GAINS["gamma"]]
    gains["gamma"] = [g.tolist() for g in gains["gamma"]]
    assert gains_claim(gains).verdict == HOLDS
