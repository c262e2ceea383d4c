"""MAVLink URLs: ``tcp:H:P``, ``udp:H:P`` / ``udpin:H:P`` (listen), ``udpout:H:P`` (send to)."""

from __future__ import annotations

from dataclasses import dataclass


class LinkUrlError(ValueError):
    """A MAVLink URL this adapter cannot open."""


@dataclass(frozen=True)
class LinkUrl:
    scheme: str  # tcp, udpin, udpout
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> LinkUrl:
        """``tcp:H:P``, ``udp:H:P`` / ``udpin:H:P`` (listen), ``udpout:H:P`` (send to).

        ``udp:`` listens like pymavlink's ``mavutil`` does. ``tcp://host:port`` is also accepted.
        """
        scheme, sep, rest = url.partition(":")
        rest = rest.removeprefix("//")
        scheme = scheme.lower()
        if not sep or scheme not in ("tcp", "udp", "udpin", "udpout"):
            raise LinkUrlError(f"MAVLink URL {url!r}: scheme must be tcp:, udp:, udpin: or udpout:")
        host, sep2, port_s = rest.rpartition(":")
        try:
            port = int(port_s)
        except ValueError:
            port = -1
        if not sep2 or not host or not 0 < port < 65536:
            raise LinkUrlError(f"MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
        return cls("udpin" if scheme == "udp" else scheme, host, port)


__all__ = ["LinkUrl", "LinkUrlError"]
