"""Shared fixtures for integration tests: loopback Zenoh router and client sessions.

* ``zenoh_router``: a router-mode Python session listening on ``tcp/127.0.0.1:<free port>``
  (in this process), yields its endpoint string, closed in teardown.
* ``zenoh_client``: a factory ``zenoh_client(endpoint=None) -> zenoh.Session`` opening client
  sessions (default: the ``zenoh_router`` endpoint); every session is closed in teardown.
* ``wait_until(predicate, timeout_s)``: poll helper returning the predicate's last value.

Child processes (daemons) connect to the router endpoint with ``--zenoh-connect``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from protocol import zenoh_session
from tests.support.ports import free_port


@pytest.fixture
def zenoh_router() -> Iterator[str]:
    endpoint = zenoh_session.tcp_endpoint(free_port())
    session = zenoh_session.open_router(endpoint)
    try:
        yield endpoint
    finally:
        session.close()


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
