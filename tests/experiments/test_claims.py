"""The paper's claims checked against a run (auvtrack.experiments.claims): the verdicts
follow the result, not a fixed table."""

from __future__ import annotations

import json

import pytest

from auvtrack.experiments import measure_run, paper_claims, run_events
from auvtrack.experiments.claims import (
    HOLDS,
    LAW_CLAIMS,
    NO_THRESHOLD,
    NOT_APPLICABLE,
    NOT_HOLD,
    NOT_MEASURED,
    PAPER_GAINS,
    Claim,
)
from tests.experiments._runs import F_MAX, synthetic_dataset


def claims_of(**kwargs: object) -> dict[str, Claim]:
    ds = synthetic_dataset(**kwargs)  # type: ignore[arg-type]
    sc = json.loads(ds.attrs["scenario"])
    return {c.key: c for c in paper_claims(measure_run(ds, run_events(ds), sc), sc)}


def test_the_claims_of_the_synthetic_run() -> None:
    c = claims_of()
    assert list(c) == [
        "unknown_start",
        "gains",
        "events",
        "shaft_rate",
        "delta_f",
        "v_decreases",
        "q_decreases",
    ]
    assert c["unknown_start"].verdict == HOLDS
    assert c["gains"].verdict == HOLDS
    assert c["events"].verdict == NO_THRESHOLD
    assert c["delta_f"].verdict == HOLDS
    # peak 0.3 N of F_MAX on thruster T2
    assert c["delta_f"].value == pytest.approx(100.0 * 0.3 / F_MAX)
    assert "0.3 %" in c["delta_f"].measured and "T2" in c["delta_f"].measured
    assert c["shaft_rate"].value == pytest.approx(4.0)  # E = 4 rad/s of 100 rad/s on T3
    assert c["v_decreases"].verdict == HOLDS


def test_a_larger_thrust_error_breaks_the_half_percent_claim() -> None:
    c = claims_of(delta_f_peak=0.7)
    assert c["delta_f"].verdict == NOT_HOLD
    assert c["delta_f"].value == pytest.approx(0.7)


def test_without_delta_f_the_claim_is_not_measured() -> None:
    c = claims_of(drop=["delta_f"])
    assert c["delta_f"].verdict == NOT_MEASURED
    assert "not measured in this run" in c["delta_f"].measured
    assert c["delta_f"].value is None


def test_other_gains_are_named() -> None:
    gains = {k: list(v) if isinstance(v, tuple) else v for k, v in PAPER_GAINS.items()}
    gains["K_p"][3] = 2.0
    c = claims_of(gains=gains)
    assert c["gains"].verdict == NOT_HOLD
    assert "K_p" in c["gains"].measured and "K_v" not in c["gains"].measured


def test_a_rise_of_v_between_jumps_breaks_the_lyapunov_claim() -> None:
    c = claims_of(v_bump_at=5.0)
    assert c["v_decreases"].verdict == NOT_HOLD
    assert c["v_decreases"].value == 1.0


def test_a_rise_of_v_while_sloshing_is_reported_apart() -> None:
    c = claims_of(sloshing=True, v_bump_at=15.0)
    assert c["v_decreases"].verdict == HOLDS
    assert "sloshing" in c["v_decreases"].measured
    assert "1 of" in c["v_decreases"].measured.split("sloshing")[1]


@pytest.mark.parametrize(
    ("controller", "name"),
    [
        ({"kind": "python", "object": "/x/mine.py:Mine", "rate_hz": 50.0}, "mine.py:Mine"),
        ({"kind": "pid", "gains": "paper"}, "'pid'"),
    ],
)
def test_claims_about_the_adaptive_law_are_not_applicable_to_another_controller(
    controller: dict[str, object], name: str
) -> None:
    """The same synthetic run, recorded as another controller's: the law's claims (U(0),
    gains, V and Q) are not applicable; those on the plant, thrusters and observer stay."""
    ds = synthetic_dataset()
    sc = json.loads(ds.attrs["scenario"])
    own = {c.key: c for c in paper_claims(measure_run(ds, run_events(ds), sc), sc)}
    sc["controller"] = controller
    other = {c.key: c for c in paper_claims(measure_run(ds, run_events(ds), sc), sc)}
    for key in LAW_CLAIMS:
        assert own[key].verdict != NOT_APPLICABLE
        assert other[key].verdict == NOT_APPLICABLE and name in other[key].measured
    for key in set(own) - set(LAW_CLAIMS):
        assert other[key] == own[key]


def test_the_lyapunov_claims_of_a_sampled_law_say_why_they_do_not_apply() -> None:
    ds = synthetic_dataset()
    sc = json.loads(ds.attrs["scenario"])
    sc["controller"]["rate_hz"] = 50.0
    c = {x.key: x for x in paper_claims(measure_run(ds, run_events(ds), sc), sc)}
    for key in ("v_decreases", "q_decreases"):
        assert c[key].verdict == NOT_APPLICABLE and "sampled at 50 Hz" in c[key].measured
    assert c["gains"].verdict == HOLDS and c["unknown_start"].verdict == HOLDS
