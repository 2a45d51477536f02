"""What a run senses and estimates: the ``[sensing]`` table of a scenario (issue 19,
items 1, 2 and 4; docs/estimation.md, "In the closed loop").

```toml
[sensing]
sensors = ["stim300", "workhorse-600", "ms5837-30ba", "hmr3200", "evologics-s2cr-18-34"]
estimator = "eskf"              # or "none": the sensors are sampled and recorded only
controller_reads = "estimate"   # or "truth" (the sensors and filter run beside it)
seabed_depth = 120.0            # m, NED down (bottom lock of a DVL)
usbl_transceiver_n = [0.0, 0.0, 0.0]

[sensing.eskf]                  # the filter's settings (auvtrack.sensing.eskf_spec)
rate_hz = 25.0
```
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from auvtrack.io.config import Frozen
from auvtrack.sensing.eskf_spec import EskfSpec


class SensingSpec(Frozen):
    """The sensors of a run, its estimator and what the controller reads.

    Attributes
    ----------
    sensors : tuple of str
        Shipped sensors by name (``auvtrack sensors``: "stim300", "workhorse-600", ...,
        "perfect-imu", ...) or sensor files (TOML, a path relative to the scenario file);
        at most one of each kind, an IMU among them when the estimator is "eskf".
    estimator : "eskf" | "none"
        The error-state Kalman filter (docs/estimation.md), or none: the readings are
        recorded, and the controller must read the truth.
    controller_reads : "estimate" | "truth"
        What the controller's measurement holds as ``eta_n`` and ``nu_b``: the filter's
        estimate, or the true state (for comparison: sensors and filter then run beside it
        and are recorded, and the run is the sensor-free sampled run bit for bit).
    seabed_depth : float, optional
        Depth of a flat seabed [m], NED down: a DVL's bottom lock; required with a DVL.
    usbl_transceiver_n : (3,) float
        NED position of the USBL transceiver [m] (the ship).
    noise_scale : float
        Factor on every sensor's noise (:func:`scaled`; 1: the files' values, > 0): the
        sensors are that much worse, and the filter, which models the sensors it is given,
        knows it (docs/estimation.md, "The noise table").
    eskf : EskfSpec, optional
        The filter's settings; by default an output rate of the IMU's rate divided by the
        whole number nearest to IMU rate / 25 Hz.
    """

    sensors: tuple[str, ...] = Field(min_length=1)
    estimator: Literal["eskf", "none"] = "eskf"
    controller_reads: Literal["estimate", "truth"] = "estimate"
    seabed_depth: Annotated[float, Field(allow_inf_nan=False)] | None = None
    usbl_transceiver_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_scale: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1.0
    eskf: dict[str, Any] | None = None

    @field_validator("usbl_transceiver_n")
    @classmethod
    def _finite(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(c) for c in v):
            raise ValueError("must be three finite NED coordinates [m]")
        return v

    def eskf_spec(self, imu_rate_hz: float) -> EskfSpec:
        """The filter's settings: the ``eskf`` table validated (key ``sensing.eskf``), its
        rate defaulted (class docstring)."""
        from auvtrack.errors import ConfigError
        from auvtrack.sensing.eskf_spec import eskf_spec

        data = dict(self.eskf or {})
        data.setdefault("rate_hz", imu_rate_hz / max(1, round(imu_rate_hz / 25.0)))
        try:
            return eskf_spec(data)
        except ConfigError as exc:
            raise ConfigError(
                exc.problem,
                key=f"sensing.eskf.{exc.key}" if exc.key else "sensing.eskf",
                value=exc.value,
            ) from None


#: The noise fields of each sensor kind that :func:`scaled` multiplies (the IMU's are
#: those of each triad).
NOISE_FIELDS = {
    "imu": ("noise_density", "random_walk", "bias_sigma"),
    "dvl": ("beam_noise",),
    "pressure": ("noise",),
    "compass": ("noise_deg",),
    "usbl": ("sigma_floor", "sigma_slant_fraction"),
    "gnss": ("sigma_horizontal", "sigma_vertical"),
}


def scaled(spec: Any, k: float) -> Any:
    """The sensor spec with its noise (:data:`NOISE_FIELDS`: white noise, bias instability
    and random walk; beam, pressure and heading noise; fix sigmas) times k; biases,
    offsets, resolutions, scale errors and outliers unchanged."""
    if k == 1.0:
        return spec
    fields = NOISE_FIELDS[spec.kind]
    if spec.kind == "imu":
        return spec.model_copy(update={
            t: getattr(spec, t).model_copy(update={f: k * getattr(getattr(spec, t), f)
                                                   for f in fields})
            for t in ("accelerometer", "gyroscope")
        })  # fmt: skip
    return spec.model_copy(update={f: k * getattr(spec, f) for f in fields})
