"""auvtrack: adaptive path tracking of underwater vehicles with time-varying dynamics.

The core is the speed-gradient adaptive controller of Jordan & Bustamante (IFAC 2007);
this package provides the 6-DOF time-varying Fossen plant it controls, parameter
schedules, a verified simulation core and labelled results.
"""

from auvtrack.errors import ConfigError, SimulationError

__version__ = "0.1.0"

__all__ = ["ConfigError", "SimulationError", "__version__"]
