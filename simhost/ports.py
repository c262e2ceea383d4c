"""Free loopback ports for missions started by the reliability campaign and by tests.

``free_base_port(count)`` finds a base B with the vehicle ports B + 10 k (k < count, the
formation's size) all free on 127.0.0.1; ``free_port()`` one free port (a Zenoh endpoint).
"""

from __future__ import annotations

import random
import socket

from protocol.ids import PORT_STRIDE


def _is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: Linux's default ephemeral range starts at 32768 (``net.ipv4.ip_local_port_range`` 32768
#: 60999): every client socket (a companion's MAVLink or Zenoh connection) takes a port there at
#: random, so a base chosen there was taken between the check and the mission's bind ("Address
#: already in use", measured with 4 test workers). Bases are chosen below it.
EPHEMERAL_LOW = 32768


def free_base_port(
    count: int, stride: int = PORT_STRIDE, low: int = 20000, high: int = EPHEMERAL_LOW
) -> int:
    """A base port B with B + stride*i free for every i in range(count) (simhost vehicles),
    all below the ephemeral range."""
    rnd = random.Random()
    for _ in range(500):
        base = rnd.randrange(low, high - stride * count)
        if all(_is_free(base + stride * i) for i in range(count)):
            return base
    raise RuntimeError(f"no free base port for {count} ports with stride {stride}")
