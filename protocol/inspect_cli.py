"""``emcon-inspect``: look at every MAVLink message of a ``.tlog`` or a live link.

Examples (see ``docs/inspect.md``)::

    emcon-inspect out/mission.tlog                       # summary per sysid and message type
    emcon-inspect out/mission.tlog --type SET_POSITION_TARGET_LOCAL_NED --origins out/report.json
    emcon-inspect out/mission.tlog --origins starts.json --formation docs/formations/grid3x4.json
    emcon-inspect out/mission.tlog --json --sysid 3 --type HEARTBEAT
    emcon-inspect tcp:127.0.0.1:5760 --duration 3        # live: listen, then summarise
    emcon-inspect udp:127.0.0.1:14550 --follow           # live: one line per message

Exit status: 0 success, 2 bad arguments, a file that is not a tlog, or a link that cannot open.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from protocol import mavlink as mav
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.geometry import Formation
from protocol.ids import AUTOPILOT_COMPID, COMPANION_COMPID, drone_of_sysid

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
_IGNORE_POSITION, _IGNORE_VELOCITY = 0x0007, 0x0038  # type_mask bits


class InspectError(Exception):
    """A user-facing failure (exit status 2)."""


@dataclass(frozen=True)
class Record:
    t_s: float
    msg: Any

    @property
    def sysid(self) -> int:
        return int(self.msg.get_srcSystem())

    @property
    def compid(self) -> int:
        return int(self.msg.get_srcComponent())

    @property
    def type(self) -> str:
        return str(self.msg.get_type())


# -------------------------------------------------------------------------------------- sources
def is_link_url(source: str) -> bool:
    return source.split(":", 1)[0].lower() in ("tcp", "udp", "udpin", "udpout")


def tlog_records(path: str) -> Iterator[Record]:
    if not Path(path).is_file():
        raise InspectError(f"{path}: no such file")
    try:
        for rec in mav.read_tlog(path):
            yield Record(rec.t_s, rec.msg)
    except mav.NotATlog as exc:
        raise InspectError(str(exc)) from exc


def live_records(url: str, duration_s: float | None, source_system: int) -> Iterator[Record]:
    """Messages from a live link as a passive ground station (no heartbeat, no stream requests)."""
    inbox: queue.Queue[Record] = queue.Queue()
    try:
        link = mav.MavlinkLink(
            url,
            source_system=source_system,
            source_component=190,
            is_gcs=True,
            heartbeat_rate_hz=0.0,
            request_streams=False,
        )
    except mav.LinkUrlError as exc:
        raise InspectError(str(exc)) from exc
    link.add_listener(lambda m: inbox.put(Record(time.time(), m)))
    link.start()
    deadline = None if duration_s is None else time.monotonic() + duration_s
    try:
        while deadline is None or time.monotonic() < deadline:
            try:
                yield inbox.get(timeout=0.2)
            except queue.Empty:
                if (
                    link.last_error
                    and not link.connected
                    and link.counters.get("connect_failures", 0) >= 5
                    and not link.counters.get("messages_received")
                ):
                    raise InspectError(f"{url}: {link.last_error}") from None
    finally:
        link.close()


# -------------------------------------------------------------------------------------- output
def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, bytes | bytearray):
        try:
            return value.decode("ascii").rstrip("\x00")
        except UnicodeDecodeError:
            return list(value)
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def message_json(rec: Record) -> str:
    """One line of JSON: time, sysid, compid, type and every field (non-finite floats as text)."""
    fields = {k: _jsonable(v) for k, v in rec.msg.to_dict().items() if k != "mavpackettype"}
    obj = {"t_s": round(rec.t_s, 6), "sysid": rec.sysid, "compid": rec.compid, "type": rec.type}
    obj["fields"] = fields
    return json.dumps(obj, separators=(",", ":"))


def message_line(rec: Record) -> str:
    fields = " ".join(
        f"{k}={_jsonable(v)}" for k, v in rec.msg.to_dict().items() if k != "mavpackettype"
    )
    stamp = (
        time.strftime("%H:%M:%S", time.localtime(rec.t_s)) + f".{int(rec.t_s * 1000) % 1000:03d}"
    )
    return f"{stamp} {rec.sysid:3d}/{rec.compid:<3d} {rec.type} {fields}"


def _table(headers: Sequence[str], rows: Iterable[Sequence[object]], left: int = 1) -> str:
    """A plain-text table; the first ``left`` columns left-aligned, the rest right-aligned."""
    rows = [[str(c) for c in r] for r in rows]
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(headers)]
    line = "  ".join(
        h.ljust(w) if i < left else h.rjust(w)
        for i, (h, w) in enumerate(zip(headers, widths, strict=True))
    )
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        out.append(
            "  ".join(
                c.ljust(w) if i < left else c.rjust(w)
                for i, (c, w) in enumerate(zip(r, widths, strict=True))
            )
        )
    return "\n".join(out)


@dataclass
class _Stat:
    count: int = 0
    first_s: float = math.inf
    last_s: float = -math.inf


def summary_table(records: Sequence[Record]) -> str:
    """Counts, rates and first/last times (seconds from the first record) per sysid and type."""
    if not records:
        return "no messages"
    t0 = min(r.t_s for r in records)
    t1 = max(r.t_s for r in records)
    stats: dict[tuple[int, int, str], _Stat] = {}
    for r in records:
        st = stats.setdefault((r.sysid, r.compid, r.type), _Stat())
        st.count += 1
        st.first_s = min(st.first_s, r.t_s)
        st.last_s = max(st.last_s, r.t_s)
    rows = []
    for (sysid, compid, typ), st in sorted(stats.items()):
        span = st.last_s - st.first_s
        rate = f"{(st.count - 1) / span:.2f}" if st.count > 1 and span > 0 else "-"
        first, last = f"{st.first_s - t0:.3f}", f"{st.last_s - t0:.3f}"
        rows.append((sysid, compid, typ, st.count, rate, first, last))
    head = (
        f"{len(records)} messages from {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(t0))}"
        f" over {t1 - t0:.3f} s; times in s from the first message\n"
    )
    headers = ("sysid", "compid", "type", "count", "rate_hz", "first_s", "last_s")
    return head + _table(headers, rows, left=3)


# -------------------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class Origins:
    """Start points (formation frame) and desired places, per drone id."""

    origin_xy: dict[int, np.ndarray]
    desired_xy: dict[int, np.ndarray]
    source: str


def load_origins(path: str, formation: Formation) -> Origins:
    """Start positions from ``path``: a mission ``report.json`` (``initial_xy``, and
    ``desired_xy`` when present), or a JSON list ``[[x, y], ...]`` indexed by drone id, or an
    object ``{"0": [x, y], ...}``, or ``{"origins_xy": ...}`` / ``{"start_xy": ...}``."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InspectError(f"--origins {path}: cannot read JSON ({exc})") from exc
    desired_raw: Any = None
    raw: Any = data
    if isinstance(data, dict):
        for key in ("initial_xy", "origins_xy", "start_xy", "origins"):
            if key in data:
                raw = data[key]
                break
        desired_raw = data.get("desired_xy")
    try:
        if isinstance(raw, dict):
            origins = {int(k): np.asarray(v, dtype=float).reshape(2) for k, v in raw.items()}
        else:
            origins = {k: np.asarray(v, dtype=float).reshape(2) for k, v in enumerate(raw)}
    except (TypeError, ValueError) as exc:
        raise InspectError(f"--origins {path}: expected [x, y] pairs per drone ({exc})") from exc
    if not origins or not all(np.all(np.isfinite(v)) for v in origins.values()):
        raise InspectError(f"--origins {path}: no finite start positions found")
    if desired_raw is not None:
        desired = {k: np.asarray(v, dtype=float).reshape(2) for k, v in enumerate(desired_raw)}
    else:
        desired = {
            k: np.asarray(formation.desired_xy(k), dtype=float)
            for k in origins
            if 0 <= k < formation.n_drones
        }
    return Origins(origins, desired, path)


def sender_label(sysid: int, compid: int) -> str:
    """Who sent a message: ``FYkk`` for drone k's companion (sysid k + 1, compid 191) or its
    autopilot (compid 1), ``GCS sysid:compid`` for anything else (ground stations, tools)."""
    drone = drone_of_sysid(sysid)
    if drone is not None and compid in (COMPANION_COMPID, AUTOPILOT_COMPID):
        return f"FY{drone:02d}"
    return f"GCS {sysid}:{compid}"


def setpoint_uses(msg: Any) -> tuple[bool, bool]:
    """(position used, velocity used) by a SET_POSITION_TARGET_LOCAL_NED's type_mask."""
    mask = int(msg.type_mask)
    return (mask & _IGNORE_POSITION) != _IGNORE_POSITION, (
        mask & _IGNORE_VELOCITY
    ) != _IGNORE_VELOCITY


def _setpoint_text(msg: Any) -> str:
    pos, vel = setpoint_uses(msg)
    parts = []
    if pos:
        parts.append(f"({float(msg.x):.6f}, {float(msg.y):.6f}, {float(msg.z):.3f})")
    if vel:
        parts.append(f"vel ({float(msg.vx):.3f}, {float(msg.vy):.3f}, {float(msg.vz):.3f}) m/s")
    return " ".join(parts) if parts else "(nothing used)"


def targets_table(records: Sequence[Record], origins: Origins | None) -> str:
    """Per sender and target vehicle: setpoints, distinct position targets, the last target
    (a velocity-only setpoint printed as a velocity) and, for position targets, the distance
    from the target drone's desired place (needs origins: vehicle-local NED -> formation
    frame). A companion's rows are named by its drone (FYkk), anyone else's by ``GCS
    sysid:compid -> FYkk``."""
    per: dict[tuple[int, int, int], list[Record]] = {}
    for r in records:
        if r.type == SETPOINT:
            target = int(r.msg.target_system) or r.sysid
            per.setdefault((r.sysid, r.compid, target), []).append(r)
    if not per:
        return f"no {SETPOINT} messages"
    rows = []
    for (sysid, compid, target), recs in sorted(per.items()):
        drone = drone_of_sysid(target)
        sender = sender_label(sysid, compid)
        name = (
            sender if drone is None or sender == f"FY{drone:02d}" else f"{sender} -> FY{drone:02d}"
        )
        positions = [r for r in recs if setpoint_uses(r.msg)[0]]
        targets = [(float(r.msg.x), float(r.msg.y), float(r.msg.z)) for r in positions]
        finite = [t for t in targets if all(math.isfinite(v) for v in t)]
        row: list[object] = [
            name,
            sysid,
            len(recs),
            len(set(targets)),
            len(targets) - len(finite),
            _setpoint_text(recs[-1].msg),
        ]
        if (
            origins is not None
            and drone is not None
            and drone in origins.origin_xy
            and drone in origins.desired_xy
        ):
            o = origins.origin_xy[drone]
            d = origins.desired_xy[drone]

            def dist(t: tuple[float, float, float], o: np.ndarray = o, d: np.ndarray = d) -> float:
                return float(np.hypot(o[0] + t[1] - d[0], o[1] + t[0] - d[1]))

            dists = [dist(t) for t in finite]
            if finite:
                lx, ly = o[0] + finite[-1][1], o[1] + finite[-1][0]
                row += [f"({lx:.6f}, {ly:.6f})", f"{dists[-1]:.3e}", f"{min(dists):.3e}"]
            else:
                row += ["-", "-", "-"]
        else:
            row += ["?", "?", "?"]
        rows.append(row)
    headers = (
        "drone", "sysid", "setpoints", "distinct", "nonfinite", "last_target_ned",
        "last_target_xy", "last_dist_m", "min_dist_m",
    )  # fmt: skip
    note = (
        f"distances: formation frame, start positions from {origins.source}"
        if origins is not None
        else "distances unknown: pass --origins FILE.json (the mission report's start positions)"
    )
    return f"{SETPOINT} per sender; {note}\n" + _table(headers, rows)


# -------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="emcon-inspect",
        description="Summarise or dump MAVLink traffic from a .tlog file or a live link.",
    )
    p.add_argument("source", help="a .tlog file, or tcp:HOST:PORT / udp:HOST:PORT (listen)")
    p.add_argument("--type", action="append", default=[], metavar="NAME",
                   help="only this message type (repeatable), e.g. HEARTBEAT")  # fmt: skip
    p.add_argument("--sysid", action="append", type=int, default=[], metavar="N",
                   help="only this source system id (repeatable)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="one decoded message per line as JSON")
    p.add_argument("--follow", action="store_true",
                   help="live link: print each message as it arrives (Ctrl-C stops)")  # fmt: skip
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="live link: listen S s (default 5; no limit with --follow)")  # fmt: skip
    p.add_argument("--origins", metavar="FILE.json",
                   help="start positions (report.json, [[x, y], ...]) for distances")  # fmt: skip
    add_formation_arguments(p, radius_flags=("--radius-m",))
    p.add_argument("--source-system", type=int, default=254,
                   help="sysid this tool uses on a live link (default 254)")  # fmt: skip
    return p


def run(args: argparse.Namespace, out: TextIO) -> int:
    types = {t.upper() for t in args.type}
    sysids = set(args.sysid)

    def keep(r: Record) -> bool:
        return (not types or r.type in types) and (not sysids or r.sysid in sysids)

    live = is_link_url(args.source)
    if args.follow and not live:
        raise InspectError("--follow needs a live link (tcp:HOST:PORT or udp:HOST:PORT)")
    try:
        formation = formation_from_args(args)  # the desired places when --origins has none
    except ValueError as exc:
        raise InspectError(f"--formation: {exc}") from None
    origins = load_origins(args.origins, formation) if args.origins else None
    if live:
        duration = args.duration if args.duration is not None else (None if args.follow else 5.0)
        source: Iterator[Record] = live_records(args.source, duration, args.source_system)
    else:
        source = tlog_records(args.source)
    kept: list[Record] = []
    try:
        for rec in source:
            if rec.type == "BAD_DATA" or not keep(rec):
                continue
            if args.json:
                out.write(message_json(rec) + "\n")
            elif args.follow:
                out.write(message_line(rec) + "\n")
                out.flush()
            kept.append(rec)
    except KeyboardInterrupt:
        pass
    if args.json or args.follow:
        return 0
    out.write(summary_table(kept) + "\n")
    show_targets = any(r.type == SETPOINT for r in kept) or SETPOINT in types
    if show_targets and (not types or SETPOINT in types):
        out.write("\n" + targets_table(kept, origins) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args, sys.stdout)
    except InspectError as exc:
        print(f"emcon-inspect: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
