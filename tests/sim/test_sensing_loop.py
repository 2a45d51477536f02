"""Sensors and the estimator inside the sampled closed loop (auvtrack.sim.sensing_loop;
docs/estimation.md, "In the closed loop")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auvtrack.control.base import Command, Measurement, PythonController
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sensing.setup import SensingSpec
from auvtrack.sim.engine import simulate

PERFECT = ("perfect-imu", "perfect-dvl", "perfect-pressure", "perfect-compass", "perfect-usbl")
SHIPPED = ("stim300", "workhorse-600", "ms5837-30ba", "hmr3200", "evologics-s2cr-18-34")


def _parts(*overrides: str) -> dict[str, Any]:
    spec, _ = load_scenario(
        "paper-case-study", ["controller.rate_hz=25", "duration=12", *overrides]
    )
    return build(spec)


def _run(parts: dict[str, Any], sensing: SensingSpec | None, **kw: Any) -> Any:
    kwargs = {**parts["kwargs"], "sensing": sensing, **kw}
    return simulate(parts["vehicle"], parts["mission"], parts["controller"], **kwargs)


@pytest.fixture(scope="module")
def case() -> dict[str, Any]:
    return _parts()


@pytest.fixture(scope="module")
def plain(case: dict[str, Any]) -> Any:
    return _run(case, None)


@pytest.mark.parametrize("estimator", ["none", "eskf"])
def test_sensing_beside_a_controller_that_reads_the_truth_changes_no_bit(
    case: dict[str, Any], plain: Any, estimator: str
) -> None:
    """Sensors act on nothing and split no step: with the controller reading the truth,
    every channel of the sensor-free sampled run is the same bits (perfect sensors and no
    filter; shipped sensors with the filter beside)."""
    sensors = PERFECT if estimator == "none" else SHIPPED
    got = _run(case, SensingSpec(sensors=sensors, estimator=estimator,
                                 controller_reads="truth", seabed_depth=60.0))  # fmt: skip
    assert got.status == "completed"
    np.testing.assert_array_equal(got.time, plain.time)
    for name, ch in plain.channels.items():
        np.testing.assert_array_equal(np.asarray(got.channels[name].data), np.asarray(ch.data),
                                      err_msg=name)  # fmt: skip
    assert any(k.startswith("sensor_") for k in got.channels)


@pytest.fixture(scope="module")
def sensed(case: dict[str, Any]) -> Any:
    return _run(case, SensingSpec(sensors=SHIPPED, seabed_depth=60.0))


def test_the_controller_reading_the_estimate_tracks_and_differs(plain: Any, sensed: Any) -> None:
    """The premise of the test above (reading the estimate changes the run), and the
    estimate is good: its position error against the truth a few centimetres, the tracking
    close to the run on the truth."""
    assert sensed.status == "completed"
    eta, eta0 = np.asarray(sensed.channels["eta_n"].data), np.asarray(plain.channels["eta_n"].data)
    assert np.max(np.abs(eta - eta0)) > 1e-4
    err = np.asarray(sensed.channels["est_error"].data)
    rms = np.sqrt(np.nanmean(err[:, 0:3] ** 2, axis=0))
    assert np.all(rms < 0.05), rms
    assert np.max(np.abs(eta[:, :3] - eta0[:, :3])) < 0.1
    counts = sensed.solver["sensing"]["updates"]
    assert counts["dvl"]["accepted"] > 50 and counts["usbl"]["accepted"] >= 10


def test_the_recorded_estimate_error_is_truth_minus_estimate(sensed: Any) -> None:
    """est_error's position block == the true minus the estimated position of the IMU's
    origin, computed here from the logged truth (eta_n at the estimate's instants that are
    log points) and the recorded estimate of O (est_p_n, est_rpy): p + R(Theta) l."""
    from scipy.spatial.transform import Rotation

    from auvtrack.sensing.load import load_sensor

    lever = np.asarray(load_sensor("stim300").spec.mount.lever_arm_b)
    t_est = sensed.time_of("est_p_n")
    common, i_est, i_log = np.intersect1d(np.round(t_est, 9), np.round(sensed.time, 9),
                                          return_indices=True)  # fmt: skip
    assert common.size > 10

    def imu_point(p: np.ndarray, rpy: np.ndarray) -> np.ndarray:
        r = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix()  # Rz(psi) Ry(theta) Rx(phi)
        return p + r @ lever

    eta = np.asarray(sensed.channels["eta_n"].data)[i_log]
    true = imu_point(eta[:, :3], eta[:, 3:6])
    est = imu_point(np.asarray(sensed.channels["est_p_n"].data)[i_est],
                    np.asarray(sensed.channels["est_rpy"].data)[i_est])  # fmt: skip
    err = np.asarray(sensed.channels["est_error"].data)[i_est, 0:3]
    np.testing.assert_allclose(err, true - est, rtol=0.0, atol=1e-9)
    assert np.max(np.abs(err)) > 1e-3  # the estimate is not the truth


def test_readings_and_estimate_reach_a_python_controller(case: dict[str, Any]) -> None:
    """A plain-Python controller reads eta_n, nu_b = the estimate's, the covariance, and
    the last readings of each sensor (delivered or not, with their delivery stamps)."""
    seen: list[tuple[float, np.ndarray, np.ndarray, float, int]] = []

    class Probe:
        def reset(self, setup: Any) -> None:
            pass

        def update(self, t: float, m: Measurement) -> Any:
            assert m.estimate is not None
            np.testing.assert_array_equal(m.eta_n, m.estimate.eta_n)
            np.testing.assert_array_equal(m.nu_b, m.estimate.nu_b)
            imu = m.readings["stim300"]
            seen.append((t, m.eta_n.copy(), m.estimate.cov.diagonal().copy(), float(imu["t"][-1]),
                         len(m.readings)))  # fmt: skip
            return Command(tau_b=np.zeros(6))

    parts = _parts()
    res = simulate(
        parts["vehicle"],
        parts["mission"],
        PythonController(Probe(), rate_hz=25.0),
        **{
            **parts["kwargs"],
            "duration": 2.0,
            "sensing": SensingSpec(sensors=SHIPPED, seabed_depth=60.0),
        },
    )
    assert res.status == "completed", res.message
    assert len(seen) == 50
    for t, _, var, t_imu, n in seen[1:]:
        assert t - 0.008 - 1e-9 <= t_imu <= t + 1e-9  # the IMU sample at or before t
        assert np.all(var > 0.0) and n == 5


def test_bad_sensing_input_names_the_key(case: dict[str, Any]) -> None:
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=("stim300", "workhorse-600")))
    assert e.value.key == "sensing.seabed_depth"
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=("stim300", "perfect-imu"), seabed_depth=50.0))
    assert e.value.key == "sensing.sensors[1]"
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=("workhorse-600",), seabed_depth=50.0))
    assert e.value.key == "sensing.sensors"
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=PERFECT, estimator="none", seabed_depth=50.0))
    assert e.value.key == "sensing.controller_reads"
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=SHIPPED, seabed_depth=50.0, eskf={"rate_hz": 7.0}))
    assert e.value.key == "rate_hz" or "rate" in str(e.value)
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=SHIPPED, seabed_depth=50.0, eskf={"gate": 0.9}))
    assert e.value.key is not None and e.value.key.startswith("sensing.eskf")
    with pytest.raises(ConfigError) as e:
        _run(case, SensingSpec(sensors=SHIPPED, seabed_depth=2.0))  # above the vehicle
    assert e.value.key == "sensing.seabed_depth"
    cont = build(load_scenario("paper-case-study", ["duration=1"])[0])  # continuous law
    with pytest.raises(ConfigError) as e:
        _run(cont, SensingSpec(sensors=SHIPPED, seabed_depth=50.0))
    assert e.value.key == "sensing"


def test_no_position_aiding_on_a_long_run_warns_with_the_drift(case: dict[str, Any]) -> None:
    with pytest.warns(UserWarning, match="no position aiding"):
        try:
            _run(case, SensingSpec(sensors=SHIPPED[:4], seabed_depth=60.0), duration=61.0)
        except Exception:  # the warning is what is asserted; the run itself may go on
            pass


def test_scenario_table_runs_and_rejects_unknown_keys(tmp_path: Path) -> None:
    spec, _ = load_scenario(
        "paper-case-study",
        [
            "controller.rate_hz=25",
            "duration=1",
            'sensing={sensors=["stim300","workhorse-600","ms5837-30ba","hmr3200",'
            '"evologics-s2cr-18-34"], seabed_depth=60.0}',
        ],
    )
    parts = build(spec)
    assert parts["kwargs"]["sensing"].sensors[0] == "stim300"
    with pytest.raises(ConfigError) as e:
        load_scenario("paper-case-study", ['sensing={sensors=["stim300"], seabed=3.0}'])
    assert "seabed" in str(e.value)
