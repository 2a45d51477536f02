"""Time-varying parameters: every schedule kind and physical event against closed forms
and independent composite-body computations (parallel-axis theorem)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvtrack.dynamics.variations import ParameterSchedule, SamplePickup, Sloshing
from auvtrack.dynamics.vehicle import load_vehicle, shipped_vehicles
from tests.support import skew


def composite_mrb(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> np.ndarray:
    """M_RB about the origin of bodies (mass, CoG, inertia about own CoG), combined through
    the composite CoG with the parallel-axis theorem (an independent route)."""
    m = sum(p[0] for p in parts)
    rg = sum(p[0] * p[1] for p in parts) / m
    i_g = np.zeros((3, 3))
    for mi, ri, ii in parts:
        d = ri - rg
        i_g += ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    s = skew(rg)
    return np.block([[m * np.eye(3), -m * s], [m * s, i_g - m * s @ s]])


@pytest.fixture(scope="module")
def rexrov():
    return load_vehicle("rexrov")


def test_sample_pickup_is_an_exact_jump_of_mass_cog_and_inertia(rexrov) -> None:
    r_s = np.array([1.2, -0.3, 0.4])
    veh = rexrov.with_variations(SamplePickup(time=30.0, mass=60.0, position=tuple(r_s)))
    before, after = veh.structure(29.999), veh.structure(30.0)
    nominal = rexrov.structure(0.0)
    np.testing.assert_array_equal(before.M, nominal.M)
    rb = rexrov.spec.rigid_body
    ref = composite_mrb(
        [(rb.mass, np.asarray(rb.r_g), np.asarray(rb.inertia)), (60.0, r_s, np.zeros((3, 3)))]
    )
    m_a = rexrov.spec.added_mass.as_array()
    np.testing.assert_allclose(after.M, ref + m_a, rtol=1e-12, atol=1e-9)
    assert after.mass == pytest.approx(rb.mass + 60.0, rel=1e-15)
    assert after.weight == pytest.approx((rb.mass + 60.0) * 9.81, rel=1e-14)
    assert after.buoyancy == pytest.approx(before.buoyancy, rel=1e-15)
    np.testing.assert_allclose(after.r_g, 60.0 * r_s / (rb.mass + 60.0), rtol=1e-13)
    np.testing.assert_array_equal(after.M_dot, np.zeros((6, 6)))
    assert 30.0 in veh.breakpoints()


def test_sample_with_volume_adds_buoyancy_at_its_position(rexrov) -> None:
    r_s = np.array([1.0, 0.0, 0.5])
    veh = rexrov.with_variations(
        SamplePickup(time=1.0, mass=20.0, position=tuple(r_s), volume=0.004)
    )
    s0, s1 = rexrov.structure(0.0), veh.structure(2.0)
    rho_g = 1028.0 * 9.81
    assert s1.buoyancy - s0.buoyancy == pytest.approx(rho_g * 0.004, rel=1e-12)
    expected_rb = (s0.buoyancy * s0.r_b + rho_g * 0.004 * r_s) / s1.buoyancy
    np.testing.assert_allclose(s1.r_b, expected_rb, rtol=1e-12)


@pytest.mark.parametrize("t", [40.3, 41.7, 44.05, 52.9])
def test_sloshing_equals_a_point_mass_moving_in_its_tank(rexrov, t: float) -> None:
    r0 = np.array([0.5, 0.2, 0.1])
    e = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    ev = Sloshing(start=40.0, stop=60.0, mass=80.0, position=tuple(r0), direction=tuple(e),
                  amplitude=0.15, frequency_hz=0.4)
    veh = rexrov.with_variations(ev)
    rb = rexrov.spec.rigid_body
    r_l = r0 + 0.15 * math.sin(2 * math.pi * 0.4 * (t - 40.0)) * e
    dry = composite_mrb(
        [(rb.mass, np.asarray(rb.r_g), np.asarray(rb.inertia))]
    ) - composite_mrb([(80.0, r0, np.zeros((3, 3)))])
    ref = dry + composite_mrb([(80.0, r_l, np.zeros((3, 3)))])
    s = veh.structure(t)
    np.testing.assert_allclose(s.M - rexrov.spec.added_mass.as_array(), ref, rtol=1e-11,
                               atol=1e-8)
    assert s.mass == pytest.approx(rb.mass, rel=1e-15)


def test_sloshing_stops_at_rest_after_whole_periods(rexrov) -> None:
    ev = Sloshing(start=10.0, stop=21.3, mass=50.0, amplitude=0.2, frequency_hz=0.5)
    assert ev.effective_stop == pytest.approx(22.0)
    veh = rexrov.with_variations(ev)
    left = veh.structure(22.0, side=21.9).M
    right = veh.structure(22.0).M
    np.testing.assert_allclose(left, right, atol=1e-9)
    np.testing.assert_allclose(right, rexrov.structure(0.0).M, atol=1e-12)


def central_difference(veh, t: float, h: float = 1e-4) -> np.ndarray:
    return (veh.structure(t + h, side=t).M - veh.structure(t - h, side=t).M) / (2 * h)


@pytest.mark.parametrize(
    "variation",
    [
        Sloshing(start=0.0, stop=100.0, mass=80.0, position=(0.3, 0.0, 0.2), amplitude=0.2,
                 frequency_hz=0.3),
        ParameterSchedule(parameter="added_mass", kind="periodic", delta=[50, 80, 200, 20, 30, 10],
                          frequency_hz=0.2, phase=0.3),
        ParameterSchedule(parameter="r_g", kind="ramp", delta=[0.02, -0.01, 0.03], start=0.0,
                          end=100.0),
        ParameterSchedule(parameter="r_g", kind="random_smooth", delta=[0.02, 0.02, 0.01],
                          bandwidth_hz=0.5),
        ParameterSchedule(parameter="inertia", kind="random_smooth", delta=[30.0, 40.0, 20.0],
                          bandwidth_hz=0.3),
    ],
)
def test_mass_matrix_rate_is_the_derivative_of_the_smooth_part(rexrov, variation) -> None:
    veh = rexrov.with_variations(variation, seed=3)
    for t in (3.1, 17.4, 55.55):
        s = veh.structure(t)
        fd = central_difference(veh, t)
        np.testing.assert_allclose(s.M_dot, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
        assert np.linalg.eigvalsh(s.M).min() > 0.0


@pytest.mark.parametrize("kind", ["periodic", "ramp", "random_smooth", "random_jumps", "jumps"])
def test_cog_shift_keeps_mass_and_inertia_about_the_cog(rexrov, kind: str) -> None:
    """An r_g schedule moves the CoG of the nominal mass: m and I_g are invariant, and the
    CoG follows the profile exactly (the quadratic terms of I_o are exact)."""
    delta = [0.03, -0.02, 0.04]
    extra: dict[str, object] = {
        "periodic": {"delta": delta, "frequency_hz": 0.25, "phase": 0.4},
        "ramp": {"delta": delta, "start": 5.0, "end": 50.0},
        "random_smooth": {"delta": delta, "bandwidth_hz": 0.4, "n_modes": 5},
        "random_jumps": {"delta": delta, "interval": 7.0, "start": 2.0, "stop": 80.0},
        "jumps": {"times": [10.0, 30.0], "deltas": [delta, [-0.01, 0.05, 0.0]]},
    }[kind]
    veh = rexrov.with_variations(ParameterSchedule(parameter="r_g", kind=kind, **extra), seed=5)
    rb = rexrov.spec.rigid_body
    ts = np.linspace(0.0, 90.0, 37)
    for t in ts:
        s = veh.structure(float(t))
        sg = skew(s.r_g)
        i_o = s.M[3:, 3:] - rexrov.spec.added_mass.as_array()[3:, 3:]
        i_g = i_o + s.mass * sg @ sg
        np.testing.assert_allclose(i_g, rb.inertia, atol=1e-9)
        assert s.mass == pytest.approx(rb.mass, rel=1e-15)
        assert np.all(np.abs(s.r_g - np.asarray(rb.r_g)) <= np.abs(delta) + 0.05 + 1e-12)
    if kind == "periodic":
        t = 12.3
        expected = np.asarray(delta) * math.sin(2 * math.pi * 0.25 * t + 0.4)
        np.testing.assert_allclose(veh.structure(t).r_g, expected, atol=1e-13)
    if kind == "ramp":
        np.testing.assert_allclose(veh.structure(27.5).r_g, 0.5 * np.asarray(delta), atol=1e-13)
        np.testing.assert_allclose(veh.structure(70.0).r_g, delta, atol=1e-13)
    if kind == "jumps":
        np.testing.assert_allclose(veh.structure(20.0).r_g, delta, atol=1e-13)
        np.testing.assert_allclose(
            veh.structure(31.0).r_g, np.add(delta, [-0.01, 0.05, 0.0]), atol=1e-13
        )


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_schedules_are_bounded_and_reproducible(seed: int) -> None:
    veh0 = load_vehicle("rexrov2")
    bound = np.array([100.0, 150.0, 300.0, 40.0, 60.0, 20.0])
    smooth = ParameterSchedule(parameter="added_mass", kind="random_smooth", delta=bound.tolist(),
                               bandwidth_hz=0.5, n_modes=8)
    jumps = ParameterSchedule(parameter="damping_linear", kind="random_jumps",
                              delta=[10.0] * 6, interval=3.0, start=0.0, stop=30.0)
    a = veh0.with_variations(smooth, jumps, seed=seed)
    b = veh0.with_variations(smooth, jumps, seed=seed)
    c = veh0.with_variations(smooth, jumps, seed=seed + 1)
    m_a0 = veh0.spec.added_mass.as_array()
    d_l0 = veh0.spec.damping.as_arrays()[0]
    ts = np.linspace(0.0, 40.0, 81)
    diff = []
    for t in ts:
        sa, sb, sc = a.structure(float(t)), b.structure(float(t)), c.structure(float(t))
        np.testing.assert_array_equal(sa.M, sb.M)
        dm = np.diag(sa.M - veh0.structure(float(t)).M)
        assert np.all(np.abs(dm) <= bound + 1e-9)
        dd = np.diag(sa.D_l - d_l0)
        assert np.all(np.abs(dd) <= 10.0 + 1e-12)
        if t >= 30.0:
            np.testing.assert_allclose(sa.D_l, d_l0, atol=1e-12)
        diff.append(np.abs(sa.M - sc.M).max())
        assert np.linalg.eigvalsh(sa.M).min() > 0.0
        np.testing.assert_allclose(sa.M - m_a0 - (veh0.structure(0.0).M - m_a0),
                                   np.diag(dm), atol=1e-9)
    assert max(diff) > 0.0


def test_each_schedule_kind_follows_its_closed_form() -> None:
    veh0 = load_vehicle("rexrov")
    base = veh0.spec.damping.as_arrays()[1][2, 2, 2]

    def dq33(kind: str, t: float, **kw: object) -> float:
        v = veh0.with_variations(
            ParameterSchedule(parameter="damping_quadratic", kind=kind, **kw)  # type: ignore[arg-type]
        )
        return float(v.structure(t).D_q[2, 2, 2] - base)

    d = [0.0, 0.0, 100.0, 0.0, 0.0, 0.0]
    assert dq33("constant", 5.0, delta=d, start=4.0) == pytest.approx(100.0)
    assert dq33("constant", 3.9, delta=d, start=4.0) == 0.0
    assert dq33("jumps", 15.0, times=[10.0, 20.0], deltas=[d, d]) == pytest.approx(100.0)
    assert dq33("jumps", 25.0, times=[10.0, 20.0], deltas=[d, d]) == pytest.approx(200.0)
    assert dq33("periodic", 7.0, delta=d, frequency_hz=0.1, start=2.0, stop=50.0) == (
        pytest.approx(100.0 * math.sin(2 * math.pi * 0.1 * 5.0))
    )
    assert dq33("periodic", 60.0, delta=d, frequency_hz=0.1, start=2.0, stop=50.0) == 0.0
    assert dq33("ramp", 15.0, delta=d, start=10.0, end=30.0) == pytest.approx(25.0)


def test_parameters_at_many_instants_are_those_at_each(rexrov) -> None:
    """Schedule.values (one compiled loop, the monitors' path) equals value(t) at each
    instant, bit for bit, on and between the jumps of a pickup and through sloshing."""
    veh = rexrov.with_variations(
        SamplePickup(time=20.0, mass=80.0, position=(1.0, 0.3, 0.4)),
        Sloshing(start=10.0, stop=45.0, mass=60.0, position=(0.2, 0.0, 0.1), amplitude=0.15,
                 frequency_hz=0.35),
    )
    ts = np.concatenate([np.linspace(0.0, 60.0, 601), [10.0, 20.0, 45.0, np.nextafter(20.0, 0.0)]])
    many = veh.schedule.values(ts)
    each = np.array([veh.parameters(t) for t in ts])
    assert np.array_equal(many, each)
    # and the pickup is in it: the mass jumps by 80 kg at t = 20 s, not before
    m = veh.schedule.values(np.array([np.nextafter(20.0, 0.0), 20.0]))[:, 0]
    assert m[1] - m[0] == pytest.approx(80.0)


def test_mass_and_volume_schedules_have_physical_meaning() -> None:
    veh0 = load_vehicle("rexrov")
    pos = (0.4, 0.0, 0.6)
    v = veh0.with_variations(
        ParameterSchedule(parameter="mass", kind="ramp", delta=40.0, start=0.0, end=10.0,
                          position=pos),
        ParameterSchedule(parameter="volume", kind="constant", delta=0.01, start=5.0),
    )
    s = v.structure(20.0)
    s0 = veh0.structure(0.0)
    assert s.mass - s0.mass == pytest.approx(40.0)
    np.testing.assert_allclose(s.r_g, 40.0 * np.asarray(pos) / s.mass, rtol=1e-13)
    assert s.buoyancy - s0.buoyancy == pytest.approx(1028.0 * 9.81 * 0.01, rel=1e-12)
    assert v.structure(5.0).mass - s0.mass == pytest.approx(20.0)


@pytest.mark.parametrize("name", sorted(shipped_vehicles()))
def test_mass_matrix_stays_positive_definite_under_every_schedule(name: str) -> None:
    veh0 = load_vehicle(name)
    m0 = veh0.spec.rigid_body.mass
    v = veh0.with_variations(
        SamplePickup(time=5.0, mass=0.05 * m0, position=(0.2, 0.1, 0.1)),
        Sloshing(start=2.0, stop=30.0, mass=0.04 * m0, amplitude=0.05, frequency_hz=0.4),
        ParameterSchedule(parameter="added_mass", kind="random_smooth",
                          delta=(0.3 * np.diag(veh0.spec.added_mass.as_array())).tolist(),
                          bandwidth_hz=0.3),
        ParameterSchedule(parameter="inertia", kind="periodic",
                          delta=(0.2 * np.diag(veh0.spec.rigid_body.inertia)).tolist(),
                          frequency_hz=0.05),
        seed=11,
    )
    for t in np.linspace(0.0, 40.0, 161):
        s = v.structure(float(t))
        np.testing.assert_allclose(s.M, s.M.T, atol=1e-12 * np.abs(s.M).max())
        assert np.linalg.eigvalsh(s.M).min() > 0.0
