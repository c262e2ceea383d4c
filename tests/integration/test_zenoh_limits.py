"""The embedded router with as many clients as a 60-drone mission (one per companion, plus the
simhost's): every client connects, each receives what is put on its own key and the router sees
each one's put; the zenoh defaults that bound this (sessions, pending handshakes) leave room for
MAX_DRONES companions."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
import zenoh

from protocol import zenoh_session
from protocol.ids import MAX_DRONES
from tests.support.ports import free_port

pytestmark = pytest.mark.integration

N_CLIENTS = 60


def test_router_defaults_leave_room_for_every_drone() -> None:
    cfg = zenoh_session.router_config(zenoh_session.tcp_endpoint(free_port()))
    assert int(cfg.get_json("transport/unicast/max_sessions")) >= MAX_DRONES + 2
    # simultaneous handshakes beyond this wait for the client's retry (0.2-1 s)
    assert int(cfg.get_json("transport/unicast/accept_pending")) >= 50


def test_sixty_clients_on_one_router(wait_until: Callable[..., Any]) -> None:
    endpoint = zenoh_session.tcp_endpoint(free_port())
    router = zenoh_session.open_router(endpoint)
    clients: list[zenoh.Session] = []
    subs = []
    got: dict[int, bytes] = {}
    from_clients: set[int] = set()
    lock = threading.Lock()
    try:

        def up(sample: zenoh.Sample) -> None:
            with lock:
                from_clients.add(int(str(sample.key_expr).rsplit("/", 1)[1]))

        rsub = router.declare_subscriber("t/up/*", up)
        with ThreadPoolExecutor(16) as pool:  # connect at once, as spawned companions do
            clients = list(
                pool.map(lambda _: zenoh_session.open_client(endpoint), range(N_CLIENTS))
            )
        for k, c in enumerate(clients):

            def on(sample: zenoh.Sample, k: int = k) -> None:
                with lock:
                    got[k] = sample.payload.to_bytes()

            subs.append(c.declare_subscriber(f"t/down/{k}", on))
        pubs = {k: router.declare_publisher(f"t/down/{k}") for k in range(N_CLIENTS)}
        assert wait_until(lambda: all(p.matching_status.matching for p in pubs.values()), 20.0)
        for k, p in pubs.items():
            p.put(f"hello {k}".encode())
        for k, c in enumerate(clients):
            c.put(f"t/up/{k}", b"up")
        assert wait_until(lambda: len(got) == N_CLIENTS and len(from_clients) == N_CLIENTS, 20.0)
        assert got == {k: f"hello {k}".encode() for k in range(N_CLIENTS)}
        for p in pubs.values():
            p.undeclare()
        rsub.undeclare()
    finally:
        for s in subs:
            s.undeclare()
        for c in clients:
            c.close()
        router.close()
