"""Fault injection for live missions: what ``emcon-simhost mission`` can break on purpose.

Every fault is seeded and scheduled by round, so a run can be repeated exactly:

* ``--kill-companion K@R[:restart]``: SIGKILL companion K just before round R is announced; with
  ``restart`` a new companion K is started at once and the mission waits until it is alive and
  ready before round R + 1 (it misses round R and rejoins at the next one).
* ``--cut-mavlink K@R``: before round R, close every MAVLink connection of vehicle K
  (:meth:`simhost.vehicle.VehicleServer.disconnect_clients`); the mission waits until the
  companion streams its target again and records how long that took.
* ``--restart-router R[:DOWN_S]``: the launcher runs ``emcon-simhost router`` as its own child
  process; before round R it is SIGKILLed, left down ``DOWN_S`` seconds (default 1), and started
  again on the same endpoint. Companions and the simhost reconnect by themselves.
* ``--fault-observations loss=P,dup=P,delay=P,stale=P,reorder=P[,delay_max_s=S]``: the bearing
  observations (and round announcements) the simhost publishes pass through
  :class:`FaultyPublisher`: an observation is lost, sent twice, delayed by up to ``delay_max_s``
  (so it may arrive after the round's re-send or in a later round), followed by a replay of the
  receiver's observation of an older round (``stale``); ``reorder`` holds a round's announcement
  back until after its observations (they arrive "early").
* ``--fuzz-zenoh N``: before every round a third Zenoh session puts N malformed payloads on the
  round key, on every drone's bearings key and on every drone's status key (each is checked to be
  rejected by the decoder before it is sent).
* ``--attack-mavlink K@R:KIND``: before round R a third *process*
  (``python -m simhost.faults attack``) sends straight to vehicle K either ``malformed`` input
  (bad CRC frames, garbage, SET_POSITION_TARGET_LOCAL_NED with NaN, inf, huge values,
  unsupported frames and masks) or, with ``--signing``, ``forged`` setpoints (unsigned, signed
  with a wrong key, and replays of genuine signed setpoints taken from ``mission.tlog``). The
  vehicle's position is sampled during the attack; the vehicle's counters are compared with what
  the attacker sent.

The conductor re-sends a round's announcement and the missing receivers' observations every
``--resend-after-s`` while reports are missing; companions drop the copies as duplicates.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# ---- specifications ----


class FaultSpecError(ValueError):
    """A fault option that cannot be parsed; the message names the option and the bad text."""


_AT = re.compile(r"^(\d+)@(\d+)(?::(\w+))?$")


@dataclass(frozen=True)
class KillSpec:
    uav: int
    round: int
    restart: bool


@dataclass(frozen=True)
class CutSpec:
    uav: int
    round: int


@dataclass(frozen=True)
class AttackSpec:
    uav: int
    round: int
    kind: str  # "malformed" | "forged"


@dataclass(frozen=True)
class RouterRestartSpec:
    round: int
    down_s: float = 1.0


@dataclass(frozen=True)
class ObservationFaultSpec:
    loss: float = 0.0
    dup: float = 0.0
    delay: float = 0.0
    stale: float = 0.0
    reorder: float = 0.0
    delay_max_s: float = 1.5

    @property
    def any(self) -> bool:
        return any(p > 0 for p in (self.loss, self.dup, self.delay, self.stale, self.reorder))


def _at(option: str, text: str) -> tuple[int, int, str | None]:
    m = _AT.match(text.strip())
    if not m:
        raise FaultSpecError(f"{option}: expected K@ROUND[:WORD], got {text!r}")
    return int(m.group(1)), int(m.group(2)), m.group(3)


def parse_kill(text: str) -> KillSpec:
    k, r, opt = _at("--kill-companion", text)
    if opt not in (None, "restart"):
        raise FaultSpecError(f"--kill-companion: option must be 'restart', got {opt!r}")
    return KillSpec(k, r, opt == "restart")


def parse_cut(text: str) -> CutSpec:
    k, r, opt = _at("--cut-mavlink", text)
    if opt is not None:
        raise FaultSpecError(f"--cut-mavlink: expected K@ROUND, got {text!r}")
    return CutSpec(k, r)


def parse_attack(text: str) -> AttackSpec:
    k, r, kind = _at("--attack-mavlink", text)
    if kind not in ("malformed", "forged"):
        raise FaultSpecError(f"--attack-mavlink: KIND must be malformed or forged, got {kind!r}")
    return AttackSpec(k, r, kind)


def parse_router_restart(text: str) -> RouterRestartSpec:
    r, _, down = text.strip().partition(":")
    try:
        spec = RouterRestartSpec(int(r), float(down) if down else 1.0)
    except ValueError as exc:
        raise FaultSpecError(f"--restart-router: expected ROUND[:DOWN_S], got {text!r}") from exc
    if not (math.isfinite(spec.down_s) and 0 <= spec.down_s <= 60):
        raise FaultSpecError(f"--restart-router: DOWN_S must be in [0, 60], got {spec.down_s}")
    return spec


def parse_observation_faults(text: str) -> ObservationFaultSpec:
    values: dict[str, float] = {}
    names = set(ObservationFaultSpec.__dataclass_fields__)
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, eq, value = part.partition("=")
        if not eq or name not in names:
            raise FaultSpecError(
                f"--fault-observations: expected NAME=VALUE with NAME in {sorted(names)}, "
                f"got {part!r}"
            )
        try:
            v = float(value)
        except ValueError as exc:
            raise FaultSpecError(f"--fault-observations: {name}={value!r} is not a number") from exc
        limit = 10.0 if name == "delay_max_s" else 1.0
        if not (math.isfinite(v) and 0 <= v <= limit):
            raise FaultSpecError(f"--fault-observations: {name}={v} outside [0, {limit}]")
        values[name] = v
    return ObservationFaultSpec(**values)


@dataclass(frozen=True)
class FaultPlan:
    kills: tuple[KillSpec, ...] = ()
    cuts: tuple[CutSpec, ...] = ()
    attacks: tuple[AttackSpec, ...] = ()
    router_restart: RouterRestartSpec | None = None
    observations: ObservationFaultSpec = field(default_factory=ObservationFaultSpec)
    fuzz_zenoh: int = 0
    seed: int = 1

    @property
    def empty(self) -> bool:
        return not (
            self.kills
            or self.cuts
            or self.attacks
            or self.router_restart
            or self.observations.any
            or self.fuzz_zenoh
        )

    def check(self, n_drones: int, n_rounds: int, *, signing: bool) -> None:
        """Raise :class:`FaultSpecError` for drones or rounds that do not exist."""
        for spec in (*self.kills, *self.cuts, *self.attacks):
            if not 0 <= spec.uav < n_drones:
                raise FaultSpecError(f"{spec}: drone {spec.uav} outside 0..{n_drones - 1}")
        for spec in (*self.kills, *self.cuts, *self.attacks, self.router_restart):
            if spec is not None and not 0 <= spec.round < n_rounds:
                raise FaultSpecError(f"{spec}: round {spec.round} outside 0..{n_rounds - 1}")
        for a in self.attacks:
            if a.kind == "forged" and not signing:
                raise FaultSpecError(f"{a}: a forged attack needs --signing")
        if not 0 <= self.fuzz_zenoh <= 1000:
            raise FaultSpecError(f"--fuzz-zenoh must be in 0..1000, got {self.fuzz_zenoh}")


def plan_from_options(
    *,
    kill_companion: Sequence[str] = (),
    cut_mavlink: Sequence[str] = (),
    attack_mavlink: Sequence[str] = (),
    restart_router: str | None = None,
    fault_observations: str | None = None,
    fuzz_zenoh: int = 0,
    seed: int = 1,
) -> FaultPlan:
    return FaultPlan(
        kills=tuple(parse_kill(t) for t in kill_companion),
        cuts=tuple(parse_cut(t) for t in cut_mavlink),
        attacks=tuple(parse_attack(t) for t in attack_mavlink),
        router_restart=parse_router_restart(restart_router) if restart_router else None,
        observations=(
            parse_observation_faults(fault_observations)
            if fault_observations
            else ObservationFaultSpec()
        ),
        fuzz_zenoh=int(fuzz_zenoh),
        seed=seed,
    )


# ---- Zenoh-side observation faults ---------------------------------------------------------------


class FaultyPublisher:
    """Wraps a Zenoh publisher (``put``, ``matching_status``, ``undeclare``) and injects faults.

    ``kind`` is ``"bearings"`` (observations: loss, dup, delay, stale) or ``"round"``
    (announcements: reorder = held back ``reorder_delay_s``). Counts go to ``counters``.
    """

    def __init__(
        self,
        inner: Any,
        kind: str,
        spec: ObservationFaultSpec,
        rng: random.Random,
        counters: Counter[str],
        lock: threading.Lock,
        timers: list[threading.Timer],
        *,
        reorder_delay_s: float = 0.15,
    ) -> None:
        self._inner = inner
        self._kind = kind
        self._spec = spec
        self._rng = rng
        self._counters = counters
        self._lock = lock
        self._timers = timers
        self._history: list[tuple[int, bytes]] = []  # (round, payload) of earlier puts
        self._reorder_delay_s = reorder_delay_s

    @property
    def matching_status(self) -> Any:
        return self._inner.matching_status

    def undeclare(self) -> None:
        self._inner.undeclare()

    def _later(self, delay_s: float, payload: bytes, what: str) -> None:
        def fire() -> None:
            try:
                self._inner.put(payload)
                with self._lock:
                    self._counters[f"{what}_delivered"] += 1
            except Exception:  # the session may be closing
                with self._lock:
                    self._counters[f"{what}_undeliverable"] += 1

        t = threading.Timer(delay_s, fire)
        t.daemon = True
        with self._lock:
            self._timers.append(t)
        t.start()

    def _count(self, name: str) -> None:
        with self._lock:
            self._counters[name] += 1

    def put(self, payload: bytes, **kw: Any) -> None:
        s, rng = self._spec, self._rng
        if self._kind == "round":
            with self._lock:
                held = rng.random() < s.reorder
            if held:
                self._count("announcements_reordered")
                self._later(self._reorder_delay_s, bytes(payload), "announcement_reordered")
            else:
                self._inner.put(payload, **kw)
            return
        data = bytes(payload)
        try:
            rnd = int(json.loads(data)["round"])
        except (ValueError, KeyError, TypeError):
            rnd = -1
        with self._lock:
            lost = rng.random() < s.loss
            dup = rng.random() < s.dup
            delayed = rng.random() < s.delay
            stale = rng.random() < s.stale
            delay_s = rng.uniform(0.05, s.delay_max_s)
            old = [p for r, p in self._history if r < rnd]
            replay = rng.choice(old) if (stale and old) else None
        if lost:
            self._count("observations_lost")
        elif delayed:
            self._count("observations_delayed")
            self._later(delay_s, data, "observation_delayed")
        else:
            self._inner.put(data, **kw)
            self._count("observations_delivered")
            if dup:
                self._inner.put(data, **kw)
                self._count("observations_duplicated")
        if replay is not None:
            self._inner.put(replay, **kw)
            self._count("observations_stale_replayed")
        if rnd >= 0 and (not self._history or self._history[-1][0] != rnd):
            self._history.append((rnd, data))
            del self._history[:-4]


class ObservationFaults:
    """Installs :class:`FaultyPublisher` wrappers on a sensor's and a conductor's publishers."""

    def __init__(self, spec: ObservationFaultSpec, seed: int) -> None:
        self.spec = spec
        self.rng = random.Random(f"observation-faults/{seed}")
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._timers: list[threading.Timer] = []

    def install(self, sensor: Any, conductor: Any) -> None:
        pubs = sensor._publishers  # the sensor's per-receiver bearings publishers
        for k in list(pubs):
            pubs[k] = self._wrap(pubs[k], "bearings")
        conductor._round_pub = self._wrap(conductor._round_pub, "round")

    def _wrap(self, inner: Any, kind: str) -> FaultyPublisher:
        return FaultyPublisher(
            inner, kind, self.spec, self.rng, self.counters, self._lock, self._timers
        )

    def close(self) -> None:
        with self._lock:
            timers = list(self._timers)
        for t in timers:
            t.cancel()


# ---- Zenoh fuzzing ----


def _valid_examples(run: str, uav: int) -> dict[str, bytes]:
    from protocol.messages import (
        Bearing,
        BearingObservation,
        CompanionStatus,
        RoundAnnouncement,
        encode,
    )

    ann = RoundAnnouncement(
        run=run,
        round=3,
        emitters=(0, 1, 4),
        receivers=(2, 3, 5, 6, 7, 8, 9),
        explore="predict",
        k_outer=3,
        deadline_s=5.0,
    )
    others = [e for e in range(10) if e != uav]
    obs = BearingObservation(
        receiver=uav,
        round=3,
        seq=0,
        t_s=1.0,
        bearings=(
            Bearing(track=0, emitter=others[0], bearing_rad=0.5),
            Bearing(track=1, emitter=others[1], bearing_rad=1.5),
            Bearing(track=2, emitter=None, bearing_rad=2.5),
        ),
    )
    st = CompanionStatus(
        uav=uav, round=3, state="done", seq=9, target_ned=(1.0, 2.0, -10.0), t_s=1.0
    )
    return {"round": encode(ann), "bearings": encode(obs), "status": encode(st)}


def _mutations(valid: bytes, rng: random.Random) -> bytes:
    obj = json.loads(valid)
    choice = rng.randrange(12)
    if choice == 0:  # truncated
        return valid[: rng.randrange(1, len(valid))]
    if choice == 1:  # random bytes
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
    if choice == 2:  # not UTF-8
        return b"\xff\xfe" + valid
    if choice == 3:  # NaN in a float field
        return re.sub(rb'("(?:bearing_rad|deadline_s|t_s)":)[^,}]+', rb"\1NaN", valid, count=1)
    if choice == 4:  # wrong type of an integer field
        key = rng.choice([k for k, v in obj.items() if isinstance(v, int)])
        obj[key] = rng.choice([1.5, "3", None, True, [1]])
        return json.dumps(obj).encode()
    if choice == 5:  # unknown field
        obj["extra_field"] = 1
        return json.dumps(obj).encode()
    if choice == 6:  # missing field
        obj.pop(rng.choice([k for k in obj if k not in ("schema", "type")]))
        return json.dumps(obj).encode()
    if choice == 7:  # wrong schema
        obj["schema"] = rng.choice([0, 2, "1", 99])
        return json.dumps(obj).encode()
    if choice == 8:  # oversize payload
        return b'{"schema":1,"pad":"' + b"x" * 20000 + b'"}'
    if choice == 9:  # deep nesting
        return b"[" * 200 + b"]" * 200
    if choice == 10:  # out-of-range drone ids / rounds
        for key in ("receiver", "uav"):
            if key in obj:
                obj[key] = rng.choice([-1, 255, 10_000])
        if "round" in obj:
            obj["round"] = rng.choice([-5, 2**40])
        return json.dumps(obj).encode()
    # byte flips
    b = bytearray(valid)
    for _ in range(rng.randrange(1, 4)):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def malformed_payload(kind: str, valid: bytes, rng: random.Random, n_drones: int) -> bytes | None:
    """A mutation of ``valid`` that the decoder rejects, or None if the mutation stayed valid."""
    from protocol.errors import ProtocolError
    from protocol.messages import BearingObservation, CompanionStatus, RoundAnnouncement, decode

    typ = {"round": RoundAnnouncement, "bearings": BearingObservation, "status": CompanionStatus}[
        kind
    ]
    payload = _mutations(valid, rng)
    try:
        decode(payload, typ, n_drones=n_drones)
    except ProtocolError:
        return payload
    return None


class ZenohFuzzer:
    """A third Zenoh session that puts malformed payloads on a run's keys."""

    def __init__(self, endpoint: str, run: str, n_drones: int, seed: int) -> None:

        from protocol import zenoh_session

        self.run = run
        self.n = n_drones
        self.rng = random.Random(f"zenoh-fuzz/{seed}")
        self.session = zenoh_session.open_client(endpoint)
        self.counters: Counter[str] = Counter()
        self._valid = {k: _valid_examples(run, k) for k in range(n_drones)}

    def burst(self, per_key: int, status_uavs: Sequence[int] | None = None) -> None:
        import zenoh

        from protocol import keys

        targets: list[tuple[str, str, bytes]] = [
            ("round", keys.round_key(self.run), self._valid[2]["round"])
        ]
        for k in range(self.n):
            targets.append(("bearings", keys.bearings_key(self.run, k), self._valid[k]["bearings"]))
        for k in status_uavs if status_uavs is not None else range(self.n):
            targets.append(("status", keys.status_key(self.run, k), self._valid[k]["status"]))
        for kind, key, valid in targets:
            sent = 0
            while sent < per_key:
                p = malformed_payload(kind, valid, self.rng, self.n)
                if p is None:
                    self.counters["skipped_still_valid"] += 1
                    continue
                self.session.put(key, p, congestion_control=zenoh.CongestionControl.BLOCK)
                sent += 1
                self.counters[f"sent_{kind}"] += 1
                if kind == "bearings":
                    self.counters[f"sent_bearings_{key.split('/')[-2]}"] += 1

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.session.close()


# ---- MAVLink attacks (run as a third process) ----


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
            and m.get_srcComponent() == 191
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
    spoof = MavEncoder(sysid, 191)  # pretends to be the drone's companion, unsigned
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
        wrong = MavEncoder(sysid, 191, signing_key=os.urandom(32))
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

    def __init__(self, vehicle: Any, period_s: float = 0.001) -> None:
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


# ---- the runner used by simhost.mission ----


@dataclass
class CompanionControl:
    """What the runner may do to companion child processes (given by the launcher)."""

    kill: Callable[[int], int | None]  # SIGKILL companion k; returns its pid
    spawn: Callable[[int], int]  # start companion k again; returns the new pid


class RouterProcess:
    """``emcon-simhost router`` as a child process on one endpoint (restartable)."""

    def __init__(self, endpoint: str, log_path: Path) -> None:
        self.endpoint = endpoint
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0

    def start(self, timeout_s: float = 20.0) -> None:
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "simhost.cli", "router", "--listen", self.endpoint],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        self.starts += 1
        host, _, port = self.endpoint.split("/", 1)[1].rpartition(":")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:  # listening?
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"router exited with {self.proc.returncode}; see {self.log_path}"
                )
            with contextlib.suppress(OSError), socket.create_connection((host, int(port)), 0.2):
                return
            time.sleep(0.05)
        raise RuntimeError(f"router not listening on {self.endpoint} after {timeout_s} s")

    def kill(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait(5.0)

    def stop(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)


class FaultRunner:
    """Executes a :class:`FaultPlan` during a mission (``before_round`` is called per round)."""

    def __init__(
        self,
        plan: FaultPlan,
        *,
        run: str,
        n_drones: int,
        zenoh_endpoint: str,
        fleet: Any,
        conductor: Any,
        sensor: Any,
        companions: CompanionControl | None,
        router: RouterProcess | None,
        tlog: Any,
        events: Any,
        signing: bool,
        ready_timeout_s: float = 30.0,
    ) -> None:
        self.plan = plan
        self.run = run
        self.n = n_drones
        self.endpoint = zenoh_endpoint
        self.fleet = fleet
        self.conductor = conductor
        self.sensor = sensor
        self.companions = companions
        self.router = router
        self.tlog = tlog
        self.events = events
        self.signing = signing
        self.ready_timeout_s = ready_timeout_s
        self.observation_faults: ObservationFaults | None = None
        self.fuzzer: ZenohFuzzer | None = None
        self.records: list[dict[str, Any]] = []
        self.never_back: set[int] = set()
        self._pending_ready: list[tuple[int, float, int]] = []  # (uav, killed at, round)

    def install(self) -> None:
        if self.plan.observations.any:
            self.observation_faults = ObservationFaults(self.plan.observations, self.plan.seed)
            self.observation_faults.install(self.sensor, self.conductor)
        if self.plan.fuzz_zenoh:
            self.fuzzer = ZenohFuzzer(self.endpoint, self.run, self.n, self.plan.seed)

    def _log(self, fault: str, **fields: Any) -> None:
        rec = {"fault": fault, **fields}
        self.records.append(rec)
        self.events.log("fault", **rec)

    # -- per round
    def before_round(self, r: int) -> None:
        self._wait_restarted(r)
        for spec in self.plan.kills:
            if spec.round == r:
                self._kill(spec)
        for spec in self.plan.cuts:
            if spec.round == r:
                self._cut(spec)
        rr = self.plan.router_restart
        if rr is not None and rr.round == r:
            self._restart_router(rr)
        for spec in self.plan.attacks:
            if spec.round == r:
                self._attack(spec)
        if self.fuzzer is not None:
            before = self.conductor.counters.get("status_rejected", 0)
            status_uavs = [k for k in range(self.n) if k not in self.never_back]
            self.fuzzer.burst(self.plan.fuzz_zenoh, status_uavs)
            self._wait(
                lambda: (
                    self.conductor.counters.get("status_rejected", 0) - before
                    >= self.plan.fuzz_zenoh * len(status_uavs)
                ),
                2.0,
            )

    def after_mission(self) -> None:
        self._wait_restarted(None)

    @staticmethod
    def _wait(pred: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def _kill(self, spec: KillSpec) -> None:
        if self.companions is None:
            raise FaultSpecError("--kill-companion needs companions started by the mission")
        t0 = time.monotonic()
        pid = self.companions.kill(spec.uav)
        down = self._wait(lambda: spec.uav not in self.conductor.alive, 5.0)
        rec: dict[str, Any] = {
            "uav": spec.uav,
            "round": spec.round,
            "pid": pid,
            "restart": spec.restart,
            "seen_down_s": round(time.monotonic() - t0, 3) if down else None,
        }
        if spec.restart:
            rec["new_pid"] = self.companions.spawn(spec.uav)
            self._pending_ready.append((spec.uav, t0, spec.round))
        else:
            self.never_back.add(spec.uav)
        self._log("kill_companion", **rec)

    def _wait_restarted(self, r: int | None) -> None:
        """Before the round after a kill: wait until the restarted companion is back."""
        keep = []
        for k, t0, killed_round in self._pending_ready:
            if r is not None and r <= killed_round:
                keep.append((k, t0, killed_round))
                continue
            missing = self.conductor.wait_companions([k], self.ready_timeout_s)
            not_ready = self.conductor.wait_companions_ready([k], self.ready_timeout_s)
            unmatched = self.sensor.wait_subscribers([k], self.ready_timeout_s)
            self._log(
                "companion_rejoined",
                uav=k,
                before_round=r,
                back=not (missing or not_ready or unmatched),
                restart_to_ready_s=round(time.monotonic() - t0, 3),
            )
        self._pending_ready = keep

    def _cut(self, spec: CutSpec) -> None:
        server = self.fleet.servers[spec.uav]
        v = self.fleet.vehicles[spec.uav]
        before = int(v.counters.get("setpoints_received", 0))
        t0 = time.monotonic()
        t_unix = time.time()
        dropped = server.disconnect_clients()
        resumed = self._wait(lambda: int(v.counters.get("setpoints_received", 0)) > before, 10.0)
        # readiness of the conductor's GCS link too (it reconnects by itself)
        self._log(
            "cut_mavlink",
            uav=spec.uav,
            round=spec.round,
            connections_closed=dropped,
            t_unix=t_unix,
            setpoint_stream_resumed=resumed,
            resumed_after_s=round(time.monotonic() - t0, 3) if resumed else None,
            target_after=list(v.target_ned) if v.target_ned is not None else None,
        )

    def _restart_router(self, spec: RouterRestartSpec) -> None:
        if self.router is None:
            raise FaultSpecError("--restart-router needs the mission to run the router process")
        t0 = time.monotonic()
        self.router.kill()
        all_ids = [k for k in range(self.n) if k not in self.never_back]
        seen_down = self._wait(lambda: not (set(all_ids) & self.conductor.alive), 5.0)
        time.sleep(spec.down_s)
        t1 = time.monotonic()
        self.router.start()
        missing = self.conductor.wait_companions(all_ids, self.ready_timeout_s)
        unmatched = self.sensor.wait_subscribers(
            [k for k in range(2, self.n) if k not in self.never_back], self.ready_timeout_s
        )
        round_pub = self.conductor.wait_round_publisher(self.ready_timeout_s)
        self._log(
            "restart_router",
            round=spec.round,
            down_s=round(t1 - t0, 3),
            companions_seen_down=seen_down,
            reconnected=not missing and not unmatched and round_pub,
            missing=missing,
            reconnect_s=round(time.monotonic() - t1, 3),
        )

    def _attack(self, spec: AttackSpec) -> None:
        v = self.fleet.vehicles[spec.uav]
        url = f"tcp:127.0.0.1:{self.fleet.servers[spec.uav].port}"
        if self.tlog is not None:
            self.tlog.flush()
        tlog_path = str(self.tlog.path) if self.tlog is not None else ""
        before = dict(v.counters)
        target_before = v.target_ned
        cmd = [
            sys.executable,
            "-m",
            "simhost.faults",
            "attack",
            "--url",
            url,
            "--kind",
            spec.kind,
            "--sysid",
            str(spec.uav + 1),
            "--seed",
            str(self.plan.seed),
        ]
        if tlog_path:
            cmd += ["--tlog", tlog_path]
        with PositionMonitor(v) as mon:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            if proc.returncode != 0:
                raise RuntimeError(f"attack process failed: {proc.stderr[-2000:]}")
            result = json.loads(proc.stdout.strip().splitlines()[-1])
            expected = expected_vehicle_counts(spec.kind, result["sent"], self.signing)

            def delta(name: str) -> int:
                return int(v.counters.get(name, 0)) - int(before.get(name, 0))

            self._wait(lambda: all(delta(k) >= n for k, n in expected.items()), 3.0)
            time.sleep(0.05)
        counted = {k: delta(k) for k in expected}
        self._log(
            "attack_mavlink",
            uav=spec.uav,
            round=spec.round,
            kind=spec.kind,
            sent=result["sent"],
            expected=expected,
            counted=counted,
            all_counted=all(counted[k] >= n for k, n in expected.items()),
            moved_m=mon.max_move_m,
            position_samples=mon.samples,
            target_unchanged=v.target_ned == target_before,
        )

    def counters(self) -> dict[str, int]:
        out: dict[str, int] = {}
        if self.observation_faults is not None:
            out.update(self.observation_faults.counters)
        if self.fuzzer is not None:
            out.update({f"fuzz_{k}": v for k, v in self.fuzzer.counters.items()})
        return out

    def close(self) -> None:
        if self.observation_faults is not None:
            self.observation_faults.close()
        if self.fuzzer is not None:
            self.fuzzer.close()

    def report(self) -> dict[str, Any]:
        return {
            "plan": {
                "kills": [vars(s) for s in self.plan.kills],
                "cuts": [vars(s) for s in self.plan.cuts],
                "attacks": [vars(s) for s in self.plan.attacks],
                "router_restart": vars(self.plan.router_restart)
                if self.plan.router_restart
                else None,
                "observations": vars(self.plan.observations),
                "fuzz_zenoh": self.plan.fuzz_zenoh,
            },
            "injected": self.counters(),
            "events": self.records,
            "never_back": sorted(self.never_back),
        }


# ---- CLI: python -m simhost.faults attack ... ----


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m simhost.faults", description=__doc__.splitlines()[0]
    )
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("attack", help="send malformed or forged MAVLink to one vehicle")
    a.add_argument("--url", required=True, help="tcp:HOST:PORT of the vehicle")
    a.add_argument("--kind", choices=("malformed", "forged"), required=True)
    a.add_argument("--sysid", type=int, required=True)
    a.add_argument("--tlog", help="mission.tlog to take genuine signed packets from (replays)")
    a.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    result = run_attack(
        args.url, args.kind, args.sysid, Path(args.tlog) if args.tlog else None, args.seed
    )
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
