"""Network namespaces as separate hosts: one "simhost" and one "companion computer" per drone.

:class:`Hosts` builds, with ``ip netns`` / ``ip link`` / ``nft`` (root only)::

    companion ns  <run>-c0  v0 10.77.0.10/24 ──┐
    companion ns  <run>-c1  v1 10.77.0.11/24 ──┤ veth pairs, bridged in the simhost ns
    ...                                        ├── br0 10.77.0.1/24   simhost ns <run>-sim
    companion ns  <run>-cK  vK 10.77.0.(10+K) ─┘

Every name starts with a run prefix unique to this process (``emc<pid><4 hex>``), so parallel
runs never collide; the veth ends are created directly inside their namespaces (no name in the
host's own namespace). Loss: an nftables table in each companion namespace drops
``loss_percent`` % of the packets its veth receives and of those it sends (``numgen random mod
100 < P drop`` in the input and output hooks). :meth:`Hosts.close` (also on ``with`` exit and
when set-up fails half-way) ends every process still inside the namespaces (they were started
by this run) and deletes every namespace, which removes its veths and tables.

:func:`unavailable` says why this machine cannot do it (not root, no ``ip`` or ``nft``, no
namespaces, no nftables), or None.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

SUBNET = "10.77.0"
SIMHOST_IP = f"{SUBNET}.1"


class NetnsError(RuntimeError):
    """An ``ip`` / ``nft`` command failed (the command and its stderr are in the message)."""


def _run(cmd: Sequence[str], stdin: str | None = None) -> str:
    proc = subprocess.run(list(cmd), input=stdin, capture_output=True, text=True, timeout=30)
    if proc.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: exit {proc.returncode}: {proc.stderr.strip()}")
    return proc.stdout


def unavailable() -> str | None:
    """Why namespaced hosts cannot be built here (a message for ``pytest.skip``), or None."""
    if os.geteuid() != 0:
        return "needs root (ip netns, veth, nftables); CI runs it as root"
    for tool, pkg in (("ip", "iproute2"), ("nft", "nftables")):
        if shutil.which(tool) is None:
            return f"needs the {tool!r} command (Debian package {pkg}; .ci/run installs nftables)"
    probe = f"emcprobe{os.getpid()}{secrets.token_hex(2)}"
    try:
        _run(["ip", "netns", "add", probe])
    except NetnsError as exc:
        return f"cannot create a network namespace: {exc}"
    try:
        _run(["ip", "netns", "exec", probe, "nft", "-f", "-"], stdin=_loss_rules("lo", 5))
        _run(["ip", "link", "add", "p0", "netns", probe, "type", "veth",
              "peer", "name", "p1", "netns", probe])  # fmt: skip
    except NetnsError as exc:
        return f"no veth or nftables numgen in this kernel: {exc}"
    finally:
        with contextlib.suppress(NetnsError):
            _run(["ip", "netns", "del", probe])
    return None


def _loss_rules(dev: str, percent: float) -> str:
    p = round(percent)
    return (
        "table inet emcloss {\n"
        "  chain in { type filter hook input priority 0; policy accept;\n"
        f'    iifname "{dev}" numgen random mod 100 < {p} counter drop; }}\n'
        "  chain out { type filter hook output priority 0; policy accept;\n"
        f'    oifname "{dev}" numgen random mod 100 < {p} counter drop; }}\n'
        "}\n"
    )


@dataclass
class Hosts:
    """A simhost namespace and ``n_companions`` companion namespaces on one bridge."""

    n_companions: int
    loss_percent: float = 0.0
    prefix: str = field(default_factory=lambda: f"emc{os.getpid()}{secrets.token_hex(2)}")
    namespaces: list[str] = field(default_factory=list)  # created so far (teardown order)

    @property
    def simhost(self) -> str:
        return f"{self.prefix}-sim"

    def companion(self, k: int) -> str:
        return f"{self.prefix}-c{k}"

    @staticmethod
    def companion_ip(k: int) -> str:
        return f"{SUBNET}.{10 + k}"

    def __enter__(self) -> Hosts:
        try:
            self.build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _ns(self, ns: str, *cmd: str, stdin: str | None = None) -> str:
        return _run(["ip", "netns", "exec", ns, *cmd], stdin=stdin)

    def _add(self, ns: str) -> None:
        _run(["ip", "netns", "add", ns])
        self.namespaces.append(ns)
        self._ns(ns, "ip", "link", "set", "lo", "up")

    def build(self) -> None:
        if not 0 < self.n_companions <= 200:
            raise ValueError(f"1..200 companion hosts, got {self.n_companions}")
        sim = self.simhost
        self._add(sim)
        self._ns(sim, "ip", "link", "add", "br0", "type", "bridge")
        self._ns(sim, "ip", "addr", "add", f"{SIMHOST_IP}/24", "dev", "br0")
        self._ns(sim, "ip", "link", "set", "br0", "up")
        for k in range(self.n_companions):
            ns = self.companion(k)
            self._add(ns)
            _run(["ip", "link", "add", f"v{k}", "netns", ns, "type", "veth",
                  "peer", "name", f"s{k}", "netns", sim])  # fmt: skip
            self._ns(sim, "ip", "link", "set", f"s{k}", "master", "br0")
            self._ns(sim, "ip", "link", "set", f"s{k}", "up")
            self._ns(ns, "ip", "addr", "add", f"{self.companion_ip(k)}/24", "dev", f"v{k}")
            self._ns(ns, "ip", "link", "set", f"v{k}", "up")
            if self.loss_percent > 0:
                self._ns(ns, "nft", "-f", "-", stdin=_loss_rules(f"v{k}", self.loss_percent))

    def exec_prefix(self, ns: str) -> list[str]:
        """The command prefix that runs a program inside namespace ``ns``."""
        return ["ip", "netns", "exec", ns]

    def dropped(self) -> dict[str, int]:
        """Packets the loss rules dropped, per companion namespace (nft counters)."""
        out: dict[str, int] = {}
        if self.loss_percent <= 0:
            return {self.companion(k): 0 for k in range(self.n_companions)}
        for k in range(self.n_companions):
            text = self._ns(self.companion(k), "nft", "list", "table", "inet", "emcloss")
            out[self.companion(k)] = sum(
                int(w.split()[0]) for w in text.split("packets ")[1:] if w.split()
            )
        return out

    def pids(self, ns: str) -> list[int]:
        try:
            return [int(p) for p in _run(["ip", "netns", "pids", ns]).split()]
        except NetnsError:
            return []

    def close(self) -> None:
        """End the processes left inside this run's namespaces (SIGTERM, then SIGKILL), then
        delete every namespace (its veths and nftables tables go with it). Idempotent."""
        left: dict[int, str] = {p: ns for ns in self.namespaces for p in self.pids(ns)}
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + 5.0
        while left and time.monotonic() < deadline:
            left = {p: ns for p, ns in left.items() if _alive(p)}
            time.sleep(0.05)
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        errors: list[str] = []
        for ns in reversed(self.namespaces):
            try:
                _run(["ip", "netns", "del", ns])
            except NetnsError as exc:
                errors.append(str(exc))
        self.namespaces.clear()
        if errors:
            raise NetnsError("; ".join(errors))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError), open(f"/proc/{pid}/stat") as fh:
        if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
            return False
    return True


def existing_namespaces(prefix: str) -> list[str]:
    """Namespaces whose name starts with ``prefix`` (a teardown check)."""
    out = _run(["ip", "netns", "list"])
    return [line.split()[0] for line in out.splitlines() if line.startswith(prefix)]


def any_links(prefix: str) -> list[Any]:
    """Interfaces in the host's own namespace whose name starts with ``prefix`` (none are made
    there: the check that nothing leaked)."""
    out = _run(["ip", "-o", "link", "show"])
    return [ln for ln in out.splitlines() if ln.split(": ")[1].startswith(prefix)]
