"""Zenoh user/password authentication and access control for one mission run.

Pure builders (no zenoh import): they return plain dicts that are valid Zenoh 1.x configs, and
:func:`secure_mission_configs` writes them as JSON5 files that ``zenoh.Config.from_file`` reads.

Who may do what (default deny, enforced by the router, i.e. the node that opens
:func:`router_config`):

- companion ``k`` (user ``uav<k>``): publish ``emcon/<run>/uav/<k>/status``; declare the liveliness
  token ``emcon/<run>/alive/uav/<k>``; subscribe to ``emcon/<run>/uav/<k>/bearings`` and
  ``emcon/<run>/round``; query ``emcon/<run>/uav/<k>/probe``. Nothing else.
- the simhost (user ``simhost``; conductor and sensor): publish the round and every bearings key,
  serve every probe queryable, subscribe to anything of the run, watch and query the liveliness
  tokens of the run.

In a silent mission (``timing="slotted"``, docs/protocol.md "Timings") a companion may publish
nothing but its onboard status (``emcon/<run>/uav/<k>/onboard/status``) and query nothing but its
own sensor (``emcon/<run>/uav/<k>/onboard/probe``); it subscribes to its sensor's bearings and
to the one pre-mission brief (``emcon/<run>/mission``); no liveliness token, no round, no radio
status. The simhost publishes the brief and every onboard bearings key and serves every onboard
probe.

Facts measured with eclipse-zenoh 1.10.2 that shape the rules (docs/security.md):

- Egress *declarations* are filtered by inclusion: a subscriber the simhost declares on
  ``emcon/<run>/uav/*/status`` only reaches companion k if a rule for k allows
  ``declare_subscriber`` egress on a key expression that includes ``uav/*/status``. Without it the
  companion's declared publisher never matches and drops every put (``session.put`` still works).
  So each subject gets egress ``declare_subscriber`` / ``declare_queryable`` on ``emcon/<run>/**``
  (routing metadata only; data stays filtered by the put/query/reply rules).
- Data received by a subscriber needs both the ingress ``declare_subscriber`` and the egress
  ``put`` rule; a query needs ingress ``query`` (asker), egress ``query`` (queryable), ingress
  ``reply`` (queryable) and egress ``reply`` (asker). Liveliness needs ``liveliness_token``
  ingress (owner) and egress (watcher) plus ``declare_liveliness_subscriber`` /
  ``liveliness_query`` ingress for the watcher.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import keys

SIMHOST_USER = "simhost"
"""User name of the simhost (conductor + sensor) client."""

ALL_MESSAGES: tuple[str, ...] = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
"""Every message type a Zenoh 1.x ACL rule can name."""

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")
_SECRET = re.compile(r"^[A-Za-z0-9_\-]+$")


class InvalidSecuritySetting(ValueError):
    """A run name, drone id, credential or endpoint that cannot go into a secure config."""

    def __init__(self, what: str, value: object, why: str) -> None:
        self.what = what
        self.value = value
        super().__init__(f"invalid {what} {value!r}: {why}")


@dataclass(frozen=True)
class Credentials:
    """One Zenoh usrpwd identity (user names and passwords: ``[A-Za-z0-9_-]+``)."""

    user: str
    password: str = field(repr=False)

    def __post_init__(self) -> None:
        if not _SECRET.match(self.user):
            raise InvalidSecuritySetting("user name", self.user, "use [A-Za-z0-9_-] only")
        if not _SECRET.match(self.password):
            raise InvalidSecuritySetting(
                "password", f"<{len(self.password)} chars>", "use [A-Za-z0-9_-] only, non-empty"
            )


@dataclass(frozen=True)
class TlsFiles:
    """PEM files of one node. ``cert``/``key`` may be None for a client without mTLS."""

    ca_cert: Path
    cert: Path | None = None
    key: Path | None = None


@dataclass(frozen=True)
class SecureConfigs:
    """Files written by :func:`secure_mission_configs`."""

    out_dir: Path
    router_config: Path
    simhost_client_config: Path
    companion_configs: dict[int, Path]
    dictionary_file: Path
    connect_endpoint: str
    credentials: Mapping[str, Credentials] = field(repr=False)


# --------------------------------------------------------------------------- keys


def _check_run(run: str) -> str:
    try:
        return keys.check_run(run)
    except ValueError as exc:
        raise InvalidSecuritySetting("run name", run, str(exc)) from exc


def _check_ids(uav_ids: Iterable[int]) -> tuple[int, ...]:
    ids = tuple(uav_ids)
    for k in ids:
        try:
            keys.check_uav(k)
        except ValueError as exc:
            raise InvalidSecuritySetting("drone id", k, str(exc)) from exc
    if len(set(ids)) != len(ids):
        raise InvalidSecuritySetting("drone ids", ids, "must be unique")
    if not ids:
        raise InvalidSecuritySetting("drone ids", ids, "need at least one companion")
    return tuple(sorted(ids))


def run_prefix(run: str) -> str:
    return keys.run_prefix(_check_run(run))


def companion_user(k: int) -> str:
    """User name of companion ``k``."""
    _check_ids([k])
    return f"uav{k}"


# --------------------------------------------------------------------------- ACL


def _rule(rule_id: str, flow: str, messages: Sequence[str], key_exprs: Sequence[str]) -> dict:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": list(messages),
        "key_exprs": list(key_exprs),
    }


TIMINGS = ("announced", "slotted")


def _check_timing(timing: str) -> str:
    if timing not in TIMINGS:
        raise InvalidSecuritySetting("timing", timing, f"use one of {TIMINGS}")
    return timing


def companion_rules(run: str, k: int, timing: str = "announced") -> list[dict[str, Any]]:
    """ACL rules of companion ``k`` (ids ``uav<k>-...``)."""
    user = companion_user(k)
    run_prefix(run)
    everything = f"{run_prefix(run)}/**"
    if _check_timing(timing) == "slotted":
        return _silent_companion_rules(run, k, user, everything)
    return [
        _rule(f"{user}-publish-status", "ingress", ["put"], [keys.status_key(run, k)]),
        _rule(f"{user}-alive-token", "ingress", ["liveliness_token"], [keys.alive_key(run, k)]),
        _rule(
            f"{user}-subscribe",
            "ingress",
            ["declare_subscriber"],
            [keys.bearings_key(run, k), keys.round_key(run)],
        ),
        _rule(
            f"{user}-receive", "egress", ["put"], [keys.bearings_key(run, k), keys.round_key(run)]
        ),
        _rule(f"{user}-query-probe", "ingress", ["query"], [keys.probe_key(run, k)]),
        _rule(f"{user}-probe-reply", "egress", ["reply"], [keys.probe_key(run, k)]),
        # Declarations only (publisher/querier matching), see the module docstring.
        _rule(
            f"{user}-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def _silent_companion_rules(run: str, k: int, user: str, everything: str) -> list[dict[str, Any]]:
    """A silent companion: onboard status out, onboard probes, its sensor and the brief in."""
    return [
        _rule(f"{user}-publish-status", "ingress", ["put"], [keys.onboard_status_key(run, k)]),
        _rule(
            f"{user}-subscribe",
            "ingress",
            ["declare_subscriber"],
            [keys.onboard_bearings_key(run, k), keys.mission_key(run)],
        ),
        _rule(
            f"{user}-receive",
            "egress",
            ["put"],
            [keys.onboard_bearings_key(run, k), keys.mission_key(run)],
        ),
        _rule(f"{user}-query-probe", "ingress", ["query"], [keys.onboard_probe_key(run, k)]),
        _rule(f"{user}-probe-reply", "egress", ["reply"], [keys.onboard_probe_key(run, k)]),
        _rule(
            f"{user}-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def simhost_rules(run: str, timing: str = "announced") -> list[dict[str, Any]]:
    """ACL rules of the simhost client (conductor + sensor), ids ``simhost-...``."""
    everything = f"{run_prefix(run)}/**"
    probes = f"{run_prefix(run)}/uav/*/probe"
    alive = f"{run_prefix(run)}/alive/**"
    if _check_timing(timing) == "slotted":
        onboard_probes = f"{run_prefix(run)}/uav/*/{keys.ONBOARD}/probe"
        return [
            _rule(
                "simhost-publish",
                "ingress",
                ["put"],
                [keys.mission_key(run), f"{run_prefix(run)}/uav/*/{keys.ONBOARD}/bearings"],
            ),
            _rule("simhost-subscribe", "ingress", ["declare_subscriber"], [everything]),
            _rule("simhost-receive", "egress", ["put"], [everything]),
            _rule(
                "simhost-serve-probe", "ingress", ["declare_queryable", "reply"], [onboard_probes]
            ),
            _rule("simhost-probe-query", "egress", ["query"], [onboard_probes]),
            _rule(
                "simhost-see-declarations",
                "egress",
                ["declare_subscriber", "declare_queryable"],
                [everything],
            ),
        ]
    return [
        _rule(
            "simhost-publish",
            "ingress",
            ["put"],
            [keys.round_key(run), keys.bearings_selector(run)],
        ),
        _rule("simhost-subscribe", "ingress", ["declare_subscriber"], [everything]),
        _rule("simhost-receive", "egress", ["put"], [everything]),
        _rule("simhost-serve-probe", "ingress", ["declare_queryable", "reply"], [probes]),
        _rule("simhost-probe-query", "egress", ["query"], [probes]),
        _rule(
            "simhost-watch-alive",
            "ingress",
            ["declare_liveliness_subscriber", "liveliness_query"],
            [alive],
        ),
        _rule("simhost-alive-tokens", "egress", ["liveliness_token"], [alive]),
        _rule(
            "simhost-see-declarations",
            "egress",
            ["declare_subscriber", "declare_queryable"],
            [everything],
        ),
    ]


def _subject(user: str, cert_cn: bool) -> dict[str, Any]:
    subject: dict[str, Any] = {"id": user, "usernames": [user]}
    if cert_cn:
        subject["cert_common_names"] = [user]
    return subject


def access_control(
    run: str,
    uav_ids: Iterable[int],
    *,
    require_cert_cn: bool = False,
    timing: str = "announced",
) -> dict[str, Any]:
    """The ``access_control`` block: default deny, one subject and policy per user.

    ``require_cert_cn`` (mTLS) makes each subject match only a link whose client certificate
    CN equals the user name *and* whose usrpwd user is that name.
    """
    ids = _check_ids(uav_ids)
    rules = simhost_rules(run, timing)
    subjects: list[dict[str, Any]] = [_subject(SIMHOST_USER, require_cert_cn)]
    policies: list[dict[str, Any]] = [
        {
            "id": f"{SIMHOST_USER}-policy",
            "rules": [r["id"] for r in rules],
            "subjects": [SIMHOST_USER],
        }
    ]
    for k in ids:
        user = companion_user(k)
        own = companion_rules(run, k, timing)
        rules += own
        subjects.append(_subject(user, require_cert_cn))
        policies.append(
            {"id": f"{user}-policy", "rules": [r["id"] for r in own], "subjects": [user]}
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


# --------------------------------------------------------------------------- credentials


def mission_users(uav_ids: Iterable[int]) -> tuple[str, ...]:
    return (SIMHOST_USER, *(companion_user(k) for k in _check_ids(uav_ids)))


def make_credentials(uav_ids: Iterable[int], *, nbytes: int = 24) -> dict[str, Credentials]:
    """Fresh random passwords (``secrets.token_urlsafe``) for the simhost and every companion."""
    if nbytes < 16:
        raise InvalidSecuritySetting("password length", nbytes, "need at least 16 random bytes")
    return {u: Credentials(u, secrets.token_urlsafe(nbytes)) for u in mission_users(uav_ids)}


def dictionary_text(credentials: Mapping[str, Credentials] | Iterable[Credentials]) -> str:
    """The router's usrpwd dictionary: one ``user:password`` line each."""
    creds = credentials.values() if isinstance(credentials, Mapping) else credentials
    return "".join(f"{c.user}:{c.password}\n" for c in creds)


def _write_private(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.chmod(path, 0o600)
    return path


def write_dictionary_file(
    path: Path, credentials: Mapping[str, Credentials] | Iterable[Credentials]
) -> Path:
    """Write the dictionary file with mode 0600 and return its path."""
    return _write_private(Path(path), dictionary_text(credentials))


# --------------------------------------------------------------------------- configs


def _check_endpoint(endpoint: str) -> str:
    if not isinstance(endpoint, str) or not re.match(
        r"^(tcp|tls|quic|unixsock-stream)/\S+$", endpoint
    ):
        raise InvalidSecuritySetting(
            "endpoint", endpoint, "expected tcp/HOST:PORT, tls/HOST:PORT or unixsock-stream/PATH"
        )
    return endpoint


def _tls_block(tls: TlsFiles, *, side: str, mtls: bool) -> dict[str, Any]:
    block: dict[str, Any] = {"root_ca_certificate": str(tls.ca_cert)}
    if tls.cert is not None and tls.key is not None:
        block[f"{side}_certificate"] = str(tls.cert)
        block[f"{side}_private_key"] = str(tls.key)
    elif side == "listen" or mtls:
        raise InvalidSecuritySetting("TLS files", tls, f"{side} side needs cert and key")
    block["enable_mtls"] = mtls
    block["verify_name_on_connect"] = True
    block["close_link_on_expiration"] = True
    return block


def router_config(
    run: str,
    uav_ids: Iterable[int],
    *,
    dictionary_file: Path,
    listen_endpoints: Sequence[str],
    tls: TlsFiles | None = None,
    mtls: bool = False,
    timing: str = "announced",
) -> dict[str, Any]:
    """Router config: listens, requires usrpwd, default-deny ACL for ``run`` (``timing``: the
    announced or the silent mission's rules).

    With ``tls`` every listen endpoint must be ``tls/...`` and ``transport/link/protocols`` is
    restricted to ``["tls"]``; ``mtls`` also requires client certificates and binds each ACL
    subject to the certificate CN (= user name) as well as to the password.
    """
    endpoints = [_check_endpoint(e) for e in listen_endpoints]
    if not endpoints:
        raise InvalidSecuritySetting("listen endpoints", listen_endpoints, "need at least one")
    transport: dict[str, Any] = {"auth": {"usrpwd": {"dictionary_file": str(dictionary_file)}}}
    if tls is not None:
        bad = [e for e in endpoints if not e.startswith("tls/")]
        if bad:
            raise InvalidSecuritySetting("listen endpoints", bad, "TLS router listens on tls/ only")
        transport["link"] = {"protocols": ["tls"], "tls": _tls_block(tls, side="listen", mtls=mtls)}
    return {
        "mode": "router",
        "listen": {"endpoints": endpoints},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
        "transport": transport,
        "access_control": access_control(
            run, uav_ids, require_cert_cn=mtls and tls is not None, timing=timing
        ),
    }


def client_config(
    connect_endpoints: Sequence[str],
    credentials: Credentials,
    *,
    tls: TlsFiles | None = None,
    mtls: bool = False,
    connect_timeout_ms: int | None = None,
) -> dict[str, Any]:
    """Client config for one user. Reconnects every 0.2-1 s after a router restart.

    ``connect_timeout_ms=-1`` makes ``zenoh.open`` wait for the router forever (also when the
    password is wrong: a refused handshake is retried, see docs/security.md).
    """
    endpoints = [_check_endpoint(e) for e in connect_endpoints]
    if not endpoints:
        raise InvalidSecuritySetting("connect endpoints", connect_endpoints, "need at least one")
    connect: dict[str, Any] = {
        "endpoints": endpoints,
        "retry": {"period_init_ms": 200, "period_max_ms": 1000},
    }
    if connect_timeout_ms is not None:
        connect["timeout_ms"] = int(connect_timeout_ms)
    transport: dict[str, Any] = {
        "auth": {"usrpwd": {"user": credentials.user, "password": credentials.password}}
    }
    if tls is not None:
        transport["link"] = {"tls": _tls_block(tls, side="connect", mtls=mtls)}
    return {
        "mode": "client",
        "connect": connect,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": transport,
    }


def to_json5(config: Mapping[str, Any]) -> str:
    """JSON text (valid JSON5) of a config, for files or ``Config.from_json5``."""
    return json.dumps(config, indent=2, sort_keys=False) + "\n"


def secure_mission_configs(
    run: str,
    n_uavs: int | Iterable[int],
    out_dir: Path,
    *,
    listen_endpoint: str = "tcp/127.0.0.1:7447",
    connect_endpoint: str | None = None,
    credentials: Mapping[str, Credentials] | None = None,
    tls_ca: Path | None = None,
    router_tls: TlsFiles | None = None,
    client_tls: Mapping[str, TlsFiles] | None = None,
    timing: str = "announced",
) -> SecureConfigs:
    """Write everything a secured mission needs into ``out_dir`` (created, files mode 0600).

    ``n_uavs`` is a count (companions ``0..n-1``) or the companion ids. Files: ``users.txt``
    (dictionary), ``router.json5`` (a standalone router, or the simhost's own session when it is
    the router: its local entities are not subject to the ACL), ``simhost-client.json5``,
    ``companion-<k>.json5``. ``connect_endpoint`` defaults to ``listen_endpoint`` (use the router's
    reachable address for several hosts). With ``router_tls`` (server cert) the router listens on
    TLS and clients verify it with ``tls_ca`` (default ``router_tls.ca_cert``). With
    ``client_tls`` (user name -> that user's cert and key, CN = user name) as well, the link is
    mutual TLS and the ACL subjects require both the password and the certificate CN.
    """
    ids = _check_ids(range(n_uavs) if isinstance(n_uavs, int) else n_uavs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    creds = dict(credentials) if credentials is not None else make_credentials(ids)
    missing = [u for u in mission_users(ids) if u not in creds]
    if missing:
        raise InvalidSecuritySetting("credentials", sorted(creds), f"missing users {missing}")
    mtls = client_tls is not None
    if mtls:
        if router_tls is None:
            raise InvalidSecuritySetting("client_tls", sorted(client_tls), "mTLS needs router_tls")
        lacking = [u for u in mission_users(ids) if u not in client_tls]
        if lacking:
            raise InvalidSecuritySetting("client_tls", sorted(client_tls), f"no cert for {lacking}")
    dictionary = write_dictionary_file(out / "users.txt", creds)
    router = router_config(
        run,
        ids,
        dictionary_file=dictionary,
        listen_endpoints=[listen_endpoint],
        tls=router_tls,
        mtls=mtls,
        timing=timing,
    )
    router_path = _write_private(out / "router.json5", to_json5(router))
    endpoint = _check_endpoint(connect_endpoint or listen_endpoint)
    ca: Path | None = tls_ca
    if ca is None and router_tls is not None:
        ca = router_tls.ca_cert

    def write_client(name: str, user: str) -> Path:
        tls = None
        if ca is not None:
            own = client_tls[user] if client_tls is not None else None
            tls = TlsFiles(ca_cert=Path(ca), cert=own and own.cert, key=own and own.key)
        cfg = client_config([endpoint], creds[user], tls=tls, mtls=mtls)
        return _write_private(out / f"{name}.json5", to_json5(cfg))

    simhost_path = write_client("simhost-client", SIMHOST_USER)
    companions = {k: write_client(f"companion-{k}", companion_user(k)) for k in ids}
    return SecureConfigs(
        out_dir=out,
        router_config=router_path,
        simhost_client_config=simhost_path,
        companion_configs=companions,
        dictionary_file=dictionary,
        connect_endpoint=endpoint,
        credentials=creds,
    )
