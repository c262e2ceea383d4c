"""Zenoh session configuration helpers (see ``/work/shared/notes/zenoh.md``).

Loopback defaults: multicast scouting off, ``scouting/delay`` 0, explicit endpoints; a client
waits for its router forever (``connect/timeout_ms: -1``) and retries every 0.2..1 s, so it
starts before the router and rejoins after a router restart. A router listens on explicit
endpoints only. For several hosts, write a JSON5 config file and pass it to
:func:`config_from_file` (the CLI flag ``--zenoh-config``); explicit endpoints given to the
helpers are added on top.

Only adapters import this module (it imports zenoh); the pure core never does.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import zenoh

RETRY = {"period_init_ms": 200, "period_max_ms": 1000}


def tcp_endpoint(port: int, host: str = "127.0.0.1") -> str:
    """``tcp/<host>:<port>`` (loopback by default)."""
    return f"tcp/{host}:{int(port)}"


def _endpoints(eps: str | Iterable[str]) -> list[str]:
    out = [eps] if isinstance(eps, str) else list(eps)
    for e in out:
        if not isinstance(e, str) or "/" not in e:
            raise ValueError(f"not a zenoh endpoint (like tcp/127.0.0.1:7447): {e!r}")
    return out


def _insert(cfg: zenoh.Config, key: str, value: Any) -> None:
    cfg.insert_json5(key, json.dumps(value))


def apply_loopback_defaults(cfg: zenoh.Config) -> zenoh.Config:
    """Multicast scouting off, gossip off and no scouting delay."""
    _insert(cfg, "scouting/multicast/enabled", False)
    _insert(cfg, "scouting/delay", 0)
    return cfg


def _apply_common(
    cfg: zenoh.Config,
    *,
    namespace: str | None,
    user: str | None,
    password: str | None,
    extra: Mapping[str, Any] | None,
) -> zenoh.Config:
    if namespace:
        _insert(cfg, "namespace", namespace)
    if user is not None:
        _insert(cfg, "transport/auth/usrpwd/user", user)
        _insert(cfg, "transport/auth/usrpwd/password", password or "")
    for key, value in (extra or {}).items():
        _insert(cfg, key, value)
    return cfg


def client_config(
    connect_endpoints: str | Iterable[str],
    *,
    base: zenoh.Config | None = None,
    namespace: str | None = None,
    user: str | None = None,
    password: str | None = None,
    extra: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A client-mode config that connects to ``connect_endpoints`` (and retries forever).

    ``base`` (e.g. from :func:`config_from_file`) is extended, not replaced; ``extra`` maps
    config keys to JSON values inserted last.
    """
    cfg = base if base is not None else apply_loopback_defaults(zenoh.Config())
    eps = _endpoints(connect_endpoints)
    _insert(cfg, "mode", "client")
    if eps:
        _insert(cfg, "connect/endpoints", eps)
    _insert(cfg, "connect/timeout_ms", -1)
    _insert(cfg, "connect/retry", RETRY)
    _insert(cfg, "listen/endpoints", [])
    return _apply_common(cfg, namespace=namespace, user=user, password=password, extra=extra)


def router_config(
    listen_endpoints: str | Iterable[str],
    *,
    base: zenoh.Config | None = None,
    connect_endpoints: str | Iterable[str] = (),
    namespace: str | None = None,
    extra: Mapping[str, Any] | None = None,
) -> zenoh.Config:
    """A router-mode config listening on ``listen_endpoints`` only (optionally meshing with
    other routers at ``connect_endpoints``)."""
    cfg = base if base is not None else apply_loopback_defaults(zenoh.Config())
    _insert(cfg, "mode", "router")
    _insert(cfg, "listen/endpoints", _endpoints(listen_endpoints))
    peers = _endpoints(connect_endpoints)
    if peers:
        _insert(cfg, "connect/endpoints", peers)
        _insert(cfg, "connect/retry", RETRY)
    return _apply_common(cfg, namespace=namespace, user=None, password=None, extra=extra)


def config_from_file(path: str | Path) -> zenoh.Config:
    """Load a JSON5 zenoh config file (raises FileNotFoundError / ValueError naming the path)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"zenoh config file not found: {p}")
    try:
        return zenoh.Config.from_file(str(p))
    except Exception as exc:  # zenoh raises its own ZError
        raise ValueError(f"bad zenoh config file {p}: {exc}") from exc


def open_session(cfg: zenoh.Config) -> zenoh.Session:
    """Open a session (close it with ``session.close()`` or use it as a context manager)."""
    return zenoh.open(cfg)


def open_client(
    connect_endpoints: str | Iterable[str], *, config_file: str | Path | None = None, **kw: Any
) -> zenoh.Session:
    """Open a client session: loopback defaults, or ``config_file`` extended with endpoints."""
    base = config_from_file(config_file) if config_file else None
    return open_session(client_config(connect_endpoints, base=base, **kw))


def open_router(listen_endpoints: str | Iterable[str], **kw: Any) -> zenoh.Session:
    """Open a router-mode session listening on ``listen_endpoints``."""
    return open_session(router_config(listen_endpoints, **kw))
