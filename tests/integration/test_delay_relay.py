"""The delaying TCP relay of the multi-host test (tests/support/delay_relay.py), on loopback:
bytes arrive complete and in order, each direction at least the configured delay late, a
half-close is passed on, and the counters it prints on SIGTERM add up."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.support.ports import free_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
DELAY_MS = 40.0


def _echo_server(sock: socket.socket) -> None:
    conn, _ = sock.accept()
    with conn:
        while data := conn.recv(65536):
            conn.sendall(data)
        conn.shutdown(socket.SHUT_WR)  # pass the half-close back


def test_relay_delays_each_direction_in_order(tmp_path: Path) -> None:
    srv = socket.create_server(("127.0.0.1", 0))
    target = srv.getsockname()[1]
    threading.Thread(target=_echo_server, args=(srv,), daemon=True).start()
    port = free_port()
    route = f"127.0.0.1:{port}=127.0.0.1:{target}"
    relay = subprocess.Popen(
        [sys.executable, "-m", "tests.support.delay_relay", "--delay-ms", str(DELAY_MS), route],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert relay.stdout is not None and relay.stdout.readline().strip() == b"ready"
        payload = b"".join(i.to_bytes(4, "big") for i in range(50_000))  # 200 kB, ordered
        with socket.create_connection(("127.0.0.1", port), timeout=10) as c:
            t0 = time.monotonic()
            c.sendall(b"ping")
            assert c.recv(4) == b"ping"
            rtt_s = time.monotonic() - t0
            c.sendall(payload)
            c.shutdown(socket.SHUT_WR)
            got = b""
            while chunk := c.recv(65536):  # EOF arrives after the data: half-close passed on
                got += chunk
        assert got == payload
        assert rtt_s >= 2 * DELAY_MS / 1e3  # one delay each way
    finally:
        relay.terminate()
        _, err = relay.communicate(timeout=10)
        srv.close()
    counts = json.loads(err.decode().strip().splitlines()[-1])
    assert counts["connections"] == 1
    assert counts["bytes_to_target"] == counts["bytes_to_client"] == len(payload) + 4
