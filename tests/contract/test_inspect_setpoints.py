"""emcon-inspect's setpoint table: who sent a setpoint (a companion FYkk or a GCS sysid:compid)
and what it asks for (a velocity-only setpoint is a velocity, not a position)."""

from __future__ import annotations

import pytest

from protocol import mavlink as mav
from protocol.inspect_cli import Record, sender_label, setpoint_uses, targets_table

pytestmark = pytest.mark.contract

_VELOCITY_ONLY = 0x0DC7  # position and acceleration ignored, velocity used, yaw ignored


def _records(*packets: bytes) -> list[Record]:
    parser = mav.FrameParser()
    out = []
    for p in packets:
        for m in parser.feed(p):
            assert not isinstance(m, mav.BadPacket)
            out.append(Record(0.0, m))
    return out


def test_a_gcs_setpoint_is_filed_under_the_gcs_and_a_velocity_as_a_velocity() -> None:
    gcs = mav.MavEncoder(255, 190)
    tool = mav.MavEncoder(254, 190)
    comp = mav.MavEncoder(4, 191)
    raw_vel = gcs.mav.set_position_target_local_ned_encode(
        0, 4, 1, 1, _VELOCITY_ONLY, 0, 0, 0, 1.5, -2.0, 0.0, 0, 0, 0, 0, 0
    )
    recs = _records(
        comp.set_position_target_local_ned(4, 1, (1.0, 2.0, -10.0)),
        gcs.encode(raw_vel),
        tool.set_position_target_local_ned(4, 1, (3.0, 4.0, -10.0)),
    )
    assert setpoint_uses(recs[0].msg) == (True, False)
    assert setpoint_uses(recs[1].msg) == (False, True)
    table = targets_table(recs, None)
    lines = table.splitlines()
    assert not [ln for ln in lines if "FY254" in ln or "FY253" in ln]
    gcs_line = next(ln for ln in lines if ln.startswith("GCS 255:190 -> FY03"))
    assert "vel (1.500, -2.000, 0.000) m/s" in gcs_line
    assert "(0.000000" not in gcs_line  # not printed as a position at the origin
    assert next(ln for ln in lines if ln.startswith("GCS 254:190 -> FY03"))
    comp_line = next(ln for ln in lines if ln.startswith("FY03 "))
    assert "(1.000000, 2.000000, -10.000)" in comp_line


def test_sender_labels() -> None:
    assert sender_label(4, 191) == "FY03"
    assert sender_label(4, 1) == "FY03"
    assert sender_label(255, 190) == "GCS 255:190"
    assert sender_label(254, 190) == "GCS 254:190"
    assert sender_label(4, 190) == "GCS 4:190"
