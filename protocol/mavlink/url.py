"""MAVLink URLs: ``tcp:H:P``, ``udp:H:P`` / ``udpin:H:P`` (listen), ``udpout:H:P`` (send to),
``serial:DEVICE[:BAUD]`` (a serial port, e.g. ``serial:/dev/ttyAMA0:921600``)."""

from __future__ import annotations

from dataclasses import dataclass

# The rates a Linux serial driver (termios) and a flight controller's SERIALn_BAUD agree on.
SERIAL_BAUDS = (
    9600,
    19200,
    38400,
    57600,
    111100,
    115200,
    230400,
    256000,
    460800,
    500000,
    921600,
    1000000,
    1500000,
    2000000,
)
DEFAULT_SERIAL_BAUD = 921600


class LinkUrlError(ValueError):
    """A MAVLink URL this adapter cannot open."""


@dataclass(frozen=True)
class LinkUrl:
    scheme: str  # tcp, udpin, udpout, serial
    host: str  # serial: the device path
    port: int  # serial: the baud rate

    @property
    def is_serial(self) -> bool:
        return self.scheme == "serial"

    @property
    def device(self) -> str:
        """The serial device path (``serial:`` URLs only)."""
        if not self.is_serial:
            raise AttributeError(f"{self} is not a serial URL")
        return self.host

    @property
    def baud(self) -> int:
        """The serial baud rate (``serial:`` URLs only)."""
        if not self.is_serial:
            raise AttributeError(f"{self} is not a serial URL")
        return self.port

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"

    @classmethod
    def parse(cls, url: str) -> LinkUrl:
        """``tcp:H:P``, ``udp:H:P`` / ``udpin:H:P`` (listen), ``udpout:H:P`` (send to),
        ``serial:DEVICE[:BAUD]`` (BAUD one of :data:`SERIAL_BAUDS`, default 921600).

        ``udp:`` listens like pymavlink's ``mavutil`` does. ``tcp://host:port`` is also accepted.
        A device path may itself hold colons (``/dev/serial/by-path/pci-0000:00:14.0-...``):
        only a last part made of digits is taken as the baud rate.
        """
        scheme, sep, rest = url.partition(":")
        rest = rest.removeprefix("//")
        scheme = scheme.lower()
        if scheme == "serial" and sep:
            return cls._parse_serial(url, rest)
        if not sep or scheme not in ("tcp", "udp", "udpin", "udpout"):
            raise LinkUrlError(
                f"MAVLink URL {url!r}: scheme must be tcp:, udp:, udpin:, udpout: or serial:"
            )
        host, sep2, port_s = rest.rpartition(":")
        try:
            port = int(port_s)
        except ValueError:
            port = -1
        if not sep2 or not host or not 0 < port < 65536:
            raise LinkUrlError(f"MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
        return cls("udpin" if scheme == "udp" else scheme, host, port)

    @classmethod
    def _parse_serial(cls, url: str, rest: str) -> LinkUrl:
        device, sep, baud_s = rest.rpartition(":")
        if not sep or not baud_s.strip().lstrip("+-").isdigit():
            device, baud_s = rest, ""
        if not device or not device.startswith("/"):
            raise LinkUrlError(
                f"MAVLink URL {url!r}: expected serial:/dev/DEVICE[:BAUD] (an absolute path), "
                f"got device {device!r}"
            )
        if not baud_s:
            return cls("serial", device, DEFAULT_SERIAL_BAUD)
        baud = int(baud_s)
        if baud not in SERIAL_BAUDS:
            raise LinkUrlError(
                f"MAVLink URL {url!r}: baud rate {baud_s} is not one of "
                f"{', '.join(map(str, SERIAL_BAUDS))}"
            )
        return cls("serial", device, baud)


__all__ = ["DEFAULT_SERIAL_BAUD", "SERIAL_BAUDS", "LinkUrl", "LinkUrlError"]
