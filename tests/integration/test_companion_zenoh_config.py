"""Zenoh session helpers: a config file for several hosts, client before router, liveliness."""

from __future__ import annotations

import json
import threading
import time

import pytest

from protocol import keys, zenoh_session
from tests.support.ports import free_port

pytestmark = pytest.mark.integration


def test_config_file_client_and_router(tmp_path) -> None:
    port = free_port()
    ep = zenoh_session.tcp_endpoint(port)
    router_file = tmp_path / "router.json5"
    router_file.write_text(
        "// router of a multi-host run\n"
        + json.dumps(
            {
                "mode": "router",
                "listen": {"endpoints": [ep]},
                "scouting": {"multicast": {"enabled": False}, "delay": 0},
            }
        )
    )
    client_file = tmp_path / "client.json5"
    client_file.write_text(json.dumps({"scouting": {"multicast": {"enabled": False}}}))
    # the client starts first and waits for its router (connect/timeout_ms -1, retry)
    box: dict[str, object] = {}
    t = threading.Thread(
        target=lambda: box.setdefault("s", zenoh_session.open_client(ep, config_file=client_file))
    )
    t.start()
    time.sleep(0.3)
    router = zenoh_session.open_session(zenoh_session.config_from_file(router_file))
    try:
        t.join(10)
        client = box["s"]
        other = zenoh_session.open_client(ep)
        seen = threading.Event()
        # history=True: the token may reach the router before this subscription does
        sub = other.liveliness().declare_subscriber(
            keys.alive_selector("cfg"), lambda s: seen.set(), history=True
        )
        token = client.liveliness().declare_token(keys.alive_key("cfg", 2))
        assert seen.wait(5)
        token.undeclare()
        sub.undeclare()
        other.close()
        client.close()
    finally:
        router.close()


def test_bad_config_files_are_named(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.json5"):
        zenoh_session.config_from_file(tmp_path / "nope.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(ValueError, match=r"bad\.json5"):
        zenoh_session.config_from_file(bad)
    with pytest.raises(ValueError, match="endpoint"):
        zenoh_session.client_config(["127.0.0.1:7447"])
    cfg = zenoh_session.client_config("tcp/127.0.0.1:7447")
    assert json.loads(cfg.get_json("connect/timeout_ms")) == -1
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("mode")) == "client"
