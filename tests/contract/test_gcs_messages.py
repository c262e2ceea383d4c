"""Round trips of the vehicle-side ground-station messages: built by simhost (no pymavlink
there), decoded by the dialect's parser as a ground station decodes them."""

from __future__ import annotations

import math
from typing import Any

import pytest

from protocol import mavlink as mav
from simhost.vehicle import SimVehicle, telemetry
from simhost.vehicle.gcs_services import ftp_nak, global_to_local_ned
from simhost.vehicle.params import ARDUCOPTER_PARAMS, PX4_PARAMS, ParamStore, param_value_packet

pytestmark = pytest.mark.contract


def _decode(packet: bytes) -> Any:
    (m,) = mav.FrameParser().feed(packet)
    assert not isinstance(m, mav.BadPacket), m
    return m


def test_param_value_round_trip_and_store_rules() -> None:
    v = SimVehicle(2, (10.0, 20.0), max_speed_mps=7.5)
    enc = mav.MavEncoder(v.sysid, 1)
    assert v.params.get("WPNAV_SPEED") == 750.0 and v.params.get("SYSID_THISMAV") == 3.0
    entry = v.params.entry("RTL_ALT")
    assert entry is not None
    m = _decode(param_value_packet(enc, v.params, entry))
    assert (m.param_id, m.param_value, m.param_type) == ("RTL_ALT", 1500.0, 6)
    assert (m.param_index, m.param_count) == (entry[0], len(ARDUCOPTER_PARAMS))
    assert v.params.set("RTL_ALT", 1234.6) is not None and v.params.get("RTL_ALT") == 1235.0
    assert v.params.set("NO_SUCH_PARAM", 1.0) is None
    assert v.params.set("WPNAV_SPEED", math.nan) is not None
    assert v.params.get("WPNAV_SPEED") == 750.0
    names = [d.name for d in ARDUCOPTER_PARAMS]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    assert all(len(d.name) <= 16 for d in PX4_PARAMS)
    px4 = ParamStore(PX4_PARAMS)
    assert px4.get("MPC_XY_VEL_MAX") == 10.0


def test_telemetry_round_trips() -> None:
    v = SimVehicle(0, (0.0, 100.0))
    enc = mav.MavEncoder(1, 1)
    gps = _decode(telemetry.gps_raw_int(enc, v))
    lat, lon, _ = v.global_position()
    assert (gps.fix_type, gps.satellites_visible, gps.eph) == (3, 10, 121)
    assert (gps.lat, gps.lon, gps.alt) == (round(lat * 1e7), round(lon * 1e7), 584_000)
    hud = _decode(telemetry.vfr_hud(enc, v))
    assert hud.alt == pytest.approx(584.0) and hud.groundspeed == 0.0
    bat = _decode(telemetry.battery_status(enc))
    assert bat.voltages[0] == 12600 and bat.battery_remaining == 90
    st = _decode(telemetry.statustext(enc, 4, "x" * 80))
    assert st.severity == 4 and st.text == "x" * 50
    ts = _decode(telemetry.timesync_answer(enc, 77))
    assert ts.ts1 == 77 and ts.tc1 > 0
    for mid in (mav.MSG_ID_GPS_RAW_INT, mav.MSG_ID_VFR_HUD, mav.MSG_ID_BATTERY_STATUS,
                mav.MSG_ID_SYSTEM_TIME):  # fmt: skip
        packet = telemetry.stream(enc, mid, v)
        assert packet is not None and _decode(packet).get_msgId() == mid


def test_ftp_nak_answers_the_request() -> None:
    gcs = mav.MavEncoder(255, 190)
    payload = [0] * 251
    payload[0:2] = [5, 0]  # seq 5
    payload[2], payload[3] = 9, 4  # session 9, OpenFileRO
    req = _decode(gcs.encode(gcs.mav.file_transfer_protocol_encode(0, 1, 1, payload)))
    nak = _decode(ftp_nak(mav.MavEncoder(1, 1), req))
    p = bytes(nak.payload)
    assert int.from_bytes(p[0:2], "little") == 6 and p[2] == 9 and p[3] == 129 and p[5] == 4
    assert (nak.target_system, nak.target_component) == (255, 190)


def test_global_to_local_inverts_global_position() -> None:
    v = SimVehicle(3, (40.0, -30.0))
    v.place((12.0, -7.0, -15.0))
    lat, lon, rel = v.global_position()
    local = global_to_local_ned(v, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, lat, lon, rel)
    assert local == pytest.approx((12.0, -7.0, -15.0), abs=1e-6)
    amsl = global_to_local_ned(v, mav.MAV_FRAME_GLOBAL_INT, lat, lon, 584.0 + rel)
    assert amsl == pytest.approx((12.0, -7.0, -15.0), abs=1e-6)
    assert global_to_local_ned(v, mav.MAV_FRAME_LOCAL_NED, lat, lon, rel) is None
