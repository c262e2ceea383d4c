"""``--fuzz-zenoh N``: before every round a third Zenoh session puts N malformed payloads on the
round key, on every drone's bearings key and on every (present) drone's status key.

Each payload is a seeded mutation of a valid message (truncated, random bytes, not UTF-8, NaN,
wrong types, unknown / missing fields, wrong schema, oversize, deep nesting, out-of-range ids,
byte flips), checked to be rejected by the decoder before it is sent. The burst runs on the
conductor's round-start hook; the mission then waits (2 s at most) until the conductor has
rejected every status payload.
"""

from __future__ import annotations

import contextlib
import json
import random
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import companion_events, live_equals_plan
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

MAX_PER_KEY = 1000


@dataclass
class ZenohFuzz(Fault):
    per_key: int

    option: ClassVar[str] = "--fuzz-zenoh"
    metavar: ClassVar[str] = "N"
    help: ClassVar[str] = (
        "before every round put N malformed payloads on the round, bearings, status keys"
    )
    value_type: ClassVar[Any] = int
    default: ClassVar[Any] = 0
    plan_key: ClassVar[str] = "fuzz_zenoh"
    rows: ClassVar[dict[str, RowKind]] = {
        "zenoh_fuzz": RowKind("malformed Zenoh payloads on round, bearings and status keys"),
    }

    @classmethod
    def parse(cls, text: Any) -> ZenohFuzz:
        try:
            return cls(int(text))
        except ValueError as exc:
            raise FaultSpecError(f"{cls.option}: expected a count, got {text!r}") from exc

    @classmethod
    def plan_entry(cls, faults: Sequence[Fault]) -> Any:
        return faults[0].per_key if faults else 0  # type: ignore[attr-defined]

    @property
    def active(self) -> bool:
        return self.per_key != 0

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        if not 0 <= self.per_key <= MAX_PER_KEY:
            raise FaultSpecError(f"{self.option} must be in 0..{MAX_PER_KEY}, got {self.per_key}")
        if n_drones < 3:
            raise FaultSpecError(f"{self.option} needs at least 3 drones, got {n_drones}")

    def __post_init__(self) -> None:
        self.fuzzer: ZenohFuzzer | None = None

    def install(self, ctx: FaultContext) -> None:
        self.fuzzer = ZenohFuzzer(ctx.zenoh_endpoint, ctx.run, ctx.n_drones, ctx.seed)

    def before_round(self, r: int, ctx: FaultContext) -> None:
        fuzzer = self.fuzzer
        assert fuzzer is not None, "install() first"
        before = ctx.conductor.counters.get("status_rejected", 0)
        status_uavs = ctx.present()
        fuzzer.burst(self.per_key, status_uavs)
        ctx.wait(
            lambda: (
                ctx.conductor.counters.get("status_rejected", 0) - before
                >= self.per_key * len(status_uavs)
            ),
            2.0,
        )

    def counters(self) -> dict[str, int]:
        if self.fuzzer is None:
            return {}
        return {f"fuzz_{k}": v for k, v in self.fuzzer.counters.items()}

    def close(self) -> None:
        if self.fuzzer is not None:
            self.fuzzer.close()

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        inj, rep = run.injected, run.rep
        sent_round = int(inj.get("fuzz_sent_round", 0))
        sent_status = int(inj.get("fuzz_sent_status", 0))
        rejected_status = int(run.counters.get("conductor", {}).get("status_rejected", 0))
        malformed: Counter[int] = Counter()
        for k, evs in companion_events(run.out).items():
            malformed[k] = sum(
                1 for e in evs if e.get("event") == "dropped" and e.get("counter") == "malformed"
            )
        want = {k: sent_round + int(inj.get(f"fuzz_sent_bearings_{k}", 0)) for k in malformed}
        checks["every status payload rejected by the conductor"] = (
            rejected_status == sent_status > 0
        )
        # Zenoh puts may be dropped under congestion before reaching a companion: every payload
        # that arrived must be counted malformed (none accepted, none counted twice).
        checks["round/bearings payloads counted malformed by each companion (>= 99 %)"] = all(
            0.99 * want[k] <= malformed[k] <= want[k] for k in want
        )
        checks["live = plan every round"] = live_equals_plan(rep)
        times = sent_round + int(inj.get("fuzz_sent_bearings", 0)) + sent_status
        happened = (
            f"{sent_round} round, {inj.get('fuzz_sent_bearings', 0)} bearings, {sent_status} "
            f"status payloads; conductor rejected {rejected_status}; companions counted "
            f"{sum(malformed.values())} malformed (expected {sum(want.values())})"
        )
        return Evidence(happened, times, 0 if live_equals_plan(rep) else 1)


# ---- payloads ----------------------------------------------------------------------------------


def valid_examples(run: str, uav: int, n_drones: int) -> dict[str, bytes]:
    """A valid announcement, observation (of ``uav``) and status (of ``uav``), encoded."""
    from protocol.messages import (
        Bearing,
        BearingObservation,
        CompanionStatus,
        RoundAnnouncement,
        encode,
    )

    emitters = (0, 1, 4) if n_drones > 4 else (0, 1)
    ann = RoundAnnouncement(
        run=run,
        round=3,
        emitters=emitters,
        receivers=tuple(k for k in range(n_drones) if k not in emitters),
        explore="predict",
        k_outer=3,
        deadline_s=5.0,
    )
    others = [e for e in range(n_drones) if e != uav]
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
        self._valid = {k: valid_examples(run, k, n_drones) for k in range(n_drones)}

    def burst(self, per_key: int, status_uavs: Sequence[int] | None = None) -> None:
        import zenoh

        from protocol import keys

        targets: list[tuple[str, str, bytes]] = [
            ("round", keys.round_key(self.run), self._valid[0]["round"])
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
