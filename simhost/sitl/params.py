"""Simulator parameters on a running SITL vehicle (PARAM_SET, confirmed by PARAM_VALUE): what the
SITL faults (wind, GPS glitch, GPS loss) act through, and what they check first."""

from __future__ import annotations

import threading
import time
from typing import Any

from protocol.ids import sysid_of

MSG_PARAM_VALUE = 22


class ParamError(RuntimeError):
    """A parameter not confirmed by the vehicle."""


def _name(msg: Any) -> str:
    n = msg.param_id
    return (n if isinstance(n, str) else n.decode()).rstrip("\x00")


def set_params(
    link: Any, k: int, values: dict[str, float], timeout_s: float = 5.0, param_type: int = 9
) -> dict:
    """PARAM_SET each ``name: value`` on drone ``k``'s link until its PARAM_VALUE echoes the
    value; ``{name: confirmed value}`` (ParamError naming the first unconfirmed).
    ``param_type`` 9 is REAL32 (ArduPilot takes every value so); PX4 checks the type, and its
    INT32 parameters travel bytewise in the float field (0 is 0.0 either way)."""
    got: dict[str, float] = {}
    cond = threading.Condition()

    def on(msg: Any) -> None:
        if msg.get_msgId() == MSG_PARAM_VALUE and msg.get_srcSystem() == sysid_of(k):
            with cond:
                got[_name(msg)] = float(msg.param_value)
                cond.notify_all()

    link.add_listener(on)
    deadline = time.monotonic() + timeout_s
    for name, value in values.items():
        while True:
            pkt = link.encoder.pack(
                "param_set",
                sysid_of(k),
                1,
                name.encode(),
                float(value),
                param_type,  # 9 MAV_PARAM_TYPE_REAL32, 6 INT32
            )
            link.send_bytes(pkt)
            with cond:
                cond.wait_for(lambda n=name, v=value: n in got and abs(got[n] - v) < 1e-6, 0.5)
                if name in got and abs(got[name] - value) < 1e-6:
                    break
            if time.monotonic() > deadline:
                raise ParamError(
                    f"FY{k:02d}: {name} = {value} not confirmed (last {got.get(name)})"
                )
    return {n: got[n] for n in values}
