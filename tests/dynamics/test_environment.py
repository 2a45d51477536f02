"""The environment: the current table and its changes, and wrench levels.

References are independent of the library: numpy.interp for piecewise-linear tables, the
values written in the test for every instant, closed-form slopes and integrals
(scipy.integrate.quad for the step window's bound).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from auvtrack.dynamics.environment import (
    CURRENT_STEP_WINDOW,
    Current,
    CurrentChange,
    CurrentTable,
    Wrench,
    WrenchLevel,
)
from auvtrack.dynamics.variations import WrenchChange
from auvtrack.errors import ConfigError

V0 = (0.1, -0.05, 0.0)
V1 = (0.3, 0.2, 0.02)  # step at 10 s
V2 = (-0.1, 0.4, 0.0)  # ramp from 30 s over 8 s
T1, T2, RAMP2 = 10.0, 30.0, 8.0
EPS = 1e-9


def _changes() -> tuple[CurrentChange, ...]:
    return (
        CurrentChange(time=T1, velocity=V1),
        CurrentChange(time=T2, velocity=V2, ramp=RAMP2),
    )


def _mean(t: float) -> np.ndarray:
    """The mean current written out by hand: V0, step to V1 at T1 (over the documented
    window), linear ramp to V2 on [T2, T2 + RAMP2]."""
    v0, v1, v2 = (np.asarray(v) for v in (V0, V1, V2))
    if t <= T1:
        return v0
    end = T1 + CURRENT_STEP_WINDOW  # as a float: its width is not exactly 1e-6 s
    if t < end:
        return v0 + (v1 - v0) * (t - T1) / (end - T1)
    if t <= T2:
        return v1
    if t < T2 + RAMP2:
        return v1 + (v2 - v1) * (t - T2) / RAMP2
    return v2


# ----------------------------------------------------------------------------- kernel


@pytest.mark.parametrize("uniform", [True, False])
def test_current_at_interpolates_like_numpy_and_holds_beyond_the_ends(uniform: bool) -> None:
    rng = np.random.default_rng(3)
    n = 40
    grid = np.linspace(2.0, 50.0, n) if uniform else np.sort(rng.uniform(2.0, 50.0, n))
    values = rng.normal(size=(n, 3))
    table = CurrentTable(grid, values)
    times = np.concatenate([rng.uniform(-5.0, 60.0, 500), grid, [2.0, 50.0, -1e9, 1e9]])
    got = np.array([table.at(t) for t in times])
    expected = np.stack([np.interp(times, grid, values[:, i]) for i in range(3)], axis=1)
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-14)


def test_current_table_rejects_knots_that_do_not_increase() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        CurrentTable(np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        CurrentTable(np.array([0.0, 1.0]), np.zeros((3, 3)))


def test_constant_current_without_changes_is_constant() -> None:
    table = Current(velocity=V0).table(0.0, 100.0, seed=1)
    for t in (-10.0, 0.0, 37.3, 1e6):
        assert table.at(t).tolist() == list(V0)
    assert Current(velocity=V0).breakpoints().size == 0


# ----------------------------------------------------------------------------- changes


def test_current_changes_arrive_at_their_instants() -> None:
    current = Current(velocity=V0).with_changes(*_changes())
    table = current.table(0.0, 60.0, seed=0)
    # causal: the old value up to and at the instant, the new one once the step is done
    np.testing.assert_array_equal(table.at(T1 - EPS), V0)
    np.testing.assert_array_equal(table.at(T1), V0)
    np.testing.assert_allclose(table.at(T1 + CURRENT_STEP_WINDOW), V1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.at(T1 + 2 * CURRENT_STEP_WINDOW), V1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.at(T2 - EPS), V1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.at(T2 + RAMP2 + EPS), V2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.at(1e4), V2, rtol=0, atol=1e-15)
    # everywhere: the hand-written profile
    times = np.concatenate(
        [np.linspace(-5.0, 60.0, 1301), T1 + CURRENT_STEP_WINDOW * 0.3 * np.ones(1)]
    )
    got = np.array([table.at(t) for t in times])
    np.testing.assert_allclose(got, [_mean(t) for t in times], rtol=0.0, atol=1e-12)
    # the integrators stop at every kink
    np.testing.assert_array_equal(
        current.breakpoints(), [T1, T1 + CURRENT_STEP_WINDOW, T2, T2 + RAMP2]
    )


def test_a_ramp_is_continuous_with_the_stated_slope() -> None:
    table = Current(velocity=V0).with_changes(*_changes()).table(0.0, 60.0, seed=0)
    slope = (np.asarray(V2) - np.asarray(V1)) / RAMP2
    h = 1e-3
    for t in np.linspace(T2 + 2 * h, T2 + RAMP2 - 2 * h, 7):
        rate = (table.at(t + h) - table.at(t - h)) / (2 * h)
        np.testing.assert_allclose(rate, slope, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        table.at(T2 + RAMP2 / 2), (np.asarray(V1) + np.asarray(V2)) / 2, rtol=0, atol=1e-15
    )
    # continuous at both ends: the jump across a kink shrinks with the distance, as slope * d
    for t_kink in (T2, T2 + RAMP2):
        for d in (1e-3, 1e-6):
            jump = np.abs(table.at(t_kink + d) - table.at(t_kink - d))
            assert np.all(jump <= np.abs(slope) * d * (1 + 1e-6) + 1e-15)


def test_a_step_differs_from_an_ideal_step_by_the_documented_bound() -> None:
    """The position a step gives is off by |dV| w / 2 (w = CURRENT_STEP_WINDOW)."""
    table = (
        Current(velocity=V0)
        .with_changes(CurrentChange(time=T1, velocity=V1))
        .table(0.0, 20.0, seed=0)
    )
    for i in range(3):
        got, _ = quad(
            lambda t, i=i: table.at(t)[i],
            T1 - 1.0,
            T1 + 1.0,
            points=[T1, T1 + CURRENT_STEP_WINDOW],
            epsabs=1e-14,
            epsrel=1e-14,
            limit=200,
        )
        ideal = V0[i] * 1.0 + V1[i] * 1.0
        assert got - ideal == pytest.approx((V0[i] - V1[i]) * CURRENT_STEP_WINDOW / 2, abs=1e-13)


def test_changes_add_to_the_gauss_markov_mean_exactly() -> None:
    gm = dict(kind="gauss_markov", velocity=V0, sigma=(0.05, 0.03, 0.01), sample_interval=0.7)
    plain = Current(**gm).table(0.0, 60.0, seed=11)
    changed = Current(**gm, changes=_changes()).table(0.0, 60.0, seed=11)
    times = np.concatenate(
        [np.linspace(0.0, 60.0, 997), [T1, T1 + 0.5 * CURRENT_STEP_WINDOW, T2 + 0.1]]
    )
    for t in times:
        np.testing.assert_allclose(
            changed.at(t) - plain.at(t), _mean(t) - np.asarray(V0), rtol=0.0, atol=1e-12
        )


def test_with_changes_keeps_time_order_and_leaves_the_original_alone() -> None:
    base = Current(velocity=V0)
    later, earlier = _changes()[1], _changes()[0]
    current = base.with_changes(later).with_changes(earlier)
    assert [c.time for c in current.changes] == [T1, T2]
    assert base.changes == ()


@pytest.mark.parametrize(
    "second",
    [
        CurrentChange(time=T2 + RAMP2 / 2, velocity=V1),  # inside the ramp
        CurrentChange(time=T2, velocity=V1),  # the same instant
    ],
)
def test_overlapping_current_changes_are_rejected(second: CurrentChange) -> None:
    with pytest.raises(ConfigError, match="must not overlap"):
        Current().with_changes(CurrentChange(time=T2, velocity=V2, ramp=RAMP2), second)


def test_a_change_may_start_where_the_previous_ramp_ends() -> None:
    current = Current(velocity=V0).with_changes(
        CurrentChange(time=T2, velocity=V1, ramp=RAMP2),
        CurrentChange(time=T2 + RAMP2, velocity=V2, ramp=2.0),
    )
    table = current.table(0.0, 60.0, seed=0)
    np.testing.assert_allclose(table.at(T2 + RAMP2), V1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.at(T2 + RAMP2 + 1.0), np.add(V1, V2) / 2, rtol=0, atol=1e-15)


def test_current_change_fields_are_validated() -> None:
    with pytest.raises(ValueError, match="ramp"):
        CurrentChange(time=1.0, velocity=V1, ramp=-1.0)
    with pytest.raises(ValueError, match="velocity"):
        CurrentChange(time=1.0, velocity=(0.0, math.inf, 0.0))


# ----------------------------------------------------------------------------- wrench levels

BASE = (10.0, 0.0, -5.0, 0.0, 1.0, 0.0)
W1 = (-150.0, 0.0, 60.0, 0.0, 180.0, 0.0)  # step at 20 s
W2 = (-50.0, 5.0, 20.0, 0.0, 60.0, -3.0)  # ramp from 40 s over 10 s


def _levels() -> tuple[WrenchLevel, ...]:
    return (WrenchLevel(time=20.0, value=W1), WrenchLevel(time=40.0, value=W2, ramp=10.0))


def test_wrench_levels_arrive_at_their_instants() -> None:
    sched = Wrench(base=BASE).with_changes(*_levels()).packed()
    np.testing.assert_array_equal(sched.value(20.0 - EPS), BASE)
    np.testing.assert_array_equal(sched.value(20.0), W1)  # exact step, right-continuous
    np.testing.assert_array_equal(sched.value(40.0), W1)
    np.testing.assert_allclose(sched.value(45.0), np.add(W1, W2) / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sched.value(50.0), W2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sched.value(1e5), W2, rtol=0, atol=1e-12)
    # the slope of the ramp, from the schedule's rate and from central differences
    slope = (np.asarray(W2) - np.asarray(W1)) / 10.0
    np.testing.assert_allclose(sched.rate(43.0), slope, rtol=1e-12, atol=1e-12)
    h = 1e-3
    np.testing.assert_allclose(
        (sched.value(43.0 + h) - sched.value(43.0 - h)) / (2 * h), slope, rtol=1e-8, atol=1e-9
    )
    for t_kink in (40.0, 50.0):
        jump = np.abs(sched.value(t_kink + 1e-6) - sched.value(t_kink - 1e-6))
        assert np.all(jump <= np.abs(slope) * 1e-6 * (1 + 1e-6) + 1e-9)
    assert {20.0, 40.0, 50.0} <= set(sched.breakpoints().tolist())


def test_wrench_changes_add_on_top_of_the_levels() -> None:
    periodic = WrenchChange(kind="periodic", delta=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0), frequency_hz=0.1)
    with_both = Wrench(base=BASE, changes=(periodic, *_levels())).packed()
    levels_only = Wrench(base=BASE, changes=_levels()).packed()
    for t in (5.0, 20.0, 33.3, 45.0, 70.0):
        wave = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * math.sin(2 * math.pi * 0.1 * t)
        np.testing.assert_allclose(
            with_both.value(t), levels_only.value(t) + wave, rtol=0, atol=1e-12
        )


def test_wrench_levels_may_be_given_out_of_order_but_not_overlapping() -> None:
    a, b = _levels()
    np.testing.assert_array_equal(
        Wrench(base=BASE).with_changes(b, a).packed().value(45.0),
        Wrench(base=BASE).with_changes(a, b).packed().value(45.0),
    )
    with pytest.raises(ConfigError, match="must not overlap"):
        Wrench().with_changes(b, WrenchLevel(time=45.0, value=W1))
    with pytest.raises(ConfigError, match="must not overlap"):
        Wrench().with_changes(a, WrenchLevel(time=20.0, value=W2))


def test_with_changes_appends_and_keeps_the_seeded_changes_reproducible() -> None:
    noisy = Wrench(
        base=BASE,
        changes=(WrenchChange(kind="random_smooth", delta=(5.0,) * 6, bandwidth_hz=0.2),),
    )
    extended = noisy.with_changes(*_levels())
    assert extended.changes[:1] == noisy.changes and extended.changes[1:] == _levels()
    # the random change draws from the same child seed: before the first level they agree
    for t in (0.0, 7.5, 19.0):
        np.testing.assert_array_equal(extended.packed(4).value(t), noisy.packed(4).value(t))


def test_current_rate_is_the_slope_of_the_interpolated_current() -> None:
    """current_rate == the central difference of current_at inside each knot interval
    (the interpolant is linear there: exact to round-off), right-continuous at a knot, and
    zero outside the table and for a single knot."""
    from auvtrack.dynamics.environment import current_at, current_rate

    grid = np.array([0.0, 2.0, 5.0, 9.0])
    values = np.array([[0.0, 0.1, 0.0], [0.3, -0.2, 0.05], [0.3, 0.4, 0.0], [-0.1, 0.0, 0.2]])
    rate, a, b = np.empty(3), np.empty(3), np.empty(3)
    for t in (0.5, 1.9, 2.7, 4.99, 6.0, 8.5):
        current_rate(t, grid, values, rate)
        current_at(t + 1e-4, grid, values, a)
        current_at(t - 1e-4, grid, values, b)
        np.testing.assert_allclose(rate, (a - b) / 2e-4, rtol=0.0, atol=1e-9)
    current_rate(2.0, grid, values, rate)  # at a knot: the interval that starts there
    np.testing.assert_allclose(rate, (values[2] - values[1]) / 3.0, rtol=1e-15)
    for t in (-1.0, 9.0, 12.0):
        current_rate(t, grid, values, rate)
        assert np.all(rate == 0.0)
    current_rate(1.0, grid[:1], values[:1], rate)
    assert np.all(rate == 0.0)
