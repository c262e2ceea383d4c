"""The simhost's Zenoh session: the embedded router, a client of an external router, or a
client of the router child process a ``--restart-router`` mission runs itself."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from simhost.mission.config import MissionError, NetworkConfig

if TYPE_CHECKING:
    from simhost.router import RouterProcess


def open_zenoh(
    net: NetworkConfig,
    router: RouterProcess | None = None,
    secure_router_config: Path | None = None,
) -> tuple[Any, str]:
    """Open the simhost's session; returns it and the endpoint companions connect to.

    ``router`` (started here) is an ``emcon-simhost router`` child process; else ``net.router``
    is joined as a client; else the session is the router, listening on ``net.zenoh_listen``.
    ``secure_router_config`` (``--secure-zenoh``) is the embedded router's config file with
    user/password authentication and the per-companion access control."""
    from protocol import zenoh_session

    if router is not None:
        router.start()
        return zenoh_session.open_client(router.endpoint), router.endpoint
    if net.router:
        return zenoh_session.open_client(net.router), net.router
    try:
        if secure_router_config is not None:
            conf = zenoh_session.config_from_file(secure_router_config)
            return zenoh_session.open_session(conf), net.zenoh_listen
        return zenoh_session.open_router(net.zenoh_listen), net.zenoh_listen
    except Exception as exc:  # zenoh.ZError does not subclass OSError
        if "Address already in use" in str(exc):
            raise MissionError(
                f"cannot listen on {net.zenoh_listen}: the address is in use (another mission or "
                "router?); choose another with --zenoh-listen, or join it with --router"
            ) from None
        raise MissionError(f"cannot open the Zenoh router on {net.zenoh_listen}: {exc}") from None
