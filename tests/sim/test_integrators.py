"""RK4 against a tight-tolerance solve_ivp reference, its observed order, and exact
handling of parameter jumps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from auvtrack.dynamics.environment import Current, Wrench
from auvtrack.dynamics.variations import (
    ParameterSchedule,
    SamplePickup,
    Sloshing,
    WrenchChange,
)
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4, ScipyReference, _finite_index

#: The accuracy the engine claims for RK4 at its default step (VERIFIED_ACCURACY).
RK4_DEFAULT_POSITION_TOL = 1e-6

REFERENCE = ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10)
# for observed orders: RK4's error at 25 ms on the manoeuvre is within 10x of the 1e-10
# reference's own, which moved the observed orders by up to 0.4
ORDER_REFERENCE = ScipyReference(method="DOP853", rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def manoeuvre():
    """60 s open-loop manoeuvre of the RexROV with time-varying parameters: a sample pickup
    (jump), sloshing, periodic added mass, a ramp of the CoG, a current and a cable force."""
    veh = load_vehicle("rexrov").with_variations(
        SamplePickup(time=20.05, mass=80.0, position=(1.0, 0.3, 0.4)),
        Sloshing(start=10.0, stop=45.0, mass=60.0, position=(0.2, 0.0, 0.1), amplitude=0.15,
                 frequency_hz=0.35),
        ParameterSchedule(parameter="added_mass", kind="periodic",
                          delta=[80, 120, 300, 40, 60, 20], frequency_hz=0.1),
        ParameterSchedule(parameter="r_g", kind="ramp", delta=[0.01, 0.0, 0.02], start=5.0,
                          end=50.0),
    )
    thrust = Wrench(
        base=(600.0, 0.0, 300.0, 0.0, 0.0, 0.0),
        changes=(
            WrenchChange(kind="periodic", delta=(400, 500, 600, 300, 600, 400),
                         frequency_hz=0.07),
            WrenchChange(kind="jumps", times=[33.333], deltas=[(-300, 200, 0, 0, 0, -150)]),
        ),
    )
    kw = {
        "duration": 60.0,
        "initial_state": InitialState(eta=(0, 0, 20, 0.05, -0.05, 0.3),
                                      nu=(0.3, 0.0, 0.0, 0.0, 0.0, 0.02)),
        "thrust": thrust,
        "cable": Wrench(base=(-50.0, 0.0, 80.0, 0.0, 0.0, 0.0)),
        "current": Current(velocity=(0.2, -0.1, 0.0)),
        "log_interval": 0.1,
    }
    ref = simulate(veh, integrator=REFERENCE, **kw)
    assert ref.ok
    return veh, kw, ref


def max_dev(a, b) -> tuple[float, float]:
    pos = float(np.abs(a["eta_n"][:, :3] - b["eta_n"][:, :3]).max())
    ang = float(np.abs(a["eta_n"][:, 3:] - b["eta_n"][:, 3:]).max())
    return pos, ang


def test_rk4_default_step_matches_reference(manoeuvre) -> None:
    veh, kw, ref = manoeuvre
    r = simulate(veh, **kw)  # default RK4(dt=0.01)
    assert r.ok
    np.testing.assert_allclose(r.time, ref.time, atol=1e-9)
    pos, ang = max_dev(r, ref)
    assert np.ptp(ref["eta_n"][:, 0]) > 5.0  # the manoeuvre goes somewhere
    assert pos < RK4_DEFAULT_POSITION_TOL
    assert ang < RK4_DEFAULT_POSITION_TOL


def observed_orders(veh, kw, steps) -> np.ndarray:
    ref = simulate(veh, integrator=ORDER_REFERENCE, **kw)
    errs = np.array([max(max_dev(simulate(veh, integrator=RK4(dt=dt), **kw), ref))
                     for dt in steps])
    return np.log2(errs[:-1] / errs[1:])


def test_rk4_observed_order_is_four_on_a_smooth_right_hand_side(manoeuvre) -> None:
    """With the quadratic drag cancelled (a constant damping_quadratic schedule of -D_q) the
    right-hand side is smooth between breakpoints and RK4 shows its order 4."""
    veh, kw, _ = manoeuvre
    d_q = veh.spec.damping.as_arrays()[1]
    smooth = veh.with_variations(
        ParameterSchedule(parameter="damping_quadratic", kind="constant",
                          delta=[-d_q[i, i, i] for i in range(6)])
    )
    orders = observed_orders(smooth, kw, (0.05, 0.025, 0.0125))
    assert np.all(orders > 3.8) and np.all(orders < 4.2), orders


def test_rk4_order_with_quadratic_drag_is_three(manoeuvre) -> None:
    """|v_i| v is only C^1 where a velocity component changes sign, so the local error of
    the steps across such crossings is O(dt^3) and the global order drops to 3: a property
    of the model, documented in docs/numerics.md."""
    veh, kw, _ = manoeuvre
    orders = observed_orders(veh, kw, (0.1, 0.05, 0.025))
    assert np.all(orders > 2.75) and np.all(orders < 3.25), orders


def test_jump_between_grid_points_is_hit_exactly() -> None:
    """A jump at an off-grid instant: stepping to the jump keeps fourth order; smearing it
    over a step would give first order (error halving only with dt)."""
    veh = load_vehicle("rexrov").with_variations(
        SamplePickup(time=1.2345, mass=300.0, position=(1.5, 0.0, 0.5))
    )
    kw = {"duration": 5.0, "thrust": (500.0, 0, 300.0, 0, 0, 0), "log_interval": 0.5}
    ref = simulate(veh, integrator=REFERENCE, **kw)
    errs = [max(max_dev(simulate(veh, integrator=RK4(dt=dt), **kw), ref))
            for dt in (0.1, 0.05)]
    assert errs[0] / errs[1] > 12.0, errs
    r = simulate(veh, integrator=RK4(dt=0.1), **kw)
    assert r.solver["steps"] == 51  # 50 grid steps, one split at the jump
    assert r.solver["breakpoints"] == 1


@settings(max_examples=200, deadline=None)
@given(
    finite=arrays(np.float64, st.integers(0, 800), elements=st.floats(-1e308, 1e308)),
    spoil=st.lists(
        st.tuples(
            st.floats(0.0, 1.0, exclude_max=True), st.sampled_from([np.inf, -np.inf, np.nan])
        ),
        max_size=3,
    ),
)
def test_the_step_check_finds_the_first_non_finite_entry(
    finite: np.ndarray, spoil: list[tuple[float, float]]
) -> None:
    """_finite_index (one SIMD pass, then a search) against numpy's isfinite: finite arrays
    (the largest numbers included) with up to three entries made inf, -inf or nan."""
    values = finite.copy()
    for where, what in spoil if values.size else []:
        values[int(where * values.size)] = what
    bad = np.flatnonzero(~np.isfinite(values))
    assert _finite_index(values) == (int(bad[0]) if bad.size else -1)
