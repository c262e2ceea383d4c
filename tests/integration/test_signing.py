"""MAVLink 2 signing end to end: signed links work; forged, unsigned and replayed targets from a
third process are rejected and counted, and the drone does not move."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from protocol import mavlink as mav
from simhost.vehicle import Fleet
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration

KEY = hashlib.sha256(b"emcon mission key").digest()
WRONG_KEY = hashlib.sha256(b"attacker guess").digest()

SENDER = """
import socket, sys, time
host, port, hexdata = sys.argv[1], int(sys.argv[2]), sys.argv[3]
with socket.create_connection((host, port), timeout=2.0) as s:
    for chunk in hexdata.split(","):
        s.sendall(bytes.fromhex(chunk))
        time.sleep(0.02)
    time.sleep(0.2)
"""


def third_process_send(port: int, packets: list[bytes]) -> None:
    """Send raw packets from a separate OS process over its own TCP connection."""
    hexdata = ",".join(p.hex() for p in packets)
    subprocess.run(
        [sys.executable, "-c", SENDER, "127.0.0.1", str(port), hexdata], check=True, timeout=20
    )


@pytest.fixture
def signed(tmp_path: Path) -> Iterator[tuple[Fleet, mav.MavlinkLink, mav.MavlinkLink, Path]]:
    tlog_path = tmp_path / "signed.tlog"
    tlog = mav.TlogWriter(tlog_path)
    fleet = Fleet([(0.0, 0.0), (100.0, 0.0)], base_port=free_base_port(2), signing_key=KEY,
                  tlog=tlog)  # fmt: skip
    fleet.start()
    gcs = mav.MavlinkLink(fleet.url(1), source_system=255, source_component=190,
                          signing_key=KEY, is_gcs=True)  # fmt: skip
    comp = mav.MavlinkLink(fleet.url(1), source_system=2, signing_key=KEY)
    gcs.start()
    comp.start()
    try:
        yield fleet, gcs, comp, tlog_path
    finally:
        comp.close()
        gcs.close()
        fleet.close()
        tlog.close()


def test_signed_link_flies_and_forgeries_do_not(
    signed: tuple[Fleet, mav.MavlinkLink, mav.MavlinkLink, Path],
) -> None:
    fleet, gcs, comp, tlog_path = signed
    v = fleet[1]
    gcs.wait_vehicle(3.0)
    assert gcs.set_mode("GUIDED") == 0
    assert gcs.arm() == 0
    assert gcs.takeoff(10.0) == 0
    comp.wait_vehicle(3.0)
    first = comp.send_position_target(1.0, 2.0, -10.0)
    assert v.wait_for_target(first, 2.0)
    held = comp.send_position_target(4.0, 5.0, -10.0)
    assert v.wait_for_target(held, 2.0)
    assert v.counters["setpoints_applied"] == 2

    # every packet the companion sent is signed and verifies with the key
    tlog_path_packets = []
    fleet.servers[1].tlog.flush()  # type: ignore[union-attr]
    for rec in mav.read_tlog(tlog_path):
        if rec.msg.get_srcComponent() == 191:
            tlog_path_packets.append(rec.msg.get_msgbuf())
    assert len(tlog_path_packets) >= 3
    verifier = mav.SignatureVerifier(KEY)
    for pkt in tlog_path_packets:
        assert pkt[2] & 1, "unsigned packet from the companion"
        (msg,) = mav.FrameParser(verifier).feed(pkt)
        assert not isinstance(msg, mav.BadPacket), msg
    old_signed = next(
        p for p in tlog_path_packets if mav.FrameParser().feed(p)[0].get_type().startswith("SET_")
    )

    forged_unsigned = mav.MavEncoder(2, 191).set_position_target_local_ned(
        2, 1, (90.0, 90.0, -10.0)
    )
    forged_wrong = mav.MavEncoder(2, 191, signing_key=WRONG_KEY).set_position_target_local_ned(
        2, 1, (80.0, 80.0, -10.0)
    )
    arm_unsigned = mav.MavEncoder(255, 190).command_long(2, 1, 400, (0.0, 21196.0))
    third_process_send(fleet.servers[1].port, [forged_unsigned, forged_wrong, old_signed,
                                               arm_unsigned])  # fmt: skip
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        c = v.counters
        if c["unsigned_rejected"] >= 2 and c["bad_signature"] >= 1 and c["replay_rejected"] >= 1:
            break
        time.sleep(0.02)
    c = v.counters
    assert c["unsigned_rejected"] >= 2  # the unsigned target and the unsigned force-disarm
    assert c["bad_signature"] == 1
    assert c["replay_rejected"] == 1
    assert c["setpoints_applied"] == 2
    assert v.target_ned == held
    assert v.position_local_xy.tolist() == [held[1], held[0]]
    assert v.armed
    # the real companion still commands the vehicle after the attack
    after = comp.send_position_target(6.0, 7.0, -10.0)
    assert v.wait_for_target(after, 2.0)


def test_unsigned_client_cannot_command_a_signed_vehicle(
    signed: tuple[Fleet, mav.MavlinkLink, mav.MavlinkLink, Path],
) -> None:
    fleet, _, _, _ = signed
    with mav.MavlinkLink(fleet.url(0), source_system=255, source_component=190,
                         is_gcs=True) as plain:  # fmt: skip
        plain.wait_vehicle(3.0)  # it can listen (vehicle packets are signed, not encrypted)
        with pytest.raises(TimeoutError):
            plain.arm(timeout_s=0.5)
    assert not fleet[0].armed
    assert fleet[0].counters["unsigned_rejected"] >= 1


def test_signed_client_ignores_an_unsigned_vehicle() -> None:
    fleet = Fleet([(0.0, 0.0)], base_port=free_base_port(1))
    fleet.start()
    try:
        with mav.MavlinkLink(fleet.url(0), source_system=1, signing_key=KEY) as link:
            with pytest.raises(TimeoutError):
                link.wait_vehicle(1.2)
            assert link.counters["rejected_unsigned"] >= 1
            assert link.state is None
    finally:
        fleet.close()
