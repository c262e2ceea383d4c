"""``--gcs-streams K@R[:KIND]``: before round R a ground station changes vehicle K's stream rates.

Over the conductor's ground-station link: ``stop`` (default) sends REQUEST_DATA_STREAM for the
POSITION group with start_stop 0 (ArduPilot stops LOCAL_POSITION_NED and GLOBAL_POSITION_INT:
what halted a companion's position for 5 s), ``slow`` REQUEST_DATA_STREAM for all streams at
1 Hz (MAVProxy-like), ``interval`` SET_MESSAGE_INTERVAL(LOCAL_POSITION_NED, 1 s) (PX4 ignores
REQUEST_DATA_STREAM; this one works on both). For 2 s the fault then times every
LOCAL_POSITION_NED of vehicle K on the ground-station link (the simulated vehicles stream at one
rate to all their clients, so that is what the companion gets): the longest gap, when the
stream came back after it (0: no gap over 0.2 s), and the rate in the second second.
"""

from __future__ import annotations

import itertools
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from protocol import mavlink as mav
from protocol.ids import COMPANION_COMPID
from simhost.evidence import live_equals_plan
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round
from simhost.faults.vehicle_ops import parse_at_value

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

KINDS = ("stop", "slow", "interval")
WATCH_S = 2.0
_POSITION, _ALL = 6, 0  # MAV_DATA_STREAM
RESTORED_GAP_S = 0.2  # at 10 Hz a gap this long means the stream is not back yet


def restored_after_s(times: list[float], t0: float, t_end: float) -> float | None:
    """Seconds from ``t0`` until the stream came back after the first gap over
    :data:`RESTORED_GAP_S` (the outage the request caused; 0.0 when there was none: the stream
    was kept; None when it never came back before ``t_end``). A later scheduling hiccup on a
    busy host does not count as the outage."""
    if not times or t_end - times[-1] > RESTORED_GAP_S:
        return None
    for a, b in itertools.pairwise([t0, *times]):
        if b - a > RESTORED_GAP_S:
            return round(b - t0, 3)
    return 0.0


@dataclass
class GcsStreams(Fault):
    uav: int
    round: int
    kind: str

    option: ClassVar[str] = "--gcs-streams"
    metavar: ClassVar[str] = "K@ROUND[:stop|slow|interval]"
    help: ClassVar[str] = (
        "a ground station changes vehicle K's stream rates before round ROUND "
        "(REQUEST_DATA_STREAM stop / 1 Hz, or SET_MESSAGE_INTERVAL 1 Hz)"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "gcs_streams"
    rows: ClassVar[dict[str, RowKind]] = {
        "gcs_streams": RowKind(
            "a ground station stops or slows a vehicle's position stream mid-mission "
            "(REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL)"
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> GcsStreams:
        k, r, kind = parse_at_value(cls.option, str(text))
        kind = kind or "stop"
        if kind not in KINDS:
            raise FaultSpecError(f"{cls.option}: KIND must be one of {KINDS}, got {kind!r}")
        return cls(k, r, kind)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)

    def __post_init__(self) -> None:
        self._times: list[float] = []
        self._gcs_times: list[float] = []
        self._collect = threading.Event()

    def install(self, ctx: FaultContext) -> None:
        self._times = []
        self._gcs_times = []
        self._collect.clear()
        sysid = self.uav + 1
        server = ctx.fleet.servers[self.uav]
        companion = (sysid, COMPANION_COMPID)

        def on_stream(cid: int, mid: int) -> None:  # on the vehicles' loop thread
            if (
                self._collect.is_set()
                and mid == mav.MSG_ID_LOCAL_POSITION_NED
                and companion in server.identities_of(cid)
            ):
                self._times.append(time.monotonic())

        def on_msg(msg: Any) -> None:
            if (
                self._collect.is_set()
                and msg.get_msgId() == mav.MSG_ID_LOCAL_POSITION_NED
                and msg.get_srcSystem() == sysid
            ):
                self._gcs_times.append(time.monotonic())

        server.stream_listeners.append(on_stream)
        ctx.conductor.gcs_link(self.uav).add_listener(on_msg)

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        link = ctx.conductor.gcs_link(self.uav)
        st = link.state
        sysid, compid = (st.sysid, st.compid) if st is not None else (self.uav + 1, 1)
        companion = ctx.conductor.latest.get(self.uav)
        rerequests0 = int(companion.counters.get("stream_rerequests", 0)) if companion else 0
        self._times = []
        self._gcs_times = []
        self._collect.set()
        t0, t_unix = time.monotonic(), time.time()
        if self.kind == "stop":
            link.send_bytes(link.encoder.request_data_stream(sysid, compid, _POSITION, 0, False))
        elif self.kind == "slow":
            link.send_bytes(link.encoder.request_data_stream(sysid, compid, _ALL, 1, True))
        else:
            link.send_bytes(
                link.encoder.command_long(
                    sysid,
                    compid,
                    mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                    (float(mav.MSG_ID_LOCAL_POSITION_NED), 1e6),
                )
            )
        time.sleep(WATCH_S)
        self._collect.clear()
        t_end = time.monotonic()
        times = list(self._times)
        edges = [t0, *times, t_end]
        gaps = [b - a for a, b in itertools.pairwise(edges)]
        late = [t for t in times if t >= t0 + WATCH_S / 2]
        gcs_late = [t for t in self._gcs_times if t >= t0 + WATCH_S / 2]
        companion = ctx.conductor.latest.get(self.uav)
        rerequests = int(companion.counters.get("stream_rerequests", 0)) if companion else 0
        ctx.record(
            "gcs_streams",
            uav=self.uav,
            round=self.round,
            kind=self.kind,
            t_unix=t_unix,
            messages=len(times),
            max_gap_s=round(max(gaps), 3),
            restored_after_s=restored_after_s(times, t0, t_end),
            rate_after_hz=round(len(late) / (t_end - t0 - WATCH_S / 2), 2),
            gcs_rate_after_hz=round(len(gcs_late) / (t_end - t0 - WATCH_S / 2), 2),
            companion_rerequests=rerequests - rerequests0,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("gcs_streams")
        checks["rates changed"] = bool(evs)
        # kept: no gap over 1 s; at load 20 the rate's return was timed at 1.87 s while the
        # longest gap was 0.27 s (the stream never stopped)
        checks["position stream kept or back within 1 s"] = all(
            e["max_gap_s"] <= 1.0
            or (e["restored_after_s"] is not None and e["restored_after_s"] <= 1.0)
            for e in evs
        )
        # the stream the companion asked again (10 Hz) against the slowed 1 Hz: at load 20 (4 test
        # workers) the second second held 4.9-9 Hz while the vehicle server caught up
        checks["back above the slowed 1 Hz in the second second (>= 4 Hz)"] = all(
            e["rate_after_hz"] >= 4.0 for e in evs
        )
        checks["live = plan every round"] = live_equals_plan(run.rep)
        happened = "; ".join(
            f"FY{e['uav']:02d} {e['kind']}: longest gap {e['max_gap_s']} s, stream back after "
            f"{e['restored_after_s']} s ({e['companion_rerequests']} re-requests), "
            f"{e['rate_after_hz']} Hz after (the GCS's own link: {e.get('gcs_rate_after_hz')} Hz)"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
