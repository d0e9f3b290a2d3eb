"""Real time: the loop that runs a controller on a QUBE-Servo, the Quanser HIL adapter, a
virtual QUBE behind the same interface, and the safety around them (docs/hardware.md).

Depends on :mod:`furuta.sim`, :mod:`furuta.control`, :mod:`furuta.plant` and the base modules;
the command line (``furuta run``, ``furuta hw``) sits on top.  Quanser's ``quanser.hardware``
is imported only when a real QUBE is opened.
"""

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

from furuta.hardware.clock import FakeClock, WallClock  # noqa: E402
from furuta.hardware.device import RAD_PER_COUNT, HardwareError, HILFault, Qube  # noqa: E402
from furuta.hardware.hil import BOARDS, QubeHIL  # noqa: E402
from furuta.hardware.log import COLUMNS, STOP_REASONS, RunLog, read_csv  # noqa: E402
from furuta.hardware.loop import ControllerPolicy, Limits, Session, SignalPolicy  # noqa: E402
from furuta.hardware.virtual import VirtualQube, host_sensors  # noqa: E402

#: the ``--hardware`` choices
HARDWARE = ("virtual", *BOARDS)

__all__ = [
    "BOARDS", "COLUMNS", "HARDWARE", "RAD_PER_COUNT", "STOP_REASONS", "ControllerPolicy",
    "FakeClock", "HILFault", "HardwareError", "Limits", "Qube", "QubeHIL", "RunLog", "Session",
    "SignalPolicy", "VirtualQube", "WallClock", "host_sensors", "read_csv",
]
