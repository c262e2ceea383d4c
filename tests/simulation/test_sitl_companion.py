"""The companion on the real ArduCopter SITL: a serial link (a socat pty pair on SERIAL1), the
same over TCP (SERIAL2), the pty pulled away mid-run, ``emcon-companion check``, SIGTERM and a
restart. One SITL instance (speedup 3) for the whole module; skipped, saying why, without the
binary or socat (``tests/support/ardusitl.py``)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.ardusitl import skip_reason
from tests.support.ports import free_port
from tests.support.sitl_rounds import ROOT, RUN, UAV, SitlRig, distance

_why = skip_reason(socat=True)
pytestmark = [
    pytest.mark.simulation,
    pytest.mark.skipif(_why is not None, reason=_why or ""),
]


def run_check(rig: SitlRig, mavlink: str, *extra: str, timeout_s: float = 2.0):
    args = [
        sys.executable,
        "-m",
        "companion.cli",
        "check",
        "--uav",
        str(UAV),
        "--run",
        RUN,
        "--mavlink",
        mavlink,
        "--item-timeout-s",
        f"{timeout_s:g}",
        *extra,
    ]
    if not any(a.startswith("--zenoh") for a in extra):
        args += ["--zenoh-connect", rig.zenoh_endpoint]
    return subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=60)


def row(out: str, item: str) -> str:
    for line in out.splitlines():
        if line.split(" ", 1)[0] == item:
            return line
    raise AssertionError(f"no row {item!r} in\n{out}")


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlRig]:
    r = SitlRig(tmp_path_factory.mktemp("sitl"), speedup=3.0)
    try:
        # before the EKF has a position (14 s at speedup 3): the preflight must say so
        time.sleep(1.0)
        r.early_check = run_check(r, r.serial_url)  # type: ignore[attr-defined]
        yield r
    finally:
        r.close()


@pytest.fixture(autouse=True)
def _companions_stopped(rig: SitlRig) -> Iterator[None]:
    """A test that fails half-way leaves no companion streaming its target into the next."""
    yield
    rig.stop_companions()


@pytest.fixture(scope="module")
def airborne(rig: SitlRig) -> SitlRig:
    rig.take_off()
    return rig


@pytest.mark.timeout(60)
def test_check_before_the_ekf_has_a_position_names_it(rig: SitlRig) -> None:
    res = rig.early_check  # type: ignore[attr-defined]
    assert res.returncode == 1, res.stdout + res.stderr
    assert "ArduPilot" in row(res.stdout, "heartbeat") and " ok " in row(res.stdout, "heartbeat")
    assert "FAIL" in row(res.stdout, "ekf")
    assert "no absolute horizontal position" in row(res.stdout, "ekf")
    assert "failed: " in res.stdout and "ekf" in res.stdout.splitlines()[-1]


@pytest.mark.timeout(90)
def test_check_all_good_over_serial_and_tcp(rig: SitlRig) -> None:
    rig.gcs.ask_streams()
    rig.gcs.wait_ekf()
    for url in (rig.serial_url, rig.tcp_url):
        res = run_check(rig, url)
        assert res.returncode == 0, res.stdout + res.stderr
        hb = row(res.stdout, "heartbeat")
        assert "ArduPilot" in hb and "quadrotor" in hb and f"sysid {UAV + 1}" in hb
        assert "firmware 4." in hb  # AUTOPILOT_VERSION answered
        assert "READY: every item good" in res.stdout
        if url.startswith("serial:"):
            assert "921600 baud" in row(res.stdout, "link")


@pytest.mark.timeout(60)
def test_check_names_each_failing_item(rig: SitlRig, tmp_path: Path) -> None:
    bad_key = tmp_path / "signing.key"
    bad_key.write_bytes(b"")
    no_router = f"tcp/127.0.0.1:{free_port()}"
    missing = tmp_path / "ttyNOPE"
    res = run_check(
        rig,
        f"serial:{missing}:921600",
        "--signing-key",
        str(bad_key),
        "--zenoh-connect",
        no_router,
    )
    assert res.returncode == 1, res.stdout + res.stderr
    assert "FAIL" in row(res.stdout, "link") and str(missing) in row(res.stdout, "link")
    assert "no such device" in row(res.stdout, "link")
    assert "FAIL" in row(res.stdout, "signing") and str(bad_key) in row(res.stdout, "signing")
    assert "FAIL" in row(res.stdout, "zenoh") and no_router in row(res.stdout, "zenoh")
    assert "skip" in row(res.stdout, "heartbeat")
    last = res.stdout.splitlines()[-1]
    assert last.startswith("NOT READY: failed: signing, link, zenoh"), last
    wrong_port = f"tcp:127.0.0.1:{free_port()}"
    res = run_check(rig, wrong_port)
    assert res.returncode == 1
    assert "FAIL" in row(res.stdout, "link") and wrong_port.split(":")[-1] in row(
        res.stdout, "link"
    )
    assert "refused" in row(res.stdout, "link")


@pytest.mark.timeout(120)
def test_serial_flight_equals_tcp_flight(airborne: SitlRig) -> None:
    rig = airborne
    flights = {}
    for name, url in (("tcp", rig.tcp_url), ("serial", rig.serial_url)):
        rig.fly_to_start()
        c = rig.start_companion(url)
        rig.wait_ready()
        # where the companion thinks the vehicle is: where it is (no stale bytes from the pty,
        # which buffered telemetry while nobody had it open)
        east, north = c.events("vehicle_ready")[0]["current_local_xy"]
        assert distance((north, east), rig.gcs.position_ned()) < 0.1, (name, east, north)
        flights[name] = rig.fly_rounds(3)
        assert c.stop() == 0
    tcp, ser = flights["tcp"], flights["serial"]
    for f in (tcp, ser):
        assert [r.state for r in f.rounds] == ["done"] * 3
        assert f.final_error_m < 0.08, f.summary()
        assert max(r.report_s for r in f.rounds) < 2.0, f.summary()
        assert sum(r.resent for r in f.rounds) == 0
    # the same rounds from the same start: the same targets within the vehicle's settling
    # tolerance (0.1 m) and the same final error within centimetres
    for a, b in zip(tcp.rounds, ser.rounds, strict=True):
        assert distance(a.target_ned, b.target_ned) < 0.15, (tcp.summary(), ser.summary())
    assert abs(tcp.final_error_m - ser.final_error_m) < 0.05


@pytest.mark.timeout(120)
def test_pty_pulled_for_3_s_mid_run(airborne: SitlRig) -> None:
    rig = airborne
    c = rig.start_companion(rig.serial_url)
    rig.wait_ready()
    before = rig.fly_rounds(2)
    hold = before.rounds[-1].target_ned
    assert hold is not None
    drift: list[float] = []
    outage = {}

    def pull() -> None:
        rig.pty.pull()
        outage["pulled"] = time.monotonic()
        while time.monotonic() - outage["pulled"] < 3.0:
            n, e, _ = rig.gcs.position_ned()
            drift.append(distance((n, e), hold))
            time.sleep(0.1)
        rig.pty.plug()
        outage["plugged"] = time.monotonic()

    t = threading.Thread(target=pull)
    t.start()
    time.sleep(0.5)  # the next round comes during the outage
    after = rig.fly_rounds(3, round_timeout_s=30.0)
    t.join()
    assert c.proc.poll() is None, "the companion died"
    assert [r.state for r in after.rounds] == ["done"] * 3
    assert after.rounds[0].resent >= 1  # announced while the link was down: skipped, re-sent
    assert max(drift) < 0.3, drift  # GUIDED, no new target: the vehicle held its position
    restored = c.events("mavlink_link_restored")
    assert len(restored) == 1 and 2.5 < restored[0]["outage_s"] < 6.0, restored
    assert len(c.events("mavlink_link_lost")) == 1
    ready = [e for e in c.events("vehicle_ready") if "resumed_target_ned" in e]
    assert ready, "the held target was not taken up again"
    st = rig.last_status()
    assert st is not None
    assert st.counters["mavlink_link_lost"] == 1 and st.counters["mavlink_link_restored"] == 1
    assert st.counters["rounds_not_ready"] >= 1
    assert st.counters.get("mavlink_reconnects", 0) == 1
    assert after.final_error_m < 0.08
    assert c.stop(signal.SIGINT) == 0  # SIGINT stops it as cleanly as SIGTERM
    assert c.events("stopped")


@pytest.mark.timeout(120)
def test_sigterm_holds_and_a_restart_takes_up_the_mission(airborne: SitlRig) -> None:
    rig = airborne
    rig.fly_to_start()
    c = rig.start_companion(rig.serial_url)
    rig.wait_ready()
    first = rig.fly_rounds(1)
    target = first.rounds[0].target_ned
    assert target is not None
    t0 = time.monotonic()
    assert c.stop() == 0  # SIGTERM
    assert time.monotonic() - t0 < 3.0
    assert c.events("stopped")
    # ArduCopter in GUIDED without new targets holds its position
    drift = []
    while time.monotonic() - t0 < 4.0:
        st = rig.gcs.link.state
        assert st is not None and st.mode == "GUIDED" and st.armed
        n, e, _ = rig.gcs.position_ned()
        drift.append(distance((n, e), target))
        time.sleep(0.1)
    assert max(drift) < 0.3, drift
    c2 = rig.start_companion(rig.serial_url)
    rig.wait_ready()
    ready = c2.events("vehicle_ready")
    assert ready and ready[0]["moved_m"] is None  # a new process: where the vehicle is
    cur = ready[0]["current_local_xy"]  # (east, north)
    assert distance((cur[1], cur[0]), target) < 0.3
    rest = rig.fly_rounds(2)
    assert [r.state for r in rest.rounds] == ["done"] * 2
    assert distance(rest.rounds[0].target_ned, target) < 0.3  # no jump back to the start
    assert rest.final_error_m < 0.08
    assert c2.stop() == 0
