"""Zenoh usrpwd + ACL of a mission, with a real router and real clients on loopback.

The router opens ``router.json5`` written by :func:`secure_mission_configs`; every client opens
its own ``*.json5`` file. Negative checks are ordered, not timed: the forbidden message is sent
first, then an allowed marker on the same path; once the marker arrived, the forbidden one would
have arrived too.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from protocol import keys
from protocol.zenoh_security import (
    ALL_MESSAGES,
    SIMHOST_USER,
    Credentials,
    InvalidSecuritySetting,
    SecureConfigs,
    access_control,
    client_config,
    companion_user,
    secure_mission_configs,
    to_json5,
)
from tests.support.ports import free_port

pytestmark = pytest.mark.integration

RUN = "sectest"
N_UAVS = 6
TIMEOUT_S = 5.0


class Inbox:
    """Thread-safe record of (key, payload, kind) delivered to a callback."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[tuple[str, bytes, str]] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes(), str(sample.kind)))

    def keys(self) -> list[str]:
        with self._lock:
            return [k for k, _, _ in self.items]

    def wait_for(self, key: str, timeout_s: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if key in self.keys():
                return True
            time.sleep(0.005)
        return False


def _wait(predicate: Callable[[], Any], timeout_s: float = TIMEOUT_S) -> Any:
    deadline = time.monotonic() + timeout_s
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(0.005)
        value = predicate()
    return value


def _open(path: Path) -> zenoh.Session:
    return zenoh.open(zenoh.Config.from_file(str(path)))


@dataclass
class Mission:
    configs: SecureConfigs
    simhost: zenoh.Session
    uav: dict[int, zenoh.Session]
    entities: list[Any] = field(default_factory=list)

    def keep(self, entity: Any) -> Any:
        self.entities.append(entity)
        return entity


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mission]:
    out = tmp_path_factory.mktemp("zenoh-sec")
    configs = secure_mission_configs(
        RUN, N_UAVS, out, listen_endpoint=f"tcp/127.0.0.1:{free_port()}"
    )
    opened: list[zenoh.Session] = []
    try:
        opened.append(_open(configs.router_config))
        simhost = _open(configs.simhost_client_config)
        opened.append(simhost)
        uav = {}
        for k in (3, 4):
            uav[k] = _open(configs.companion_configs[k])
            opened.append(uav[k])
        yield Mission(configs, simhost, uav)
    finally:
        for s in reversed(opened):
            s.close()


@pytest.fixture
def mission(secured: Mission) -> Iterator[Mission]:
    """The module's sessions; entities declared through ``keep`` are undeclared after the test."""
    try:
        yield secured
    finally:
        while secured.entities:
            secured.entities.pop().undeclare()


def _publisher_when_matched(session: zenoh.Session, key: str) -> zenoh.Publisher:
    pub = session.declare_publisher(key)
    assert _wait(lambda: pub.matching_status.matching), f"no subscriber ever matched {key}"
    return pub


def test_files_are_private_and_load(secured: Mission) -> None:
    c = secured.configs
    files = [c.router_config, c.simhost_client_config, c.dictionary_file]
    files += list(c.companion_configs.values())
    for path in files:
        assert path.stat().st_mode & 0o077 == 0, f"{path} readable by others"
    for path in files[:2] + files[3:]:
        zenoh.Config.from_file(str(path))  # raises on a config zenoh rejects
    lines = c.dictionary_file.read_text().splitlines()
    users = [line.split(":", 1)[0] for line in lines]
    assert users == [SIMHOST_USER, *(companion_user(k) for k in range(N_UAVS))]
    assert len({line.split(":", 1)[1] for line in lines}) == len(lines), "passwords repeat"
    assert sorted(c.companion_configs) == list(range(N_UAVS))
    acl = json.loads(c.router_config.read_text())["access_control"]
    assert acl["default_permission"] == "deny"
    assert all(set(r["messages"]) <= set(ALL_MESSAGES) for r in acl["rules"])


def test_companion_publishes_own_status_and_receives_own_bearings_and_round(
    mission: Mission,
) -> None:
    status = Inbox()
    mission.keep(mission.simhost.declare_subscriber(keys.status_selector(RUN), status))
    inbox = Inbox()
    mission.keep(mission.uav[3].declare_subscriber(keys.bearings_key(RUN, 3), inbox))
    mission.keep(mission.uav[3].declare_subscriber(keys.round_key(RUN), inbox))

    pub = mission.keep(_publisher_when_matched(mission.uav[3], keys.status_key(RUN, 3)))
    pub.put(b"status-3")
    assert status.wait_for(keys.status_key(RUN, 3))

    bearings = mission.keep(_publisher_when_matched(mission.simhost, keys.bearings_key(RUN, 3)))
    rounds = mission.keep(_publisher_when_matched(mission.simhost, keys.round_key(RUN)))
    bearings.put(b"bearings-3")
    rounds.put(b"round")
    assert inbox.wait_for(keys.bearings_key(RUN, 3))
    assert inbox.wait_for(keys.round_key(RUN))


def test_companion_cannot_publish_as_another(mission: Mission) -> None:
    seen = Inbox()
    mission.keep(mission.simhost.declare_subscriber(f"{keys.run_prefix(RUN)}/**", seen))
    forged = mission.keep(mission.uav[3].declare_publisher(keys.status_key(RUN, 4)))
    # the router announces the simhost's subscriber to companion 3 (declarations are allowed)...
    assert _wait(lambda: forged.matching_status.matching)
    own = mission.keep(_publisher_when_matched(mission.uav[3], keys.status_key(RUN, 3)))
    # "matching" may still be an earlier test's subscriber that the router has not forgotten
    # yet: the route to this one is proven by a marker heard (put again until it is)
    assert _wait(lambda: own.put(b"route-3") or "route-3" in _payloads(seen)), "no route"
    # ...but drops its puts on another drone's keys, whatever the API used
    forged.put(b"forged-4")
    mission.uav[3].put(keys.status_key(RUN, 4), b"forged-4")
    mission.uav[3].put(keys.bearings_key(RUN, 4), b"forged-bearings")
    mission.uav[3].put(keys.round_key(RUN), b"forged-round")
    # one session, one link, in order: once the marker put after them is heard, they would be too
    own.put(b"marker-3")
    assert _wait(lambda: "marker-3" in _payloads(seen))
    assert set(seen.keys()) == {keys.status_key(RUN, 3)}
    # positive control: the genuine companion 4 is heard on the same subscriber
    mission.keep(_publisher_when_matched(mission.uav[4], keys.status_key(RUN, 4))).put(b"real-4")
    assert seen.wait_for(keys.status_key(RUN, 4))
    assert [p for p in _payloads(seen) if p != "route-3"] == ["marker-3", "real-4"]


def _payloads(inbox: Inbox) -> list[str]:
    with inbox._lock:
        return [p.decode() for _, p, _ in inbox.items]


def test_companion_cannot_read_another_drones_bearings(mission: Mission) -> None:
    other, wildcard, own4 = Inbox(), Inbox(), Inbox()
    mission.keep(mission.uav[3].declare_subscriber(keys.bearings_key(RUN, 4), other))
    mission.keep(mission.uav[3].declare_subscriber(keys.bearings_selector(RUN), wildcard))
    mission.keep(mission.uav[3].declare_subscriber(f"{keys.run_prefix(RUN)}/**", wildcard))
    mission.keep(mission.uav[4].declare_subscriber(keys.bearings_key(RUN, 4), own4))
    mission.keep(mission.uav[3].declare_subscriber(keys.bearings_key(RUN, 3), wildcard))
    b4 = mission.keep(_publisher_when_matched(mission.simhost, keys.bearings_key(RUN, 4)))
    b3 = mission.keep(_publisher_when_matched(mission.simhost, keys.bearings_key(RUN, 3)))
    b4.put(b"for-4")
    b3.put(b"for-3")
    assert own4.wait_for(keys.bearings_key(RUN, 4)), "companion 4 did not get its bearings"
    assert wildcard.wait_for(keys.bearings_key(RUN, 3))
    assert other.items == []
    assert set(wildcard.keys()) == {keys.bearings_key(RUN, 3)}


def test_companion_cannot_query_another_drones_probe(mission: Mission) -> None:
    asked: list[str] = []

    def serve(query: zenoh.Query) -> None:
        asked.append(str(query.key_expr))
        query.reply(query.key_expr, b"reply")

    mission.keep(mission.simhost.declare_queryable(f"{keys.run_prefix(RUN)}/uav/*/probe", serve))

    def answers(k_session: int, k_key: int | str) -> list[str]:
        key = f"{keys.run_prefix(RUN)}/uav/{k_key}/probe"
        replies = mission.uav[k_session].get(key, timeout=1.0)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]

    # companion 3 can query its own probe (also proves the queryable is declared and routed)
    assert _wait(lambda: answers(3, 3)) == [keys.probe_key(RUN, 3)]
    assert answers(3, 4) == []
    assert answers(3, "*") == []
    assert answers(4, 4) == [keys.probe_key(RUN, 4)]
    assert keys.probe_key(RUN, 4) in asked
    assert asked.count(keys.probe_key(RUN, 4)) == 1, "companion 3's query reached the sensor"


def test_liveliness_tokens_only_for_own_key(mission: Mission) -> None:
    alive = Inbox()
    # history=True: without it a token reaching the router before this subscriber is never seen
    mission.keep(
        mission.simhost.liveliness().declare_subscriber(
            keys.alive_selector(RUN), alive, history=True
        )
    )
    forged = mission.uav[3].liveliness().declare_token(keys.alive_key(RUN, 4))
    own = mission.uav[3].liveliness().declare_token(keys.alive_key(RUN, 3))
    try:
        assert alive.wait_for(keys.alive_key(RUN, 3))

        def tokens() -> list[str]:
            got = mission.simhost.liveliness().get(keys.alive_selector(RUN), timeout=1.0)
            return [str(r.ok.key_expr) for r in got if r.ok is not None]

        # a get right after the subscriber's PUT can miss the token (6/150 tries): retry
        assert _wait(tokens) == [keys.alive_key(RUN, 3)]
    finally:
        forged.undeclare()
        own.undeclare()
    assert _wait(lambda: any("DELETE" in kind for _, _, kind in alive.items))
    assert set(alive.keys()) == {keys.alive_key(RUN, 3)}


@pytest.mark.parametrize(
    "credentials",
    [None, Credentials("uav3", "wrong-password"), Credentials("intruder", "whatever")],
    ids=["no-credentials", "wrong-password", "unknown-user"],
)
def test_unauthenticated_client_cannot_open(
    mission: Mission, credentials: Credentials | None
) -> None:
    seen = Inbox()
    mission.keep(mission.simhost.declare_subscriber(f"{keys.run_prefix(RUN)}/**", seen))
    cfg = client_config([mission.configs.connect_endpoint], Credentials("x", "y"))
    if credentials is None:
        del cfg["transport"]["auth"]
    else:
        cfg["transport"]["auth"]["usrpwd"] = {
            "user": credentials.user,
            "password": credentials.password,
        }
    started = time.monotonic()
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        session = zenoh.open(zenoh.Config.from_json5(to_json5(cfg)))
        session.close()
    assert time.monotonic() - started < 2.0
    assert seen.items == []


def test_wrong_password_with_infinite_connect_timeout_blocks_open(mission: Mission) -> None:
    """``connect/timeout_ms: -1`` retries a refused handshake forever: open never returns."""
    cfg = client_config(
        [mission.configs.connect_endpoint],
        Credentials("uav3", "wrong-password"),
        connect_timeout_ms=-1,
    )
    code = (
        "import sys, zenoh\n"
        "s = zenoh.open(zenoh.Config.from_json5(sys.argv[1]))\n"
        "print('opened', flush=True)\n"
        "s.close()\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, to_json5(cfg)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=2.0)
    finally:
        proc.kill()
        out, _ = proc.communicate(timeout=5.0)
    assert "opened" not in out


def test_bad_settings_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(InvalidSecuritySetting, match="run name"):
        secure_mission_configs("bad/run", 2, tmp_path)
    with pytest.raises(InvalidSecuritySetting, match="drone id"):
        secure_mission_configs(RUN, [1, -2], tmp_path)
    with pytest.raises(InvalidSecuritySetting, match="credentials"):
        secure_mission_configs(
            RUN, 2, tmp_path, credentials={"simhost": Credentials("simhost", "p")}
        )
    with pytest.raises(InvalidSecuritySetting, match="password"):
        Credentials("uav1", "has:colon")


# --------------------------------------------------------------------------- docs template

TEMPLATE = Path(__file__).resolve().parents[2] / "docs" / "zenoh" / "router-secure.json5"


def test_docs_template_is_a_valid_config_with_the_generated_acl() -> None:
    cfg = zenoh.Config.from_file(str(TEMPLATE))
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("transport/link/protocols")) == ["tls"]
    assert json.loads(cfg.get_json("transport/link/tls/enable_mtls")) is True
    acl = json.loads(cfg.get_json("access_control"))
    # zenoh fills unset subject fields (interfaces, zids, link_protocols) with null
    acl["subjects"] = [{k: v for k, v in sub.items() if v is not None} for sub in acl["subjects"]]
    assert acl == access_control("demo", range(3), require_cert_cn=True)


# --------------------------------------------------------------------------- TLS / mTLS


def _pki_module() -> Any:
    path = Path(__file__).resolve().parents[2] / "scripts" / "make_zenoh_credentials.py"
    spec = importlib.util.spec_from_file_location("make_zenoh_credentials", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")
def test_mutual_tls_link_with_cert_bound_acl(tmp_path: Path) -> None:
    pki_tool = _pki_module()
    users = [SIMHOST_USER, *(companion_user(k) for k in range(N_UAVS))]
    pki = pki_tool.make_test_pki(tmp_path / "pki", users)
    configs = secure_mission_configs(
        RUN,
        N_UAVS,
        tmp_path / "cfg",
        listen_endpoint=f"tls/127.0.0.1:{free_port()}",
        router_tls=pki["router"],
        client_tls={u: pki[u] for u in users},
    )
    opened: list[zenoh.Session] = []
    try:
        opened.append(_open(configs.router_config))
        simhost = _open(configs.simhost_client_config)
        opened.append(simhost)
        uav3 = _open(configs.companion_configs[3])
        opened.append(uav3)
        seen = Inbox()
        simhost.declare_subscriber(keys.status_selector(RUN), seen)
        _publisher_when_matched(uav3, keys.status_key(RUN, 3)).put(b"over-tls")
        assert seen.wait_for(keys.status_key(RUN, 3))

        def refused(cfg: dict[str, Any]) -> bool:
            try:
                opened.append(zenoh.open(zenoh.Config.from_json5(to_json5(cfg))))
            except zenoh.ZError:
                return True
            return False

        good = json.loads(configs.companion_configs[3].read_text())
        plain = json.loads(to_json5(good))
        plain["connect"]["endpoints"] = [configs.connect_endpoint.replace("tls/", "tcp/")]
        del plain["transport"]["link"]
        assert refused(plain), "plain TCP accepted on the TLS port"
        no_cert = json.loads(to_json5(good))
        del no_cert["transport"]["link"]["tls"]["connect_certificate"]
        del no_cert["transport"]["link"]["tls"]["connect_private_key"]
        assert refused(no_cert), "client without certificate accepted under mTLS"

        # uav4's password with uav3's certificate: the link opens but matches no ACL subject
        swapped = json.loads(to_json5(good))
        creds4 = configs.credentials[companion_user(4)]
        swapped["transport"]["auth"]["usrpwd"] = {"user": creds4.user, "password": creds4.password}
        assert not refused(swapped)
        imposter = opened[-1]
        imposter.put(keys.status_key(RUN, 4), b"cn-mismatch")
        imposter.put(keys.status_key(RUN, 3), b"cn-mismatch")
        uav3.put(keys.status_key(RUN, 3), b"marker")
        assert _wait(lambda: [p for _, p, _ in seen.items].count(b"marker") == 1)
        assert b"cn-mismatch" not in [p for _, p, _ in seen.items]
    finally:
        for s in reversed(opened):
            s.close()
