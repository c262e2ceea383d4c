"""MAVLink routing between the clients of one vehicle, as ArduPilot's ``MAVLink_routing`` does.

Routes are learnt from every received message (its source system and component, per client).
A HEARTBEAT goes to every other client; a message for the vehicle itself (its sysid and compid)
stays; a broadcast (target 0 or none) is handled and forwarded to every other client that has a
route; a message for another system or component goes to the clients that have seen it. So a
ground station on the vehicle port sees the companion's HEARTBEAT, and a command a GCS sends to
the companion (sysid k + 1, compid 191) reaches it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

_NO_FORWARD_IDS = frozenset({109, 166})  # RADIO_STATUS, RADIO: never forwarded (ArduPilot)
_HEARTBEAT = 0


def targets_of(msg: Any) -> tuple[int, int]:
    """(target_system, target_component) of a message; -1 where the message has none."""
    ts = getattr(msg, "target_system", None)
    tc = getattr(msg, "target_component", None)
    return (-1 if ts is None else int(ts)), (-1 if tc is None else int(tc))


@dataclass(frozen=True)
class Decision:
    forward_to: tuple[int, ...]  # client ids to forward the raw packet to
    local: bool  # handle it on this vehicle


class Routes:
    """The routing table of one vehicle: (sysid, compid) -> the client it was seen on."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid = sysid
        self.compid = compid
        self._routes: dict[tuple[int, int], int] = {}

    def learn(self, cid: int, sysid: int, compid: int) -> None:
        if sysid != self.sysid or compid != self.compid:
            self._routes[(sysid, compid)] = cid

    def drop(self, cid: int) -> None:
        for key in [k for k, c in self._routes.items() if c == cid]:
            del self._routes[key]

    def identities(self, cid: int) -> list[tuple[int, int]]:
        """The (sysid, compid) pairs seen on client ``cid``."""
        return sorted(k for k, c in self._routes.items() if c == cid)

    def decide(self, cid: int, msg: Any, clients: list[int]) -> Decision:
        """Where a message received on ``cid`` goes (``clients``: every connected client)."""
        self.learn(cid, int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        mid = msg.get_msgId()
        if mid in _NO_FORWARD_IDS:
            return Decision((), True)
        if mid == _HEARTBEAT:
            return Decision(tuple(c for c in clients if c != cid), True)
        ts, tc = targets_of(msg)
        bcast_sys = ts in (0, -1)
        bcast_comp = tc in (0, -1)
        match_sys = bcast_sys or ts == self.sysid
        local = match_sys and (bcast_comp or tc == self.compid)
        if local and not bcast_sys and not bcast_comp:
            return Decision((), True)
        out: list[int] = []
        for (rs, rc), rcid in self._routes.items():
            if rcid == cid or rcid in out:
                continue
            if bcast_sys or (rs == ts and (bcast_comp or rc == tc or not match_sys)):
                out.append(rcid)
        if not out and match_sys:
            local = True
        return Decision(tuple(sorted(out)), local)


__all__ = ["Decision", "Routes", "targets_of"]
