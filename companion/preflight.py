"""``emcon-companion check``: the preflight an operator runs on the drone.

Takes the daemon's options (and ``--config FILE.toml``), plus ``--item-timeout-s`` (the time
limit of each item, 5 s). Checks, in order, and prints one row per item:

========== ==============================================================================
item       good when
========== ==============================================================================
formation  the formation spec parses and holds this drone's number
signing    the ``--signing-key`` file loads (or no key is configured)
link       the flight-controller link opens (serial device, TCP connect, UDP socket)
heartbeat  the vehicle's HEARTBEAT arrives from sysid K + 1 (autopilot, vehicle type; the
           firmware version from AUTOPILOT_VERSION where the vehicle answers)
streams    LOCAL_POSITION_NED (10 Hz), EXTENDED_SYS_STATE (1 Hz) and HEARTBEAT (1 Hz) arrive
           at 70 % of the rate asked or more
ekf        ArduPilot EKF_STATUS_REPORT / PX4 ESTIMATOR_STATUS: absolute horizontal position
offboard   the offboard mode (GUIDED / OFFBOARD) of a known autopilot on a multirotor
zenoh      a Zenoh session to the endpoint opens (with a secure config: the router accepted
           the credentials)
========== ==============================================================================

Exit 0 when every item is good, 1 otherwise (the failing items named on the last line), 2 for
bad options or a bad config file. An item that cannot run because another failed (no link: no
heartbeat) is ``skip`` and counts as not good. Nothing is sent to the vehicle but this
companion's heartbeat, stream requests (SET_MESSAGE_INTERVAL) and the AUTOPILOT_VERSION request:
it never arms, changes mode or sends a target.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from companion.autopilot import AUTO, autopilot_for_heartbeat, get_autopilot
from companion.config_file import name_key, parse_with_config
from companion.options import build_parser
from protocol import zenoh_session
from protocol.formation_cli import formation_from_args
from protocol.mavlink import LinkUrl, LinkUrlError, MavlinkLink, load_signing_key
from protocol.mavlink.constants import (
    EKF_CONST_POS_MODE,
    EKF_POS_HORIZ_ABS,
    EKF_PRED_POS_HORIZ_ABS,
    ESTIMATOR_POS_HORIZ_ABS,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MSG_ID_AUTOPILOT_VERSION,
    MSG_ID_EKF_STATUS_REPORT,
    MSG_ID_ESTIMATOR_STATUS,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_HEARTBEAT,
    MSG_ID_LOCAL_POSITION_NED,
)

ITEMS = ("formation", "signing", "link", "heartbeat", "streams", "ekf", "offboard", "zenoh")
DEFAULT_ITEM_TIMEOUT_S = 5.0
MIN_RATE_FRACTION = 0.7
# the streams the companion asks for and needs (Hz)
STREAMS: dict[str, tuple[int, float]] = {
    "LOCAL_POSITION_NED": (MSG_ID_LOCAL_POSITION_NED, 10.0),
    "EXTENDED_SYS_STATE": (MSG_ID_EXTENDED_SYS_STATE, 1.0),
    "HEARTBEAT": (MSG_ID_HEARTBEAT, 1.0),
}
AUTOPILOT_NAMES = {MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", MAV_AUTOPILOT_PX4: "PX4"}
VEHICLE_TYPES = {  # MAV_TYPE of the multirotors (and helicopters) the companion can fly
    2: "quadrotor",
    3: "coaxial",
    4: "helicopter",
    13: "hexarotor",
    14: "octorotor",
    15: "tricopter",
    29: "dodecarotor",
    35: "decarotor",
}
_FW_TYPES = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}


@dataclass
class Item:
    name: str
    result: str = "skip"  # ok | FAIL | skip
    detail: str = ""

    @property
    def good(self) -> bool:
        return self.result == "ok"


@dataclass
class Seen:
    """What the check's link saw (reader thread)."""

    counts: dict[int, list[float]] = field(default_factory=dict)  # msg id -> arrival times
    heartbeats: list[tuple[int, int, int, int]] = field(default_factory=list)  # sys, ap, type, comp
    version: Any = None
    ekf_flags: int | None = None
    estimator_flags: int | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on(self, msg: Any) -> None:
        mid = msg.get_msgId()
        now = time.monotonic()
        with self.lock:
            self.counts.setdefault(mid, []).append(now)
            if mid == MSG_ID_HEARTBEAT and msg.type not in (6, 18) and msg.autopilot != 8:
                self.heartbeats.append(
                    (msg.get_srcSystem(), msg.autopilot, msg.type, msg.get_srcComponent())
                )
            elif mid == MSG_ID_AUTOPILOT_VERSION:
                self.version = msg
            elif mid == MSG_ID_EKF_STATUS_REPORT:
                self.ekf_flags = int(msg.flags)
            elif mid == MSG_ID_ESTIMATOR_STATUS:
                self.estimator_flags = int(msg.flags)

    def rate_hz(self, mid: int, since: float, until: float) -> float:
        with self.lock:
            n = sum(1 for t in self.counts.get(mid, ()) if since <= t < until)
        return n / max(until - since, 1e-6)


def firmware_version(v: int) -> str:
    """AUTOPILOT_VERSION.flight_sw_version as ``4.7.0-dev``."""
    kind = _FW_TYPES.get(v & 0xFF, f"type{v & 0xFF}")
    return f"{(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}-{kind}"


def _wait(pred: Callable[[], Any], timeout_s: float, period_s: float = 0.05) -> Any:
    deadline = time.monotonic() + timeout_s
    value = pred()
    while not value and time.monotonic() < deadline:
        time.sleep(period_s)
        value = pred()
    return value


class Preflight:
    """The checks of one companion configuration (see the module docstring)."""

    def __init__(self, a: argparse.Namespace, item_timeout_s: float) -> None:
        self.a = a
        self.timeout_s = item_timeout_s
        self.items = {name: Item(name) for name in ITEMS}
        self.seen = Seen()
        self.link: MavlinkLink | None = None
        self.key: bytes | None = None

    def _ok(self, name: str, detail: str) -> None:
        self.items[name].result, self.items[name].detail = "ok", detail

    def _fail(self, name: str, detail: str) -> None:
        self.items[name].result, self.items[name].detail = "FAIL", detail[:300]

    def _skip(self, name: str, detail: str) -> None:
        self.items[name].result, self.items[name].detail = "skip", detail

    def run(self) -> list[Item]:
        try:
            self.check_formation()
            self.check_signing()
            if self.check_link():
                if self.check_heartbeat():
                    self.check_streams()
                    self.check_ekf()
                    self.check_offboard()
                else:
                    for n in ("streams", "ekf", "offboard"):
                        self._skip(n, "no heartbeat")
            else:
                for n in ("heartbeat", "streams", "ekf", "offboard"):
                    self._skip(n, "the link did not open")
        finally:
            if self.link is not None:
                self.link.close()
        self.check_zenoh()
        return list(self.items.values())

    def _set_interval(self, mid: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL to the vehicle (no wait for the COMMAND_ACK)."""
        link = self.link
        assert link is not None
        st = link.state
        comp = st.compid if st is not None else 1
        link.send_bytes(
            link.encoder.command_long(
                self.a.uav + 1, comp, MAV_CMD_SET_MESSAGE_INTERVAL, (float(mid), interval_us)
            )
        )

    # ---- items -----------------------------------------------------------------------------
    def check_formation(self) -> None:
        try:
            f = formation_from_args(self.a)
            f.check_id(self.a.uav)
        except ValueError as exc:
            self._fail("formation", str(exc))
            return
        self._ok("formation", f"{f.n_drones} drones; this one is FY{self.a.uav:02d}")

    def check_signing(self) -> None:
        path: Path | None = self.a.signing_key
        if path is None:
            self._ok("signing", "no --signing-key: MAVLink unsigned")
            return
        try:
            self.key = load_signing_key(path)
        except (ValueError, OSError) as exc:
            self._fail("signing", f"{path}: {exc}")
            return
        self._ok("signing", f"{path}: loaded (MAVLink 2 signed)")

    def check_link(self) -> bool:
        url = LinkUrl.parse(self.a.mavlink)  # checked by main
        link = MavlinkLink(
            self.a.mavlink,
            source_system=self.a.uav + 1,
            source_component=191,
            target_system=None,  # see any vehicle: a wrong sysid is named, not silent
            signing_key=self.key,
        )
        link.add_listener(self.seen.on)
        link.start()
        self.link = link
        if not _wait(lambda: link.connected, self.timeout_s):
            self._fail("link", link.last_error or f"{url}: did not open")
            return False
        kind = f"{url.device} at {url.baud} baud" if url.is_serial else str(url)
        self._ok("link", f"{kind}: open")
        return True

    def check_heartbeat(self) -> bool:
        link = self.link
        assert link is not None
        want = self.a.uav + 1
        if not _wait(lambda: self.seen.heartbeats, self.timeout_s):
            c = link.counters
            why = f"no HEARTBEAT within {self.timeout_s:g} s"
            rejected = {
                k: v for k, v in c.items() if k.startswith("rejected_") or k == "bad_packets"
            }
            if rejected:
                why += f" (packets rejected: {rejected}; is the signing key the vehicle's?)"
            elif not c.get("messages_received"):
                why += " (nothing received: wiring, baud rate, SERIALn_PROTOCOL 2?)"
            self._fail("heartbeat", why)
            return False
        with self.seen.lock:
            sysid, ap, vtype, comp = self.seen.heartbeats[-1]
            sysids = sorted({h[0] for h in self.seen.heartbeats})
        if want not in sysids:
            self._fail(
                "heartbeat",
                f"vehicle sysid {sysid}, expected {want} (drone {self.a.uav}): set MAV_SYSID "
                "(ArduPilot 4.7; SYSID_THISMAV before) / MAV_SYS_ID (PX4)",
            )
            return False
        link.target_system = want
        # AUTOPILOT_VERSION, where the vehicle answers (not a failure otherwise)
        link.send_bytes(
            link.encoder.command_long(
                want, comp, MAV_CMD_REQUEST_MESSAGE, (float(MSG_ID_AUTOPILOT_VERSION),)
            )
        )
        version = _wait(lambda: self.seen.version, min(2.0, self.timeout_s))
        fw = (
            f"firmware {firmware_version(int(version.flight_sw_version))}"
            if version is not None
            else "no AUTOPILOT_VERSION answer"
        )
        name = AUTOPILOT_NAMES.get(ap, f"autopilot {ap}")
        kind = VEHICLE_TYPES.get(vtype, f"type {vtype}")
        self._ok("heartbeat", f"{name}, {kind} (MAV_TYPE {vtype}), sysid {want}, {fw}")
        return True

    def check_streams(self) -> None:
        link = self.link
        assert link is not None
        for _name, (mid, hz) in STREAMS.items():
            if mid != MSG_ID_HEARTBEAT:
                self._set_interval(mid, 1e6 / hz)
        time.sleep(min(0.5, self.timeout_s / 4))
        t0 = time.monotonic()
        window = max(1.0, min(3.0, self.timeout_s - 0.5))
        time.sleep(window)
        t1 = time.monotonic()
        parts, bad = [], []
        for name, (mid, hz) in STREAMS.items():
            r = self.seen.rate_hz(mid, t0, t1)
            parts.append(f"{name} {r:.1f}/{hz:g} Hz")
            if r < MIN_RATE_FRACTION * hz:
                bad.append(name)
        if bad:
            hint = "ArduPilot: SRn_* / stream requests answered on this port?"
            if "LOCAL_POSITION_NED" in bad:
                hint = "LOCAL_POSITION_NED comes only once the EKF has a position; " + hint
            self._fail("streams", f"too slow: {', '.join(bad)} ({'; '.join(parts)}; {hint})")
        else:
            self._ok("streams", "; ".join(parts))

    def check_ekf(self) -> None:
        link = self.link
        assert link is not None
        with self.seen.lock:
            ap = self.seen.heartbeats[-1][1]
        if ap == MAV_AUTOPILOT_PX4:
            mid, get = MSG_ID_ESTIMATOR_STATUS, lambda: self.seen.estimator_flags
            need, what = ESTIMATOR_POS_HORIZ_ABS, "ESTIMATOR_STATUS"
        else:
            mid, get = MSG_ID_EKF_STATUS_REPORT, lambda: self.seen.ekf_flags
            need, what = EKF_POS_HORIZ_ABS | EKF_PRED_POS_HORIZ_ABS, "EKF_STATUS_REPORT"
        self._set_interval(mid, 500_000.0)
        flags = _wait(lambda: get() is not None and (get() & need) == need, self.timeout_s)
        f = get()
        if f is None:
            self._fail("ekf", f"no {what} within {self.timeout_s:g} s")
        elif not flags:
            self._fail(
                "ekf",
                f"{what} flags 0x{f:04x}: no absolute horizontal position yet (GPS fix, EKF "
                "origin); wait and check again",
            )
        elif ap != MAV_AUTOPILOT_PX4 and f & EKF_CONST_POS_MODE:
            self._fail("ekf", f"{what} flags 0x{f:04x}: constant position mode")
        else:
            self._ok("ekf", f"{what} flags 0x{f:04x}: absolute horizontal position")

    def check_offboard(self) -> None:
        with self.seen.lock:
            _, ap, vtype, _ = self.seen.heartbeats[-1]
        if self.a.autopilot != AUTO:
            pilot = get_autopilot(self.a.autopilot)
            if pilot.mav_autopilot != ap:
                self._fail(
                    "offboard",
                    f"--autopilot {self.a.autopilot}, but the vehicle's HEARTBEAT.autopilot is "
                    f"{AUTOPILOT_NAMES.get(ap, ap)}",
                )
                return
        else:
            found = autopilot_for_heartbeat(ap)
            if found is None:
                self._fail("offboard", f"autopilot {ap} is not one this companion knows")
                return
            pilot = found
        if vtype not in VEHICLE_TYPES:
            self._fail("offboard", f"MAV_TYPE {vtype}: the companion flies multirotors")
            return
        mode = pilot.offboard_mode
        number = pilot.modes.get(mode)
        st = self.link.state if self.link is not None else None
        if st is not None and not st.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._fail("offboard", f"HEARTBEAT base_mode {st.base_mode}: custom modes not enabled")
            return
        now = f", now in {st.mode}" if st is not None else ""
        self._ok("offboard", f"{mode} (custom mode {number}) of {pilot.name}{now}")

    def check_zenoh(self) -> None:
        eps = list(self.a.zenoh_connect)
        if not eps and self.a.zenoh_config is None:
            self._fail("zenoh", "give --zenoh-connect ENDPOINT or --zenoh-config FILE")
            return
        where = ", ".join(eps) or str(self.a.zenoh_config)
        secure = self.a.zenoh_config is not None
        t0 = time.monotonic()
        try:
            s = zenoh_session.open_client(
                eps,
                config_file=self.a.zenoh_config,
                extra={
                    "connect/timeout_ms": int(self.timeout_s * 1000),
                    "connect/exit_on_failure": True,
                },
            )
        except Exception as exc:  # zenoh raises its own ZError
            self._fail(
                "zenoh",
                f"{where}: no session within {self.timeout_s:g} s (router down, address or "
                f"port wrong{', credentials refused' if secure else ''}): {exc}",
            )
            return
        try:
            routers = list(s.info.routers_zid())
        finally:
            s.close()
        if not routers:
            self._fail("zenoh", f"{where}: session opened but no router connected")
            return
        ms = 1e3 * (time.monotonic() - t0)
        how = "credentials accepted, " if secure else ""
        self._ok("zenoh", f"{where}: {how}router reached in {ms:.0f} ms")


def print_table(items: list[Item], out: TextIO) -> None:
    w = max(len(i.name) for i in items)
    out.write(f"{'item':<{w}}  result  detail\n")
    for i in items:
        out.write(f"{i.name:<{w}}  {i.result:<6}  {i.detail}\n")
    failed = [i.name for i in items if i.result == "FAIL"]
    skipped = [i.name for i in items if i.result == "skip"]
    if failed or skipped:
        also = f"; skipped: {', '.join(skipped)}" if skipped else ""
        out.write(f"NOT READY: failed: {', '.join(failed) or 'none'}{also}\n")
    else:
        out.write("READY: every item good\n")
    out.flush()


def build_check_parser() -> argparse.ArgumentParser:
    p = build_parser(prog="emcon-companion check")
    p.description = "preflight: check this companion's flight controller, Zenoh and files"
    p.add_argument(
        "--item-timeout-s",
        type=float,
        default=DEFAULT_ITEM_TIMEOUT_S,
        help=f"the time limit of each item [{DEFAULT_ITEM_TIMEOUT_S:g}]",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args, config_path, from_file = parse_with_config(build_check_parser(), argv)
    try:
        LinkUrl.parse(args.mavlink)
    except LinkUrlError as exc:
        msg = name_key(ValueError(f"--mavlink: {exc}"), config_path, from_file)
        print(f"emcon-companion check: {msg}", file=sys.stderr)
        return 2
    if not 0 < args.item_timeout_s <= 600:
        print("emcon-companion check: --item-timeout-s must be in (0, 600]", file=sys.stderr)
        return 2
    cfg = f", config {config_path}" if config_path is not None else ""
    print(f"emcon-companion check: drone {args.uav}, run {args.run}{cfg}")
    items = Preflight(args, args.item_timeout_s).run()
    print_table(items, sys.stdout)
    return 0 if all(i.good for i in items) else 1


__all__ = ["ITEMS", "Item", "Preflight", "firmware_version", "main"]
