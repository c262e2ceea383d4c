"""Shared fixtures for integration tests: loopback Zenoh router and client sessions.

* ``zenoh_router_session``: a router-mode Python session listening on
  ``tcp/127.0.0.1:<free port>`` (in this process), yields ``(session, endpoint)``, closed in
  teardown; ``zenoh_router``: the same router, its endpoint string only.
* ``zenoh_client``: a factory ``zenoh_client(endpoint=None) -> zenoh.Session`` opening client
  sessions (default: the ``zenoh_router`` endpoint); every session is closed in teardown.
* ``wait_until(predicate, timeout_s)``: poll helper returning the predicate's last value.
* ``table9_fleet``: ten simulated vehicles at Table 9's start, their MAVLink TCP servers
  started on free ports, closed in teardown.
* ``vehicle``: FY03's simulated vehicle in GUIDED, armed, and its MAVLink TCP server
  (:func:`tests.support.companion_rig.start_vehicle`), closed in teardown.
* ``companion_process(*args)``: start ``python -m companion.cli *args`` as a child process
  (stderr JSON lines in a file: ``.events()``), stopped with SIGTERM (then kill) in teardown.

Child processes (daemons) connect to the router endpoint with ``--zenoh-connect``.
"""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from protocol import zenoh_session
from simhost.planner import table9_xy
from simhost.vehicle import Fleet, SimVehicle, VehicleServer
from tests.support.companion_rig import start_vehicle
from tests.support.ports import free_base_port, free_port


@pytest.fixture
def zenoh_router_session() -> Iterator[tuple[zenoh.Session, str]]:
    endpoint = zenoh_session.tcp_endpoint(free_port())
    session = zenoh_session.open_router(endpoint)
    try:
        yield session, endpoint
    finally:
        session.close()


@pytest.fixture
def zenoh_router(zenoh_router_session: tuple[zenoh.Session, str]) -> str:
    return zenoh_router_session[1]


@pytest.fixture
def table9_fleet() -> Iterator[Fleet]:
    with Fleet(table9_xy(), base_port=free_base_port(10)) as fleet:
        yield fleet


@pytest.fixture
def vehicle() -> Iterator[tuple[SimVehicle, VehicleServer]]:
    v, srv = start_vehicle()
    try:
        yield v, srv
    finally:
        srv.close()


@pytest.fixture
def zenoh_client(zenoh_router: str) -> Iterator[Callable[..., zenoh.Session]]:
    opened: list[zenoh.Session] = []

    def make(endpoint: str | None = None) -> zenoh.Session:
        s = zenoh_session.open_client(endpoint or zenoh_router)
        opened.append(s)
        return s

    try:
        yield make
    finally:
        for s in reversed(opened):
            s.close()


def _wait_until(
    predicate: Callable[[], Any], timeout_s: float = 5.0, period_s: float = 0.01
) -> Any:
    deadline = time.monotonic() + timeout_s
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(period_s)
        value = predicate()
    return value


@pytest.fixture
def wait_until() -> Callable[..., Any]:
    return _wait_until


class CompanionProcess:
    """A running ``emcon-companion`` child process; stderr (JSON lines) goes to ``log_path``."""

    def __init__(self, proc: subprocess.Popen[bytes], log_path: Path) -> None:
        self.proc = proc
        self.log_path = log_path

    def events(self) -> list[dict[str, Any]]:
        out = []
        for line in self.log_path.read_text(errors="replace").splitlines():
            with contextlib.suppress(ValueError):
                out.append(json.loads(line))
        return out

    def stop(self, timeout_s: float = 3.0) -> int:
        """SIGTERM and wait; returns the exit code (kills after ``timeout_s``)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


@pytest.fixture
def companion_process(tmp_path: Path) -> Iterator[Callable[..., CompanionProcess]]:
    """Factory ``companion_process(*args) -> CompanionProcess`` running
    ``python -m companion.cli *args`` (e.g. ``--uav 3 --mavlink tcp:... --zenoh-connect ...
    --run r``); every process is stopped (SIGTERM, then kill) in teardown."""
    started: list[CompanionProcess] = []

    def start(*args: str) -> CompanionProcess:
        log_path = tmp_path / f"companion-{len(started)}.jsonl"
        log = log_path.open("wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "companion.cli", *args],
            stdout=subprocess.DEVNULL,
            stderr=log,
            start_new_session=True,
        )
        log.close()
        cp = CompanionProcess(proc, log_path)
        started.append(cp)
        return cp

    try:
        yield start
    finally:
        for cp in started:
            cp.stop()
