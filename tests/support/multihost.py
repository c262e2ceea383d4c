"""A ``--no-spawn`` mission on namespaced hosts (:mod:`tests.support.netns`): the simhost and the
delaying relay (:mod:`tests.support.delay_relay`) in the simhost namespace, one companion per
companion namespace, each started from the mission's ``companions.json`` with its own view of
the simhost (the bridge address). Used by ``tests/simulation/test_multihost_netns.py`` and
``benchmarks/netns_mission.py``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

from tests.support import netns

ROOT = Path(__file__).resolve().parents[2]
ZENOH_PORT = 17447  # inside the run's own simhost namespace: nothing else listens there
BASE_PORT = 25760


class MultihostError(RuntimeError):
    """The namespaced mission did not run to its end (the logs' tails are in the message)."""


class Processes:
    """Child processes started here, ended (SIGTERM, then SIGKILL after 5 s) by pid."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []
        self.logs: list[IO[bytes]] = []

    def start(self, cmd: list[str], log: Path, **kw: Any) -> subprocess.Popen[bytes]:
        fh = log.open("wb")
        self.logs.append(fh)
        p = subprocess.Popen(cmd, stdout=kw.pop("stdout", fh), stderr=fh, cwd=ROOT, **kw)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)
        for fh in self.logs:
            fh.close()


def _tail(path: Path, chars: int = 3000) -> str:
    return path.read_text(errors="replace")[-chars:] if path.exists() else "(no log)"


def run_namespaced_mission(
    hosts: netns.Hosts,
    out: Path,
    *,
    delay_ms: float,
    rounds: int = 10,
    seed: int = 3,
    extra: tuple[str, ...] = (),
    timeout_s: float = 240.0,
) -> dict[str, Any]:
    """Run it; the mission's report with ``_relay`` (the relay's counters) and ``_dropped``
    (packets the loss rules dropped, per companion namespace) added."""
    n = hosts.n_companions
    out.mkdir(parents=True, exist_ok=True)
    sim = hosts.exec_prefix(hosts.simhost)
    ip = netns.SIMHOST_IP
    procs = Processes()
    try:
        routes = [f"{ip}:{ZENOH_PORT}=127.0.0.1:{ZENOH_PORT}"] + [
            f"{ip}:{BASE_PORT + 10 * k}=127.0.0.1:{BASE_PORT + 10 * k}" for k in range(n)
        ]
        relay_cmd = [sys.executable, "-m", "tests.support.delay_relay", "--delay-ms"]
        relay = procs.start(
            [*sim, *relay_cmd, str(delay_ms), *routes], out / "relay.log", stdout=subprocess.PIPE
        )
        assert relay.stdout is not None
        if relay.stdout.readline().strip() != b"ready":
            raise MultihostError(f"relay did not start: {_tail(out / 'relay.log')}")
        mission_args = [
            *("--formation", f"circle:{n}:100", "--rounds", str(rounds), "--seed", str(seed)),
            *("--zenoh-listen", f"tcp/127.0.0.1:{ZENOH_PORT}", "--base-port", str(BASE_PORT)),
            *("--out", str(out / "mission"), "--companion-timeout-s", "90", *extra),
        ]
        mission_cmd = [sys.executable, "-m", "simhost.cli", "mission", "--no-spawn", "--quiet"]
        mission = procs.start([*sim, *mission_cmd, *mission_args], out / "mission.log")
        spec = out / "mission" / "companions.json"
        deadline = time.monotonic() + 60.0
        while not spec.exists():
            if mission.poll() is not None or time.monotonic() > deadline:
                raise MultihostError(f"no companions.json: {_tail(out / 'mission.log')}")
            time.sleep(0.1)
        companions = json.loads(spec.read_text())["companions"]
        if sorted(companions, key=int) != [str(k) for k in range(n)]:
            raise MultihostError(f"companions.json names {sorted(companions)}")
        for k in range(n):
            c = companions[str(k)]
            port = int(c["mavlink"].rsplit(":", 1)[1])  # the simhost's own view: 127.0.0.1
            zport = int(c["zenoh_connect"].rsplit(":", 1)[1])
            here = ["--mavlink", f"tcp:{ip}:{port}", "--zenoh-connect", f"tcp/{ip}:{zport}"]
            on_host = hosts.exec_prefix(hosts.companion(k))
            companion_cmd = [sys.executable, "-m", "companion.cli", *c["args"], *here]
            procs.start([*on_host, *companion_cmd], out / f"companion-{k}.log")
        try:
            rc = mission.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            rc = None
        if rc != 0:
            raise MultihostError(f"mission exit {rc}: {_tail(out / 'mission.log')}")
        dropped = hosts.dropped()
    finally:
        procs.close()
    rep: dict[str, Any] = json.loads((out / "mission" / "report.json").read_text())
    lines = (out / "relay.log").read_text().splitlines()
    rep["_relay"] = next((json.loads(ln) for ln in lines if ln.startswith("{")), {})
    rep["_dropped"] = dropped
    return rep
