"""The MAVLink mission protocol of a simulated vehicle: an honest empty mission.

The simulation flies no missions, fences or rally points, and says so: MISSION_REQUEST_LIST of
any type (mission 0, fence 1, rally 2) answers MISSION_COUNT 0; an upload of nothing
(MISSION_COUNT 0) and MISSION_CLEAR_ALL are accepted (MISSION_ACK ACCEPTED); an upload of items
is refused with MISSION_ACK UNSUPPORTED and a STATUSTEXT, so AUTO stays refused (no mission).
A MISSION_ITEM(_INT) with ``current`` = 2 is ArduPilot's "guided mode fly-to" (MAVProxy's
``guided LAT LON ALT``): in GUIDED it repositions the vehicle like DO_REPOSITION.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from protocol import mavlink as mav

_GUIDED_REQUEST = 2  # MISSION_ITEM.current: ArduPilot's guided-mode fly-to
_NAV_WAYPOINT = 16

Reply = Callable[[bytes], None]
Reposition = Callable[[int, float, float, float], int]  # frame, lat deg, lon deg, alt -> result


class MissionProtocol:
    """The mission-protocol answers of one vehicle (``encoder``: the vehicle's encoder)."""

    def __init__(self, encoder: Any, say: Callable[[int, str], None]) -> None:
        self.encoder = encoder
        self.say = say
        self.uploads_refused = 0

    def _ack(self, msg: Any, result: int, mission_type: int) -> bytes:
        return bytes(
            self.encoder.pack(
                "mission_ack",
                target_system=msg.get_srcSystem(),
                target_component=msg.get_srcComponent(),
                type=result,
                mission_type=mission_type,
            )
        )

    def handle(self, msg: Any, reply: Reply, reposition: Reposition) -> bool:
        """Answer one mission-protocol message; False for a message of another protocol."""
        mid = msg.get_msgId()
        mtype = int(getattr(msg, "mission_type", 0))
        if mid == mav.MSG_ID_MISSION_REQUEST_LIST:
            reply(
                bytes(
                    self.encoder.pack(
                        "mission_count",
                        target_system=msg.get_srcSystem(),
                        target_component=msg.get_srcComponent(),
                        count=0,
                        mission_type=mtype,
                    )
                )
            )
            return True
        if mid == mav.MSG_ID_MISSION_COUNT:
            if int(msg.count) == 0:
                reply(self._ack(msg, mav.MAV_MISSION_ACCEPTED, mtype))
            else:
                self.uploads_refused += 1
                self.say(
                    mav.MAV_SEVERITY_WARNING,
                    f"Upload of {int(msg.count)} items refused: no missions simulated",
                )
                reply(self._ack(msg, mav.MAV_MISSION_UNSUPPORTED, mtype))
            return True
        if mid == mav.MSG_ID_MISSION_CLEAR_ALL:
            reply(self._ack(msg, mav.MAV_MISSION_ACCEPTED, mtype))
            return True
        if mid in (mav.MSG_ID_MISSION_REQUEST_INT, mav.MSG_ID_MISSION_REQUEST):
            reply(self._ack(msg, mav.MAV_MISSION_DENIED, mtype))  # there is no item to send
            return True
        if mid in (mav.MSG_ID_MISSION_ITEM_INT, mav.MSG_ID_MISSION_ITEM):
            if int(msg.current) == _GUIDED_REQUEST and int(msg.command) == _NAV_WAYPOINT:
                scale = 1e-7 if mid == mav.MSG_ID_MISSION_ITEM_INT else 1.0
                result = reposition(
                    int(msg.frame), float(msg.x) * scale, float(msg.y) * scale, float(msg.z)
                )
                ok = result == mav.MAV_RESULT_ACCEPTED
                reply(self._ack(msg, mav.MAV_MISSION_ACCEPTED if ok else 1, mtype))
            else:
                reply(self._ack(msg, mav.MAV_MISSION_UNSUPPORTED, mtype))
            return True
        return False


__all__ = ["MissionProtocol"]
