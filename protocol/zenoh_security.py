"""Zenoh user/password authentication and access control for one mission run.

Pure builders (no zenoh import): they return plain dicts that are valid Zenoh 1.x configs, and
:func:`secure_mission_configs` writes them as JSON5 files that ``zenoh.Config.from_file`` reads.

The access-control rules (who may do what) are built in :mod:`protocol.zenoh_acl`.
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

from protocol.zenoh_acl import (  # noqa: F401  (re-exported: one import for a secure config)
    ALL_MESSAGES,
    SIMHOST_USER,
    InvalidSecuritySetting,
    _check_ids,
    access_control,
    companion_rules,
    companion_user,
    run_prefix,
    simhost_rules,
)

_SECRET = re.compile(r"^[A-Za-z0-9_\-]+$")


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
