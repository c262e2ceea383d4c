"""Round trips of every MAVLink message the project sends, signing, framing and the tlog format."""

from __future__ import annotations

import hashlib
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from protocol import mavlink as mav
from simhost.vehicle.messages import VehicleMessages

pytestmark = pytest.mark.contract

KEY = hashlib.sha256(b"emcon test key").digest()
OTHER_KEY = hashlib.sha256(b"not the key").digest()


def _decode_one(packet: bytes, verifier: mav.SignatureVerifier | None = None) -> object:
    items = mav.FrameParser(verifier).feed(packet)
    assert len(items) == 1, items
    return items[0]


def _vehicle_packets(encoder: mav.MavEncoder) -> dict[str, tuple[bytes, dict[str, object]]]:
    enc = VehicleMessages(encoder)
    return {
        "HEARTBEAT": (
            enc.heartbeat(2, 3, 217, 4, 4),
            {"type": 2, "autopilot": 3, "base_mode": 217, "custom_mode": 4, "system_status": 4},
        ),
        "SYS_STATUS": (enc.sys_status(prearm_ok=True), {}),
        "LOCAL_POSITION_NED": (
            enc.local_position_ned(1234, (1.5, -2.25, -10.0), (0.5, 0.0, -0.25)),
            {"time_boot_ms": 1234, "x": 1.5, "y": -2.25, "z": -10.0, "vx": 0.5, "vz": -0.25},
        ),
        "GLOBAL_POSITION_INT": (
            enc.global_position_int(99, -35.3632621, 149.1652374, 594.0, 10.0, (1.0, -2.0, 0.0)),
            {"lat": -353632621, "lon": 1491652374, "alt": 594000, "relative_alt": 10000},
        ),
        "HOME_POSITION": (
            enc.home_position(-35.0, 149.0, 584.0, (0.0, 0.0, 0.0)),
            {"latitude": -350000000, "longitude": 1490000000, "altitude": 584000},
        ),
        "ATTITUDE": (enc.attitude(5, 0.5), {"yaw": 0.5}),
        "COMMAND_ACK": (
            enc.command_ack(176, 0, 255, 190),
            {"command": 176, "result": 0, "target_system": 255, "target_component": 190},
        ),
        "POSITION_TARGET_LOCAL_NED": (
            enc.position_target_local_ned(7, 1, 0x0DF8, (3.0, 4.0, -10.0)),
            {"coordinate_frame": 1, "type_mask": 0x0DF8, "x": 3.0, "y": 4.0, "z": -10.0},
        ),
        "AUTOPILOT_VERSION": (enc.autopilot_version(uid=3), {"uid": 3}),
        "EXTENDED_SYS_STATE": (enc.extended_sys_state(2), {"landed_state": 2}),
    }


def _client_packets(enc: mav.MavEncoder) -> dict[str, tuple[bytes, dict[str, object]]]:
    return {
        "SET_POSITION_TARGET_LOCAL_NED": (
            enc.set_position_target_local_ned(4, 1, (12.5, -7.25, -10.0)),
            {
                "target_system": 4,
                "target_component": 1,
                "coordinate_frame": 1,
                "type_mask": mav.TYPE_MASK_POSITION_ONLY,
                "x": 12.5,
                "y": -7.25,
                "z": -10.0,
            },
        ),
        "COMMAND_LONG": (
            enc.command_long(4, 1, 176, (1.0, 4.0)),
            {"command": 176, "param1": 1.0, "param2": 4.0, "param7": 0.0, "target_system": 4},
        ),
        "SET_MODE": (enc.set_mode(4, 4), {"target_system": 4, "base_mode": 1, "custom_mode": 4}),
        "REQUEST_DATA_STREAM": (
            enc.request_data_stream(4, 1, 6, 10, True),
            {"req_stream_id": 6, "req_message_rate": 10, "start_stop": 1},
        ),
        "HEARTBEAT": (enc.heartbeat(18, 8, 0, 0, 4), {"type": 18, "autopilot": 8}),
    }


@pytest.mark.parametrize("signed", [False, True])
def test_every_sent_message_round_trips(signed: bool) -> None:
    key = KEY if signed else None
    verifier = mav.SignatureVerifier(KEY) if signed else None
    vehicle = mav.MavEncoder(4, 1, signing_key=key)
    client = mav.MavEncoder(4, 191, signing_key=key)
    for enc, packets in ((vehicle, _vehicle_packets(vehicle)), (client, _client_packets(client))):
        for name, (packet, fields) in packets.items():
            assert packet[0] == 0xFD, f"{name} is not MAVLink 2"
            assert bool(packet[2] & 1) == signed
            msg = _decode_one(packet, verifier)
            assert not isinstance(msg, mav.BadPacket), (name, msg)
            assert msg.get_type() == name
            assert msg.get_srcSystem() == 4
            assert msg.get_srcComponent() == enc.source_component
            for field, value in fields.items():
                assert getattr(msg, field) == value, (name, field)


def test_sys_status_carries_the_prearm_bit() -> None:
    msg = _decode_one(VehicleMessages(mav.MavEncoder(1, 1)).sys_status(prearm_ok=True))
    assert msg.onboard_control_sensors_health & mav.SYS_STATUS_PREARM_CHECK
    msg = _decode_one(VehicleMessages(mav.MavEncoder(1, 1)).sys_status(prearm_ok=False))
    assert not msg.onboard_control_sensors_health & mav.SYS_STATUS_PREARM_CHECK
    assert msg.onboard_control_sensors_present & mav.SYS_STATUS_PREARM_CHECK


def test_sequence_numbers_advance() -> None:
    enc = mav.MavEncoder(1, 1)
    seqs = [_decode_one(enc.heartbeat(2, 3, 81, 0, 3)).get_seq() for _ in range(300)]
    assert seqs[:3] == [0, 1, 2]
    assert seqs[256] == 0


def test_wrong_key_unsigned_and_replay_are_rejected() -> None:
    verifier = mav.SignatureVerifier(KEY)
    good = mav.MavEncoder(2, 191, signing_key=KEY)
    forged = mav.MavEncoder(2, 191, signing_key=OTHER_KEY)
    plain = mav.MavEncoder(2, 191)
    parser = mav.FrameParser(verifier)
    first = good.set_position_target_local_ned(2, 1, (1.0, 2.0, -10.0))
    second = good.set_position_target_local_ned(2, 1, (3.0, 4.0, -10.0))
    ok = parser.feed(first + second)
    assert [m.get_type() for m in ok] == ["SET_POSITION_TARGET_LOCAL_NED"] * 2
    reasons = [
        item.reason
        for item in parser.feed(
            forged.set_position_target_local_ned(2, 1, (9.0, 9.0, -10.0))
            + plain.set_position_target_local_ned(2, 1, (9.0, 9.0, -10.0))
            + first  # replay of an older packet
            + second  # replay of the newest packet
        )
    ]
    assert reasons == ["bad_signature", "unsigned", "replay", "replay"]


def test_replay_is_caught_across_connections_sharing_a_verifier() -> None:
    verifier = mav.SignatureVerifier(KEY)
    packet = mav.MavEncoder(2, 191, signing_key=KEY).heartbeat(18, 8, 0, 0, 4)
    assert not isinstance(_decode_one(packet, verifier), mav.BadPacket)
    other_connection = mav.FrameParser(verifier)
    (item,) = other_connection.feed(packet)
    assert isinstance(item, mav.BadPacket) and item.reason == "replay"


def test_forged_future_timestamp_does_not_lock_out_the_real_sender() -> None:
    verifier = mav.SignatureVerifier(KEY)
    forger = mav.MavEncoder(2, 191, signing_key=OTHER_KEY)
    forger.mav.signing.timestamp = mav.signing_timestamp_now() + 10**12
    (bad,) = mav.FrameParser(verifier).feed(forger.heartbeat(18, 8, 0, 0, 4))
    assert isinstance(bad, mav.BadPacket) and bad.reason == "bad_signature"
    real = mav.MavEncoder(2, 191, signing_key=KEY)
    (msg,) = mav.FrameParser(verifier).feed(real.heartbeat(18, 8, 0, 0, 4))
    assert not isinstance(msg, mav.BadPacket)


def test_radio_status_is_the_only_unsigned_message_accepted() -> None:
    verifier = mav.SignatureVerifier(KEY)
    plain = mav.MavEncoder(51, 68)
    radio = plain.encode(plain.mav.radio_status_encode(200, 190, 100, 10, 10, 0, 0))
    (msg,) = mav.FrameParser(verifier).feed(radio)
    assert not isinstance(msg, mav.BadPacket) and msg.get_type() == "RADIO_STATUS"
    (hb,) = mav.FrameParser(verifier).feed(plain.heartbeat(2, 3, 217, 4, 4))
    assert isinstance(hb, mav.BadPacket) and hb.reason == "unsigned"


def test_parser_survives_garbage_and_split_frames() -> None:
    enc = VehicleMessages(mav.MavEncoder(3, 1))
    packets = [enc.local_position_ned(i, (float(i), 0.0, -1.0), (0, 0, 0)) for i in range(20)]
    corrupt = bytearray(packets[5])
    corrupt[12] ^= 0xFF  # payload byte: CRC mismatch
    rng = np.random.default_rng(7)
    garbage = bytes(rng.integers(0, 256, 300, dtype=np.uint8))
    stream = b"".join(packets[:5]) + bytes(corrupt) + garbage + b"".join(packets[6:])
    parser = mav.FrameParser()
    items: list[object] = []
    for i in range(0, len(stream), 7):  # feed in awkward chunks
        items += parser.feed(stream[i : i + 7])
    items += parser.feed(b"")
    good = [m for m in items if not isinstance(m, mav.BadPacket)]
    xs = [m.x for m in good if m.get_type() == "LOCAL_POSITION_NED"]
    assert xs[:5] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert set(range(6, 20)) <= {int(x) for x in xs}
    assert 5.0 not in xs
    assert any(isinstance(m, mav.BadPacket) for m in items)


def test_validate_target_rounds_to_float32_and_refuses_bad_values() -> None:
    n, e, d = mav.MavlinkLink.validate_target(100.123456789, -0.1, -10.0)
    assert n == float(np.float32(100.123456789)) and e == float(np.float32(-0.1))
    assert d == -10.0
    for bad, name in (
        ((math.nan, 0.0, -10.0), "north_m"),
        ((0.0, math.inf, -10.0), "east_m"),
        ((0.0, 0.0, -1e39), "down_m"),
        ((0.0, 3.5e38, -10.0), "east_m"),
        ((0.0, "x", -10.0), "east_m"),
    ):
        with pytest.raises(mav.InvalidTarget, match=name):
            mav.MavlinkLink.validate_target(*bad)  # type: ignore[arg-type]


def test_mode_names_decode_ardupilot_and_px4() -> None:
    assert mav.decode_mode_name(3, 217, 4) == "GUIDED"
    assert mav.decode_mode_name(3, 81, 0) == "STABILIZE"
    assert mav.decode_mode_name(12, 157, 6 << 16) == "OFFBOARD"
    assert mav.decode_mode_name(3, 81, 99) == "MODE_99"


def test_load_signing_key_raw_and_passphrase(tmp_path: Path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert mav.load_signing_key(raw) == KEY
    phrase = tmp_path / "phrase.key"
    phrase.write_text("correct horse battery staple\n")
    assert mav.load_signing_key(phrase) == hashlib.sha256(b"correct horse battery staple").digest()
    empty = tmp_path / "empty.key"
    empty.write_text("  \n")
    with pytest.raises(mav.SigningKeyError, match="empty"):
        mav.load_signing_key(empty)


def test_link_urls() -> None:
    assert mav.LinkUrl.parse("tcp:127.0.0.1:5760") == mav.LinkUrl("tcp", "127.0.0.1", 5760)
    assert mav.LinkUrl.parse("udp:0.0.0.0:14550").scheme == "udpin"
    assert mav.LinkUrl.parse("udpout:10.0.0.2:14550").scheme == "udpout"
    assert mav.LinkUrl.parse("tcp://localhost:5770").port == 5770
    for bad in ("tcp:5760", "tcp:host:notaport", "tcp:h:70000", "com3:1"):
        with pytest.raises(mav.LinkUrlError):
            mav.LinkUrl.parse(bad)


def test_serial_urls() -> None:
    u = mav.LinkUrl.parse("serial:/dev/ttyAMA0:921600")
    assert (u.scheme, u.device, u.baud, u.is_serial) == ("serial", "/dev/ttyAMA0", 921600, True)
    assert mav.LinkUrl.parse("serial:/dev/ttyUSB0").baud == 921600  # the default
    assert mav.LinkUrl.parse("serial:/dev/ttyS0:57600").baud == 57600
    by_path = "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0"
    assert mav.LinkUrl.parse(f"serial:{by_path}:115200").device == by_path
    assert mav.LinkUrl.parse(f"serial:{by_path}").device == by_path
    with pytest.raises(mav.LinkUrlError, match="baud rate 12345"):
        mav.LinkUrl.parse("serial:/dev/ttyAMA0:12345")
    with pytest.raises(mav.LinkUrlError, match="absolute path"):
        mav.LinkUrl.parse("serial:ttyAMA0:921600")
    with pytest.raises(mav.LinkUrlError, match="absolute path"):
        mav.LinkUrl.parse("serial::921600")


def test_tlog_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    enc = mav.MavEncoder(2, 191, signing_key=KEY)
    sent = [enc.set_position_target_local_ned(2, 1, (float(i), 0.5, -10.0)) for i in range(50)]
    with mav.TlogWriter(path) as tlog:
        for i, pkt in enumerate(sent):
            tlog.write(pkt, t_s=1_700_000_000.0 + i * 0.25)
    data = path.read_bytes()
    (ts,) = struct.unpack(">Q", data[:8])
    assert ts == 1_700_000_000 * 10**6
    recs = list(mav.read_tlog(path))
    assert [r.msg.x for r in recs] == [float(i) for i in range(50)]
    assert recs[1].t_s - recs[0].t_s == pytest.approx(0.25)
    assert recs[0].msg.get_msgbuf() == sent[0]


def test_not_a_tlog(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("this is not telemetry\n" * 10)
    with pytest.raises(mav.NotATlog, match="not a MAVLink"):
        list(mav.read_tlog(text))
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(mav.NotATlog, match="empty"):
        list(mav.read_tlog(empty))
