"""The claims of the paper (Jordan & Bustamante, IFAC 2007) checked against one run.

Each :class:`Claim` quotes a statement of the paper, names where it is made, and carries
the number measured on the run (from :class:`~auvtrack.experiments.runs.RunMeasurements`)
with a verdict: ``holds``, ``does not hold``, ``no threshold stated`` (the paper's words
are qualitative: the number is given for the reader to judge), ``not measured in this
run`` (the channel the claim needs is not in the result) or ``not applicable`` (a claim
about the paper's adaptive law, on a run of another controller).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from auvtrack.experiments.runs import RunMeasurements

__all__ = [
    "HOLDS",
    "NOT_APPLICABLE",
    "NOT_HOLD",
    "NOT_MEASURED",
    "NO_THRESHOLD",
    "PAPER_GAINS",
    "Claim",
    "claims_from_records",
    "claims_markdown",
    "claims_records",
    "gain_arrays",
    "paper_claims",
]

HOLDS = "holds"
NOT_HOLD = "does not hold"
NO_THRESHOLD = "no threshold stated"
NOT_MEASURED = "not measured in this run"
NOT_APPLICABLE = "not applicable"

#: The claims that are about the paper's adaptive law itself (not about the plant, the
#: thrusters or the observer): not applicable to a run of another controller.
LAW_CLAIMS = ("unknown_start", "gains", "v_decreases", "q_decreases")

#: The case-study tuning of the paper, Section 7 (K_p, K_v diagonals; Gamma_k = gamma_k I),
#: with its law (12) as printed: every U_k adapted, no leakage. One entry per field of
#: :class:`~auvtrack.control.speed_gradient.SpeedGradientGains`.
PAPER_GAINS: dict[str, tuple[float | bool, ...] | float | None] = {
    "K_p": (1.0, 1.0, 1.0, 3.0, 3.0, 1.0),
    "K_v": (5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4),
    "gamma": (4.0,) * 13 + (200.0, 200.0, 40.0, 0.16),
    "adapt": (True,) * 17,
    "leakage": (0.0,) * 17,
    "e_modification": (0.0,) * 17,
    "dead_zone": 0.0,
    "projection_radius": None,
}

#: The thrust-error bound the paper reports for its case study, Section 7 / Fig. 5 [%].
PAPER_DELTA_F_PERCENT = 0.5


@dataclass(frozen=True)
class Claim:
    """One statement of the paper and what this run measured.

    Attributes
    ----------
    key : str
        Short identifier (``delta_f``, ``v_decreases``, ...).
    statement : str
        The paper's words (quoted or closely paraphrased).
    source : str
        Where the paper makes it.
    measured : str
        The number(s) measured on this run, with units, or why nothing was measured.
    verdict : str
        One of :data:`HOLDS`, :data:`NOT_HOLD`, :data:`NO_THRESHOLD`, :data:`NOT_MEASURED`,
        :data:`NOT_APPLICABLE`.
    value : float or None
        The headline number (unit stated in ``measured``).
    """

    key: str
    statement: str
    source: str
    measured: str
    verdict: str
    value: float | None = None


def _missing(key: str, statement: str, source: str, what: str) -> Claim:
    return Claim(key, statement, source, f"{NOT_MEASURED}: {what}", NOT_MEASURED)


def _matrix_text(m: np.ndarray) -> str:
    """A 6x6 gain matrix in words: ``c I``, ``diag(...)`` or the full matrix."""
    diag = np.diag(m)
    if np.array_equal(m, np.diag(diag)):
        if np.all(diag == diag[0]):
            return f"{diag[0]:g} I"
        return "diag(" + ", ".join(f"{d:g}" for d in diag) + ")"
    return np.array2string(m, precision=4, separator=", ").replace("\n", "")


def _gain_difference(name: str, run: np.ndarray, paper: np.ndarray) -> str | None:
    """How one field of the run's gains differs from the paper's (None: it does not)."""
    if run.shape == paper.shape and (
        np.array_equal(run, paper)
        or (run.dtype.kind == "f" and np.allclose(run, paper, rtol=1e-12, atol=0.0))
    ):
        return None
    if name in ("K_p", "K_v"):
        return f"{name} = {_matrix_text(run)}"
    if name == "gamma":
        k = [i for i in range(run.shape[0]) if not np.allclose(run[i], paper[i], rtol=1e-12)]
        return "; ".join(f"Gamma_{i + 1} = {_matrix_text(run[i])}" for i in k)
    if name == "adapt":
        off = [f"U_{i + 1}" for i in range(run.shape[0]) if run[i] != paper[i] and not run[i]]
        on = [f"U_{i + 1}" for i in range(run.shape[0]) if run[i] != paper[i] and run[i]]
        parts = ([f"adaptation off for {', '.join(off)}"] if off else []) + (
            [f"adaptation on for {', '.join(on)}"] if on else []
        )
        return "; ".join(parts)
    if name == "leakage":
        k = [i for i in range(run.shape[0]) if run[i] != paper[i]]
        return "leakage " + ", ".join(f"sigma_{i + 1} = {run[i]:g}" for i in k)
    if name == "e_modification":
        k = [i for i in range(run.shape[0]) if run[i] != paper[i]]
        return "e-modification " + ", ".join(f"nu_{i + 1} = {run[i]:g}" for i in k)
    if name == "dead_zone":
        return f"dead zone d0 = {run[0]:g} m/s"
    if name == "projection_radius":
        k = [i for i in range(run.shape[0]) if run[i] != paper[i]]
        return "projection onto ||U_k - U_k(0)|| <= " + ", ".join(
            f"M_{i + 1} = {run[i]:g}" for i in k
        )
    return f"{name} = {np.array2string(run.ravel(), precision=4, separator=', ')}"


def gain_arrays(gains: Any) -> dict[str, np.ndarray]:
    """Every field of a :class:`~auvtrack.control.speed_gradient.SpeedGradientGains` as
    the arrays the law uses (K_p, K_v (6, 6); gamma (17, 6, 6); adapt (17,) as 0/1;
    leakage (17,); e_modification (17,), dead_zone (1,), projection_radius (17,), inf for
    none), keyed by field name; a field without an array is an error (so a new
    field cannot be left out of the comparison)."""
    return dict(zip(type(gains).model_fields, gains.arrays() + gains.robust_arrays(), strict=True))


#: Fields of SpeedGradientGains that a record may lack (off when absent).
_ROBUST = ("e_modification", "dead_zone", "projection_radius")


def _gains_claim(scenario: dict[str, Any]) -> Claim:
    from auvtrack.control.speed_gradient import SpeedGradientGains

    statement = (
        "the design parameters for the adaptive laws are tuned as K_p = diag(1, 1, 1, 3, 3, 1), "
        "K_v = diag(5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4), Gamma_1..13 = 4 I, "
        "Gamma_14 = Gamma_15 = 200 I, Gamma_16 = 40 I, Gamma_17 = 0.16 I "
        "(with the law (12) as printed: every U_k adapted, no leakage, no other robust "
        "modification)"
    )
    source = "Section 7"
    ctrl = scenario.get("controller")
    gains = ctrl.get("gains") if isinstance(ctrl, dict) else None
    if not isinstance(gains, dict):
        return _missing("gains", statement, source, "the scenario records no controller gains")
    # every field the law has, none taken from a default: a record without adapt or
    # leakage cannot say that the run used the paper's law
    # (the robust modifications' fields are younger than the records that lack them: absent,
    # they were off)
    absent = [f for f in SpeedGradientGains.model_fields if f not in gains and f not in _ROBUST]
    if absent:
        return _missing(
            "gains", statement, source, f"the scenario's gains record no {', '.join(absent)}"
        )
    try:
        run = gain_arrays(SpeedGradientGains.model_validate(gains))
    except ValueError as exc:  # pydantic's ValidationError is a ValueError
        first = str(exc).splitlines()[0]
        return _missing("gains", statement, source, f"the recorded gains are not valid ({first})")
    paper = gain_arrays(SpeedGradientGains.model_validate(PAPER_GAINS))
    differ = [d for name in run if (d := _gain_difference(name, run[name], paper[name]))]
    if differ:
        return Claim("gains", statement, source, "this run differs: " + "; ".join(differ), NOT_HOLD)
    return Claim("gains", statement, source, "this run uses exactly these gains", HOLDS)


def _segments_claim(
    key: str,
    name: str,
    statement: str,
    source: str,
    m: RunMeasurements,
    segments: list[Any],
) -> Claim:
    if not segments:
        return _missing(key, statement, source, f"the result has no channel '{name}'")
    const = [s for s in segments if not m.segment_varies(s)]
    vary = [s for s in segments if m.segment_varies(s)]
    n_c = sum(s.n_intervals for s in const)
    inc_c = sum(s.n_increases for s in const)
    parts = [
        f"{inc_c} of {n_c} log intervals between events with constant parameters show "
        f"{name} rising by more than {m.rtol:g} relative"
    ]
    if vary:
        n_v = sum(s.n_intervals for s in vary)
        inc_v = sum(s.n_increases for s in vary)
        labels = sorted({m.segment_varies(s) for s in vary})
        parts.append(
            f"in segments with continuously varying parameters ({', '.join(labels)}): {inc_v} "
            f"of {n_v} (outside eq. (27), which assumes U*' = 0 between jumps)"
        )
    if m.disturbances:
        parts.append(
            "the run has " + " and ".join(m.disturbances) + ", whose terms in V' (derivation "
            "note) may also make it rise"
        )
    if n_c == 0:
        parts.insert(0, f"{NOT_MEASURED}: no log interval between events with constant parameters")
        return Claim(key, statement, source, "; ".join(parts), NOT_MEASURED, None)
    verdict = HOLDS if inc_c == 0 else NOT_HOLD
    return Claim(key, statement, source, "; ".join(parts), verdict, float(inc_c))


def paper_claims(m: RunMeasurements, scenario: dict[str, Any] | None = None) -> list[Claim]:
    """The paper's Section 3 and Section 7 claims with this run's numbers.

    Parameters
    ----------
    m : RunMeasurements
        From :func:`~auvtrack.experiments.runs.measure_run`.
    scenario : dict, optional
        The run's resolved scenario (for the gains).

    Returns
    -------
    list of Claim
        In the order: initial matrices, gains, tracking at the events, shaft rates, thrust
        error, V between jumps, Q between jumps.
    """
    sc = scenario or {}
    out: list[Claim] = []

    st = "all the system parameters are supposed unknown at the start position"
    if m.u0_max is None:
        out.append(_missing("unknown_start", st, "Section 7", "no channel 'U'"))
    else:
        out.append(
            Claim(
                "unknown_start",
                st,
                "Section 7",
                f"max |U_k(t0)| over all 17 matrices = {m.u0_max:.3g}",
                HOLDS if m.u0_max == 0.0 else NOT_HOLD,
                m.u0_max,
            )
        )

    out.append(_gains_claim(sc))

    st = "no appreciable tracking errors are found by the sudden mass changes and sloshing"
    src = "Section 7, Fig. 3"
    if m.position_peak is None:
        out.append(_missing("events", st, src, "no tracking error channel 'eta_err'"))
    elif not m.event_windows:
        out.append(_missing("events", st, src, "the run has no events"))
    else:
        rows = []
        for w in m.event_windows:
            rows.append(
                f"{w.event.kind} at {w.event.time:g} s: position {w.position_after:.3g} m after "
                f"vs {w.position_before:.3g} m before, attitude "
                f"{math.degrees(w.attitude_after):.3g} deg after vs "
                f"{math.degrees(w.attitude_before):.3g} deg before"
            )
        worst = max(w.position_after for w in m.event_windows)
        text = (
            f"peak errors within {m.window:g} s after vs before each event: "
            + "; ".join(rows)
            + f" (whole run: peak {m.position_peak:.3g} m, "
            f"{math.degrees(m.attitude_peak or 0.0):.3g} deg)"
        )
        out.append(Claim("events", st, src, text, NO_THRESHOLD, worst))

    st = (
        "the true shaft rate n and the filtered ideal rate g3 n_ideal, for one vertical and "
        "one horizontal thruster, show good coincidence"
    )
    src = "Section 7, Fig. 4"
    if m.shaft_deviation is None:
        out.append(_missing("shaft_rate", st, src, "no channels 'n_thr' and 'n_ideal_g3'"))
    else:
        dev = 100.0 * np.asarray(m.shaft_deviation)
        k = int(np.argmax(dev))
        label = m.thruster_labels[k] if k < len(m.thruster_labels) else str(k)
        out.append(
            Claim(
                "shaft_rate",
                st,
                src,
                f"max |n - G3 n_ideal| / max |G3 n_ideal| = {dev[k]:.3g} % (thruster {label}, "
                f"the largest of {dev.shape[0]})",
                NO_THRESHOLD,
                float(dev[k]),
            )
        )

    st = (
        "the magnitudes of the thrust errors Delta f in percentage of the saturation value "
        f"are less than {PAPER_DELTA_F_PERCENT:g} %"
    )
    src = "Section 7, Fig. 5"
    if m.delta_f_peak_percent is None:
        why = next((n for n in m.notes if "delta_f" in n), "no thrust error channel 'delta_f'")
        out.append(_missing("delta_f", st, src, why))
    else:
        pct = np.asarray(m.delta_f_peak_percent)
        k = int(np.argmax(pct))
        label = m.thruster_labels[k] if k < len(m.thruster_labels) else str(k)
        peak = float(pct[k])
        out.append(
            Claim(
                "delta_f",
                st,
                src,
                f"max |Delta f| / f_max = {peak:.3g} % (thruster {label}, at t = "
                f"{m.delta_f_t_peak:.6g} s; measured at {m.delta_f_measured_at or 'the log points'}"
                f"; f_max from {m.f_max_source})",
                HOLDS if peak < PAPER_DELTA_F_PERCENT else NOT_HOLD,
                peak,
            )
        )

    out.append(
        _segments_claim(
            "v_decreases",
            "V",
            "V' <= -c0 Q <= 0 on every open interval (t_i, t_i+1) between mass jumps: "
            "V decreases between jumps",
            "Section 3, eq. (27)",
            m,
            m.v_segments,
        )
    )
    out.append(
        _segments_claim(
            "q_decreases",
            "Q",
            "Q(t) is also a decreasing function on every interval (t_i, t_i+1)",
            "Section 3, after eq. (30)",
            m,
            m.q_segments,
        )
    )
    ctrl = sc.get("controller")
    kind = ctrl.get("kind") if isinstance(ctrl, dict) else None
    if isinstance(ctrl, dict) and kind is not None and kind != "speed_gradient":
        what = ctrl.get("object") if kind == "python" else None
        why = (
            f"{NOT_APPLICABLE}: the run's controller is '{kind}'"
            + (f" ({what})" if what else "")
            + ", not the paper's adaptive law"
        )
        out = [
            Claim(c.key, c.statement, c.source, why, NOT_APPLICABLE) if c.key in LAW_CLAIMS else c
            for c in out
        ]
    elif isinstance(ctrl, dict) and ctrl.get("rate_hz") is not None:
        why = (
            f"{NOT_APPLICABLE}: the law runs sampled at {ctrl['rate_hz']:g} Hz, so U_k and V "
            "jump at each of its samples and eq. (27) (continuous time) does not describe "
            "it; the V' identity with its sampling term, v~^T (tau_held - tau_law), is the "
            "channel vdot_terms"
        )
        out = [
            Claim(c.key, c.statement, c.source, why, NOT_APPLICABLE)
            if c.key in ("v_decreases", "q_decreases")
            else c
            for c in out
        ]
    return out


def claims_records(claims: Sequence[Claim]) -> list[dict[str, Any]]:
    """The claims as JSON-ready records (one dict per claim, the fields of :class:`Claim`)."""
    return [asdict(c) for c in claims]


def claims_from_records(records: Sequence[dict[str, Any]]) -> list[Claim]:
    """The inverse of :func:`claims_records`."""
    return [Claim(**r) for r in records]


def _md_cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The claim table in GitHub markdown (# | the paper says | measured on this run |
    verdict), one row per claim, ``|`` escaped in the cells; no trailing newline."""
    rows = [
        "| # | the paper says | measured on this run | verdict |",
        "|---|---|---|---|",
    ]
    for i, c in enumerate(claims, 1):
        rows.append(
            f"| {i} | {_md_cell(c.statement)} ({_md_cell(c.source)}) | {_md_cell(c.measured)} "
            f"| {_md_cell(c.verdict)} |"
        )
    return "\n".join(rows)
