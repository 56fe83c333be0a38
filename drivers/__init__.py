"""Robot drivers (installed as ``agentd.drivers``): the protocol, the loopback driver, the registry.

See :mod:`agentd.drivers.base` for the protocol and :mod:`agentd.drivers.registry` for how drivers
are found (entry-point group ``agentd.drivers``).
"""

from .base import (
    DEFAULT_DEADMAN_S,
    MAX_DEADMAN_S,
    Driver,
    DriverError,
    DriverFault,
    DriverStats,
    DriverTimeout,
    DriverUnavailable,
    Odometry,
    clamp_command,
)
from .registry import (
    DriverLoadError,
    UnknownDriverError,
    available_drivers,
    create_driver,
    describe_drivers,
    load_driver,
)

__all__ = [
    "DEFAULT_DEADMAN_S",
    "MAX_DEADMAN_S",
    "Driver",
    "DriverError",
    "DriverFault",
    "DriverLoadError",
    "DriverStats",
    "DriverTimeout",
    "DriverUnavailable",
    "Odometry",
    "UnknownDriverError",
    "available_drivers",
    "clamp_command",
    "create_driver",
    "describe_drivers",
    "load_driver",
]
