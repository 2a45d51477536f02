"""Validated description of the error-state Kalman filter (issue 19, item 2;
docs/estimation.md): output rate, innovation gate, history kept for delayed fixes, noise
scales and the initial uncertainty.

The filter's noise model is not set here: Q comes from the IMU's file (noise densities, bias
random walk and Gauss-Markov bias) and R from each aiding sensor's file; the two scale keys
multiply them (a tuning knob, and the means of the consistency tests).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field

from auvtrack.io.config import Frozen, PathSafeName, read_toml, validate

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class InitialSigma(Frozen):
    """One standard deviation of each error-state block at the first IMU instant (P0 is
    diagonal with their squares, per axis).

    Attributes
    ----------
    position : float
        Of each NED component of the IMU's position [m], > 0.
    velocity : float
        Of each NED component of its velocity [m/s], > 0.
    roll_pitch_deg : float
        Of the attitude error about the body x and y axes [deg], > 0.
    yaw_deg : float
        Of the attitude error about the body z axis [deg], > 0.
    accel_bias : float
        Of each accelerometer bias, sensor frame [m/s^2], > 0.
    gyro_bias : float
        Of each gyro bias, sensor frame [rad/s], > 0.
    """

    position: Positive = 1.0
    velocity: Positive = 0.1
    roll_pitch_deg: Positive = 1.0
    yaw_deg: Positive = 5.0
    accel_bias: Positive = 0.01
    gyro_bias: Positive = 1.0e-4


class EskfSpec(Frozen):
    """The filter's settings.

    Attributes
    ----------
    kind : "eskf"
    name : str
    rate_hz : float
        Rate of the estimate's output rows [Hz], > 0; the IMU's rate must be an integer
        multiple of it (the filter predicts at every IMU sample).
    gate_probability : float
        Innovation gate: an update whose NIS exceeds the chi-square quantile of this
        probability (with the measurement's dimension as degrees of freedom) is rejected
        and counted; in (0, 1], 1 turns the gate off.
    history_s : float
        How far back a delayed reading may be stamped and still be applied exactly [s],
        > 0: the filter keeps the states, covariances and IMU inputs of that window.
    process_noise_scale, measurement_noise_scale : float
        Factors on Q and on every R [-], > 0 (1: the sensor files' values).
    gravity : float
        g [m/s^2], > 0 (the same constant as the sensor models).
    initial : InitialSigma
        P0 where the caller gives none.
    """

    kind: Literal["eskf"] = "eskf"
    name: PathSafeName = "eskf"
    description: str = ""
    rate_hz: Positive
    gate_probability: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.9999
    history_s: Positive = 2.0
    process_noise_scale: Positive = 1.0
    measurement_noise_scale: Positive = 1.0
    gravity: Positive = 9.81
    initial: InitialSigma = InitialSigma()


def eskf_spec(data: dict[str, Any], *, file: str | Path | None = None) -> EskfSpec:
    """Validate a mapping (a TOML table) as an :class:`EskfSpec`.

    Raises
    ------
    ConfigError
        Naming the file, the key, the value and what is allowed; unknown keys are errors.
    """
    return validate(EskfSpec, data, file=file)


def load_eskf_spec(path: str | Path) -> EskfSpec:
    """Read and validate a filter file (TOML).

    Raises
    ------
    ConfigError
        Naming the file, the key, the value and what is allowed.
    """
    return eskf_spec(read_toml(path), file=path)
