"""The pymavlink dialect every module of this package uses (and the only pymavlink import).

Dialect ``ardupilotmega`` (a superset of ``common``), wire protocol MAVLink 2: ``MAVLINK20=1``
must be set before pymavlink is first imported (it is process-global).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # must precede any pymavlink import (process-global)
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MavMessage = mavlink2.MAVLink_message
MAVError = mavlink2.MAVError

__all__ = ["MAVError", "MavMessage", "mavlink2"]
