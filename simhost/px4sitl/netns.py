"""A private network namespace for a PX4 mission (``--px4-netns``).

PX4 SITL sends only to 127.0.0.1 but **listens on every interface** and answers any sender
(/work/shared/px4/README.md): anyone on the network could command the fleet. With
``--px4-netns`` the mission process moves itself, before it starts anything, into a new network
namespace with only its own loopback up (``unshare(CLONE_NEWNET)`` by libc, then ``ip link set
lo up``): the PX4 processes, the companions, the Zenoh router and MAVSDK started by the mission
inherit it, and nothing outside can reach them (nor they anything outside: a ``--no-spawn``
companion or a user's ground station cannot join). It needs root (CAP_SYS_ADMIN) and ``ip``;
:func:`unavailable` says why not. Without it the mission's ports are still distinct per instance
(:mod:`simhost.px4sitl.process`), but reachable from the network. PX4's ``/tmp/px4-sock-N`` and
``/tmp/px4_lock-N`` are files, shared across namespaces: the instance claims still apply.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import subprocess

CLONE_NEWNET = 0x40000000


def unavailable() -> str | None:
    """Why this process cannot enter a private network namespace, or None."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "a private network namespace needs root (unshare CLONE_NEWNET)"
    if shutil.which("ip") is None:
        return "no `ip` command to bring the namespace's loopback up"
    if ctypes.util.find_library("c") is None:
        return "no libc to call unshare()"
    return None


def enter_private_netns() -> None:
    """Move this process into a new network namespace with its loopback up; OSError naming
    why when it cannot."""
    why = unavailable()
    if why is not None:
        raise OSError(why)
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.unshare(CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"unshare(CLONE_NEWNET): {os.strerror(err)}")
    r = subprocess.run(["ip", "link", "set", "lo", "up"], capture_output=True, text=True)
    if r.returncode != 0:
        raise OSError(f"ip link set lo up: {r.stderr.strip()}")
