"""Sensor models (issue 19, item 1): data files of sensors loaded into validated specs, and
compiled sampling kernels that turn the truth into readings with noise and bias.

Standalone (docs/sensors.md) and, through :mod:`auvtrack.sensing.online` and
``[sensing]``, in the sampled closed loop (docs/estimation.md): the IMU
(:mod:`auvtrack.sensing.imu`), the DVL (:mod:`auvtrack.sensing.dvl`), depth from pressure
(:mod:`auvtrack.sensing.pressure`), the compass (:mod:`auvtrack.sensing.compass`), the USBL
(:mod:`auvtrack.sensing.usbl`) and GNSS at the surface (:mod:`auvtrack.sensing.gnss`).
Each sensor draws from its own random stream (:func:`auvtrack.sensing.streams.sensor_stream`).
"""

from auvtrack.sensing.compass import Compass, CompassRecord, load_compass, load_compass_spec
from auvtrack.sensing.dvl import Dvl, DvlRecord, load_dvl, load_dvl_spec
from auvtrack.sensing.gnss import Gnss, GnssRecord, load_gnss, load_gnss_spec
from auvtrack.sensing.imu import Imu, ImuRecord, load_imu
from auvtrack.sensing.load import (
    PERFECT_SET,
    AnySensor,
    load_sensor,
    perfect_set,
    sensor_from_spec,
)
from auvtrack.sensing.pressure import (
    PressureRecord,
    PressureSensor,
    load_pressure,
    load_pressure_spec,
)
from auvtrack.sensing.spec import (
    CompassSpec,
    DvlSpec,
    GnssSpec,
    ImuSpec,
    PressureSpec,
    UsblSpec,
    load_imu_spec,
    load_sensor_spec,
)
from auvtrack.sensing.streams import sensor_seed_sequence, sensor_stream
from auvtrack.sensing.usbl import Usbl, UsblRecord, load_usbl, load_usbl_spec

__all__ = [
    "PERFECT_SET",
    "AnySensor",
    "Compass",
    "CompassRecord",
    "CompassSpec",
    "Dvl",
    "DvlRecord",
    "DvlSpec",
    "Gnss",
    "GnssRecord",
    "GnssSpec",
    "Imu",
    "ImuRecord",
    "ImuSpec",
    "PressureRecord",
    "PressureSensor",
    "PressureSpec",
    "Usbl",
    "UsblRecord",
    "UsblSpec",
    "load_compass",
    "load_compass_spec",
    "load_dvl",
    "load_dvl_spec",
    "load_gnss",
    "load_gnss_spec",
    "load_imu",
    "load_imu_spec",
    "load_pressure",
    "load_pressure_spec",
    "load_sensor",
    "load_sensor_spec",
    "load_usbl",
    "load_usbl_spec",
    "perfect_set",
    "sensor_from_spec",
    "sensor_seed_sequence",
    "sensor_stream",
]
