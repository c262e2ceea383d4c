"""The MAVLink adapter: the one package of the project that imports pymavlink.

Dialect ``ardupilotmega`` (a superset of ``common``), wire protocol MAVLink 2. See
``docs/mavlink.md``. Modules:

* :mod:`~protocol.mavlink.constants`: message ids, MAV_* numbers, type masks.
* :mod:`~protocol.mavlink.codec`: :class:`MavEncoder` (client-side builders and the generic
  :meth:`MavEncoder.pack`), :class:`FrameParser`, :class:`BadPacket`. The vehicle simulator
  builds its telemetry with these and never imports pymavlink.
* :mod:`~protocol.mavlink.signing`: :class:`SignatureVerifier`, :func:`load_signing_key`, the
  signing clock and the signing policy.
* :mod:`~protocol.mavlink.tlog`: :class:`TlogWriter`, :func:`read_tlog` (the ``.tlog`` format).
* :mod:`~protocol.mavlink.client`: :class:`MavlinkLink`, a companion (compid 191) or ground
  station (255/190) link to one vehicle; its COMMAND_LONG helpers (``set_mode``,
  ``set_custom_mode``, ``arm``, ``takeoff`` ...) in :mod:`~protocol.mavlink.commands`,
  :mod:`~protocol.mavlink.state` (:class:`VehicleState`, :class:`InvalidTarget`) and
  :mod:`~protocol.mavlink.url` (:class:`LinkUrl`) beside it.

Mode numbers and names are pure data in :mod:`protocol.autopilot_modes` (re-exported here).
"""

from __future__ import annotations

from protocol.autopilot_modes import (
    COPTER_MODE_NAMES,
    COPTER_MODES,
    decode_mode_name,
)
from protocol.mavlink import constants
from protocol.mavlink._dialect import (
    MAVError,
    MavMessage,
)
from protocol.mavlink.client import (
    MavlinkLink,
)
from protocol.mavlink.codec import (
    BadPacket,
    FrameParser,
    MavEncoder,
    float32,
    is_finite_message,
)
from protocol.mavlink.constants import *  # noqa: F403  (every name in constants.__all__)
from protocol.mavlink.signing import (
    SIGNING_EPOCH_UNIX_S,
    SignatureVerifier,
    SigningKeyError,
    load_signing_key,
    signing_timestamp_now,
)
from protocol.mavlink.state import (
    InvalidTarget,
    VehicleState,
    validate_target,
)
from protocol.mavlink.tlog import (
    NotATlog,
    TlogRecord,
    TlogWriter,
    read_tlog,
)
from protocol.mavlink.url import (
    LinkUrl,
    LinkUrlError,
)

__all__ = [
    *constants.__all__,  # one definition: the names constants.py defines
    "COPTER_MODES",
    "COPTER_MODE_NAMES",
    "SIGNING_EPOCH_UNIX_S",
    "BadPacket",
    "FrameParser",
    "InvalidTarget",
    "LinkUrl",
    "LinkUrlError",
    "MAVError",
    "MavEncoder",
    "MavMessage",
    "MavlinkLink",
    "NotATlog",
    "SignatureVerifier",
    "SigningKeyError",
    "TlogRecord",
    "TlogWriter",
    "VehicleState",
    "decode_mode_name",
    "float32",
    "is_finite_message",
    "load_signing_key",
    "read_tlog",
    "signing_timestamp_now",
    "validate_target",
]
