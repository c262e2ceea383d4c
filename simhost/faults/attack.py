"""``--attack-mavlink K@R:KIND``: before round R a third *process* attacks vehicle K.

The attacker (``python -m simhost.faults attack``, :func:`run_attack`) connects straight to the
vehicle's TCP port and sends either ``malformed`` input (bad CRC frames, garbage,
SET_POSITION_TARGET_LOCAL_NED with NaN, inf, huge values, unsupported frames and masks) or, with
``--signing``, ``forged`` setpoints (unsigned, signed with a wrong key, and replays of genuine
signed setpoints taken from ``mission.tlog``). The vehicle's position is sampled during the
attack; the vehicle's counters are compared with what the attacker sent
(:func:`expected_vehicle_counts`).
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from protocol.ids import COMPANION_COMPID, sysid_of
from simhost.evidence import live_equals_plan
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round, parse_at

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

KINDS = ("malformed", "forged")


@dataclass
class AttackMavlink(Fault):
    uav: int
    round: int
    kind: str  # "malformed" | "forged"

    option: ClassVar[str] = "--attack-mavlink"
    metavar: ClassVar[str] = "K@ROUND:KIND"
    help: ClassVar[str] = (
        "a third process sends malformed (or, with --signing, forged) MAVLink to vehicle K"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "attacks"
    rows: ClassVar[dict[str, RowKind]] = {
        "mavlink_malformed": RowKind(
            "malformed MAVLink frames and bad SET_POSITION_TARGET_LOCAL_NED "
            "(NaN, inf, huge, frames, masks) from a third process"
        ),
        "mavlink_forged": RowKind(
            "--signing: unsigned, wrongly signed and replayed setpoints from a third process"
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> AttackMavlink:
        k, r, kind = parse_at(cls.option, str(text))
        if kind not in KINDS:
            raise FaultSpecError(f"{cls.option}: KIND must be malformed or forged, got {kind!r}")
        return cls(k, r, kind)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if self.kind == "forged" and not cfg.network.signing:
            raise FaultSpecError(f"{self}: a forged attack needs --signing")

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        v = ctx.fleet.vehicles[self.uav]
        if ctx.tlog is not None:
            ctx.tlog.flush()
        tlog_path = str(ctx.tlog.path) if ctx.tlog is not None else ""
        before = dict(v.counters)
        target_before = v.target_ned
        cmd = [
            sys.executable,
            "-m",
            "simhost.faults",
            "attack",
            "--url",
            ctx.local_vehicle_url(self.uav),
            "--kind",
            self.kind,
            "--sysid",
            str(sysid_of(self.uav)),
            "--seed",
            str(ctx.seed),
        ]
        if tlog_path:
            cmd += ["--tlog", tlog_path]

        def delta(name: str) -> int:
            return int(v.counters.get(name, 0)) - int(before.get(name, 0))

        with PositionMonitor(v) as mon:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            if proc.returncode != 0:
                raise RuntimeError(f"attack process failed: {proc.stderr[-2000:]}")
            result = json.loads(proc.stdout.strip().splitlines()[-1])
            expected = expected_vehicle_counts(self.kind, result["sent"], ctx.signing)
            # a condition, not a delay: the vehicles' I/O loop counts them as soon as it runs
            # (at load 19 it had not within 3 s); the bound is one no working run reaches
            ctx.wait(lambda: all(delta(k) >= n for k, n in expected.items()), 15.0)
            time.sleep(0.05)
        counted = {k: delta(k) for k in expected}
        ctx.record(
            "attack_mavlink",
            uav=self.uav,
            round=self.round,
            kind=self.kind,
            sent=result["sent"],
            expected=expected,
            counted=counted,
            all_counted=all(counted[k] >= n for k, n in expected.items()),
            moved_m=mon.max_move_m,
            position_samples=mon.samples,
            target_unchanged=v.target_ned == target_before,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        kind = row.removeprefix("mavlink_")
        evs = [e for e in run.fault_events("attack_mavlink") if e["kind"] == kind]
        checks["attack ran"] = bool(evs)
        sent = sum(sum(e["sent"].values()) for e in evs)
        moved = sum(1 for e in evs if e["moved_m"] > 0 or not e["target_unchanged"])
        checks["every bad input counted by the vehicle"] = all(e["all_counted"] for e in evs)
        checks["the drone did not move"] = moved == 0
        checks["live = plan every round"] = live_equals_plan(run.rep)
        happened = "; ".join(
            f"FY{e['uav']:02d}: sent {e['sent']}, counted {e['counted']}, moved "
            f"{e['moved_m']:.1e} m ({e['position_samples']} samples)"
            for e in evs
        )
        return Evidence(happened, sent, moved)


# ---- the attacker (a third process) ------------------------------------------------------------


def _genuine_setpoints(tlog: Path, sysid: int) -> list[bytes]:
    """Raw signed SET_POSITION_TARGET_LOCAL_NED packets the companion of ``sysid`` sent."""
    from protocol.mavlink import read_tlog

    out: list[bytes] = []
    seen: set[tuple[float, float, float]] = set()
    for rec in read_tlog(tlog):
        m = rec.msg
        if (
            m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
            and m.get_srcSystem() == sysid
            and m.get_srcComponent() == COMPANION_COMPID
        ):
            xyz = (float(m.x), float(m.y), float(m.z))
            if xyz not in seen:  # one packet per distinct target: replays that would move it
                seen.add(xyz)
                out.append(bytes(m.get_msgbuf()))
    return out


def attack_packets(kind: str, sysid: int, tlog: Path | None, seed: int) -> list[tuple[str, bytes]]:
    """``(label, packet)`` pairs of one attack on vehicle ``sysid``; see the module docstring."""
    from protocol.mavlink import MavEncoder

    rng = random.Random(f"attack/{kind}/{sysid}/{seed}")
    spoof = MavEncoder(sysid, COMPANION_COMPID)  # pretends to be the drone's companion, unsigned
    out: list[tuple[str, bytes]] = []
    far = (25.0, -25.0, -10.0)  # in range: would move the drone if accepted
    if kind == "malformed":
        good = spoof.set_position_target_local_ned(sysid, 1, far)
        for _ in range(5):
            b = bytearray(good)
            b[-1] ^= 0xFF  # bad CRC
            out.append(("bad_crc", bytes(b)))
        values = [
            ("nan", (math.nan, 0.0, -10.0)),
            ("nan", (0.0, 0.0, math.nan)),
            ("inf", (math.inf, 0.0, -10.0)),
            ("inf", (0.0, -math.inf, -10.0)),
            ("huge", (1e7, 0.0, -10.0)),
            ("huge", (0.0, 3e38, -10.0)),
            ("huge", (0.0, 0.0, 50.0)),  # below ground
        ]
        for label, xyz in values:
            out.append((f"setpoint_{label}", spoof.set_position_target_local_ned(sysid, 1, xyz)))
        for frame in (0, 3, 6, 12):  # GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_RELATIVE_ALT_INT, FRD
            out.append(
                ("setpoint_frame", spoof.set_position_target_local_ned(sysid, 1, far, frame=frame))
            )
        for mask in (0x0DC7, 0x0000, 0x0FF8 | 0x200, 0x0DF9, 0xFFFF):
            out.append(
                (
                    "setpoint_mask",
                    spoof.set_position_target_local_ned(sysid, 1, far, type_mask=mask),
                )
            )
        noise = bytes(rng.randrange(256) for _ in range(300))
        out.append(("garbage", noise.replace(b"\xfd", b"").replace(b"\xfe", b"")))
    elif kind == "forged":
        for _ in range(3):
            out.append(("unsigned", spoof.set_position_target_local_ned(sysid, 1, far)))
        wrong = MavEncoder(sysid, COMPANION_COMPID, signing_key=os.urandom(32))
        for _ in range(3):
            out.append(("wrong_key", wrong.set_position_target_local_ned(sysid, 1, far)))
        if tlog is not None:
            genuine = _genuine_setpoints(tlog, sysid)
            for pkt in genuine[:-1][:4]:  # older targets (the last one is the current target)
                out.append(("replay", pkt))
    else:
        raise FaultSpecError(f"unknown attack kind {kind!r}")
    return out


def run_attack(url: str, kind: str, sysid: int, tlog: Path | None, seed: int) -> dict[str, Any]:
    """Connect to ``tcp:HOST:PORT``, send the attack, return ``{"sent": {label: count}}``."""
    host, _, port = url.removeprefix("tcp:").removeprefix("//").rpartition(":")
    packets = attack_packets(kind, sysid, tlog, seed)
    sent: Counter[str] = Counter()
    with socket.create_connection((host, int(port)), timeout=5.0) as sock:
        for label, pkt in packets:
            sock.sendall(pkt)
            sent[label] += 1
            time.sleep(0.002)
        time.sleep(0.2)
    return {"url": url, "kind": kind, "sysid": sysid, "sent": dict(sent)}


def expected_vehicle_counts(kind: str, sent: Mapping[str, int], signing: bool) -> dict[str, int]:
    """The vehicle counter increments the attack must cause (each input counted once)."""
    if signing:  # every unsigned packet is rejected before it is even parsed as a setpoint
        unsigned = sum(v for k, v in sent.items() if k.startswith(("setpoint_", "unsigned")))
        exp = {"unsigned_rejected": unsigned}
        if sent.get("bad_crc"):
            exp["bad_packets"] = sent["bad_crc"]  # at least (garbage adds more)
        if sent.get("wrong_key"):
            exp["bad_signature"] = sent["wrong_key"]
        if sent.get("replay"):
            exp["replay_rejected"] = sent["replay"]
        return exp
    exp = {
        "bad_packets": sent.get("bad_crc", 0),  # at least (garbage adds more)
        "rejected_nonfinite": sent.get("setpoint_nan", 0) + sent.get("setpoint_inf", 0),
        "rejected_out_of_range": sent.get("setpoint_huge", 0),
        "rejected_frame_or_mask": sent.get("setpoint_frame", 0) + sent.get("setpoint_mask", 0),
    }
    if kind == "forged":
        exp = {"setpoints_applied": 0}
    return {k: v for k, v in exp.items() if v}


class PositionMonitor:
    """Samples a vehicle's position on a thread; ``max_move_m`` from the first sample."""

    def __init__(self, vehicle: Any, period_s: float = 0.005) -> None:
        import numpy as np

        self._np = np
        self._v = vehicle
        self._period_s = period_s
        self._start = np.array(vehicle.position_ned, dtype=float)
        self.max_move_m = 0.0
        self.samples = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, name="position-monitor", daemon=True)

    def _run(self) -> None:
        np = self._np
        while not self._stop.is_set():
            d = float(np.linalg.norm(np.asarray(self._v.position_ned, dtype=float) - self._start))
            self.max_move_m = max(self.max_move_m, d)
            self.samples += 1
            self._stop.wait(self._period_s)

    def __enter__(self) -> PositionMonitor:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join(2.0)
