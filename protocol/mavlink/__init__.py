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
from protocol.mavlink.constants import (
    ARM_FORCE_MAGIC,
    MAGIC_V1,
    MAGIC_V2,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_GET_HOME_POSITION,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
    MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MAV_TYPE_QUADROTOR,
    MSG_ID_ATTITUDE,
    MSG_ID_AUTOPILOT_VERSION,
    MSG_ID_COMMAND_ACK,
    MSG_ID_COMMAND_INT,
    MSG_ID_COMMAND_LONG,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_GLOBAL_POSITION_INT,
    MSG_ID_HEARTBEAT,
    MSG_ID_HOME_POSITION,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_POSITION_TARGET_LOCAL_NED,
    MSG_ID_RADIO_STATUS,
    MSG_ID_REQUEST_DATA_STREAM,
    MSG_ID_SET_MODE,
    MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    MSG_ID_SYS_STATUS,
    SYS_STATUS_PREARM_CHECK,
    TYPE_MASK_POSITION_ONLY,
)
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
    "ARM_FORCE_MAGIC",
    "COPTER_MODES",
    "COPTER_MODE_NAMES",
    "MAGIC_V1",
    "MAGIC_V2",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_INVALID",
    "MAV_AUTOPILOT_PX4",
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_GET_HOME_POSITION",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES",
    "MAV_CMD_REQUEST_MESSAGE",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "MAV_FRAME_BODY_NED",
    "MAV_FRAME_BODY_OFFSET_NED",
    "MAV_FRAME_LOCAL_NED",
    "MAV_FRAME_LOCAL_OFFSET_NED",
    "MAV_LANDED_STATE_IN_AIR",
    "MAV_LANDED_STATE_ON_GROUND",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_GUIDED_ENABLED",
    "MAV_MODE_FLAG_MANUAL_INPUT_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_MODE_FLAG_STABILIZE_ENABLED",
    "MAV_PROTOCOL_CAPABILITY_COMMAND_INT",
    "MAV_PROTOCOL_CAPABILITY_MAVLINK2",
    "MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT",
    "MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT",
    "MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_RESULT_UNSUPPORTED",
    "MAV_STATE_ACTIVE",
    "MAV_STATE_STANDBY",
    "MAV_TYPE_GCS",
    "MAV_TYPE_ONBOARD_CONTROLLER",
    "MAV_TYPE_QUADROTOR",
    "MSG_ID_ATTITUDE",
    "MSG_ID_AUTOPILOT_VERSION",
    "MSG_ID_COMMAND_ACK",
    "MSG_ID_COMMAND_INT",
    "MSG_ID_COMMAND_LONG",
    "MSG_ID_EXTENDED_SYS_STATE",
    "MSG_ID_GLOBAL_POSITION_INT",
    "MSG_ID_HEARTBEAT",
    "MSG_ID_HOME_POSITION",
    "MSG_ID_LOCAL_POSITION_NED",
    "MSG_ID_POSITION_TARGET_LOCAL_NED",
    "MSG_ID_RADIO_STATUS",
    "MSG_ID_REQUEST_DATA_STREAM",
    "MSG_ID_SET_MODE",
    "MSG_ID_SET_POSITION_TARGET_LOCAL_NED",
    "MSG_ID_SYS_STATUS",
    "SIGNING_EPOCH_UNIX_S",
    "SYS_STATUS_PREARM_CHECK",
    "TYPE_MASK_POSITION_ONLY",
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
