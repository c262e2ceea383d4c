"""``serial:DEVICE:BAUD`` links against the simulated vehicle through a socat pty (no SITL):
open, the device pulled away and back (reopened with back-off, counted, the vehicle's state
stale meanwhile, the target stream paused until restarted), a missing device named."""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import protocol.mavlink as mav
from protocol.mavlink.serial_link import SerialOpenError, SerialPort, check_device
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.ports import free_port

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(shutil.which("socat") is None, reason="socat is not installed"),
]


def wait_for(pred, timeout_s: float = 5.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


class PtyToTcp:
    """socat: a pty at ``path`` bridged to the vehicle's TCP port (a USB-serial adapter)."""

    def __init__(self, path: Path, port: int) -> None:
        self.path, self.port = path, port
        self.proc: subprocess.Popen[bytes] | None = None
        self.plug()

    def plug(self) -> None:
        self.proc = subprocess.Popen(
            ["socat", f"pty,raw,echo=0,link={self.path}", f"tcp:127.0.0.1:{self.port}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        assert wait_for(self.path.exists, 5.0)

    def pull(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(3)
            self.proc = None
        assert wait_for(lambda: not self.path.exists(), 2.0)


@pytest.fixture
def vehicle_pty(tmp_path: Path) -> Iterator[tuple[SimVehicle, PtyToTcp]]:
    v = SimVehicle(3, np.array([0.0, 0.0]), altitude_m=10.0)
    v.set_mode(4)
    v.arm()
    srv = VehicleServer(v, free_port())
    srv.start()
    bridge = PtyToTcp(tmp_path / "ttyFC", srv.port)
    try:
        yield v, bridge
    finally:
        bridge.pull()
        srv.close()


def test_serial_link_pulled_and_back(vehicle_pty: tuple[SimVehicle, PtyToTcp]) -> None:
    v, bridge = vehicle_pty
    link = mav.MavlinkLink(
        f"serial:{bridge.path}:921600", source_system=4, source_component=191, target_system=4
    )
    link.start()
    try:
        st = link.wait_vehicle(5.0)
        assert st.sysid == 4 and link.generation == 1
        assert wait_for(lambda: link.state is not None and link.state.position_ned is not None)
        target = link.send_position_target(2.0, 3.0, -10.0)
        link.start_target_stream(10.0)
        assert v.wait_for_target(target, 3.0)
        bridge.pull()  # the adapter unplugged
        assert wait_for(lambda: not link.connected, 2.0)
        st = link.state
        assert st is not None and not st.connected and st.position_ned is None  # stale
        time.sleep(1.5)
        c = link.counters
        assert c["link_lost"] == 1 and c["connect_failures"] >= 2
        assert str(bridge.path) in (link.last_error or "")
        received = v.counters["setpoints_received"]
        bridge.plug()
        assert wait_for(lambda: link.connected, 3.0)  # back-off: at most 1 s between tries
        assert link.generation == 2 and link.stream_paused
        assert link.wait_vehicle(3.0).connected
        time.sleep(0.5)
        assert v.counters["setpoints_received"] == received  # nothing stale sent
        link.start_target_stream(10.0)
        assert wait_for(lambda: v.counters["setpoints_received"] >= received + 3, 3.0)
        assert link.counters["reconnects"] == 1
    finally:
        link.close()


def test_a_second_opener_is_refused(vehicle_pty: tuple[SimVehicle, PtyToTcp]) -> None:
    _, bridge = vehicle_pty
    first = SerialPort.open(str(bridge.path), 921600)
    try:
        with pytest.raises(SerialOpenError) as info:
            SerialPort.open(str(bridge.path), 921600)  # a second companion on the same port
        assert str(bridge.path) in str(info.value)
    finally:
        first.close()
    SerialPort.open(str(bridge.path), 115200).close()  # free again


def test_a_missing_device_is_named(tmp_path: Path) -> None:
    gone = tmp_path / "ttyUSB9"
    assert check_device(str(gone)) == f"{gone}: no such device"
    assert "not a character device" in check_device(str(tmp_path))
    with pytest.raises(SerialOpenError) as info:
        SerialPort.open(str(gone), 921600)
    assert info.value.device == str(gone) and str(gone) in str(info.value)
    link = mav.MavlinkLink(f"serial:{gone}:57600", source_system=4)
    link.start()
    try:
        assert wait_for(lambda: link.counters.get("connect_failures", 0) >= 2, 3.0)
        assert f"{gone} at 57600 baud: no such device" in (link.last_error or "")
        assert not link.connected
    finally:
        link.close()
