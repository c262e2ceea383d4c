"""Several hosts: every companion on a "companion computer" of its own (a network namespace),
the simhost (router, vehicles, sensor, conductor) on another, over a lossy, slow network.

Topology (:mod:`tests.support.netns`, built and removed by the test): a bridge in the simhost
namespace joins one veth pair per companion namespace; nftables in each companion namespace drop
5 % of the packets it sends and 5 % of those it receives (``numgen random mod 100 < 5 drop``);
the companions reach the simhost's Zenoh router and vehicle ports only through
:mod:`tests.support.delay_relay` in the simhost namespace, which holds every byte 20 ms in each
direction (the kernel here has no netem). The simhost runs ``emcon-simhost mission --no-spawn``
(10 drones, 10 rounds, predict) and writes ``companions.json``; each companion computer runs the
command line it names with its own ``--mavlink`` / ``--zenoh-connect`` (the simhost's bridge
address), as on real hosts (docs/deploy.md).

Checks: the mission completes, every receiver reports ``done`` in every round and the live
positions equal the plan within float32 in every round; the loss rules really dropped packets
and the relay really carried the traffic; teardown leaves no namespace (also when the set-up or
the test fails). Needs root (CI runs as root); skips with the reason elsewhere. What delay and
loss do to the round time: ``benchmarks/netns_mission.py`` (figures in docs/deploy.md).
"""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support import netns
from tests.support.multihost import run_namespaced_mission

pytestmark = pytest.mark.simulation

FLOAT32_M = 1e-5
N_DRONES = 10
ROUNDS = 10
DELAY_MS = 20.0
LOSS_PERCENT = 5.0


@pytest.fixture
def hosts() -> Iterator[netns.Hosts]:
    why = netns.unavailable()
    if why:
        pytest.skip(f"namespaced multi-host mission: {why}")
    h = netns.Hosts(N_DRONES, loss_percent=LOSS_PERCENT)
    with h:
        yield h
    assert netns.existing_namespaces(h.prefix) == [], "a namespace outlived the test"
    assert netns.any_links(h.prefix) == []


def test_companions_on_separate_hosts_over_a_lossy_slow_network(
    hosts: netns.Hosts, tmp_path: Path
) -> None:
    rep = run_namespaced_mission(hosts, tmp_path, delay_ms=DELAY_MS, rounds=ROUNDS)
    assert rep["complete"] is True and len(rep["rounds"]) == ROUNDS
    assert rep["summary"]["late_reports"] == 0
    for r in rep["rounds"]:
        assert r["max_live_vs_planned_m"] <= FLOAT32_M, r["round"]
        assert set(r["states"].values()) == {"done"}, r["states"]
        assert sorted(int(k) for k in r["states"]) == r["receivers"]
    for (x, y), (px, py) in zip(rep["live_final_xy"], rep["planned_final_xy"], strict=True):
        assert math.hypot(x - px, y - py) <= FLOAT32_M
    # the network was what it claims: lossy (every companion host dropped packets) and every
    # companion's Zenoh and MAVLink connection went through the delaying relay
    assert all(v > 0 for v in rep["_dropped"].values()), rep["_dropped"]
    relay = rep["_relay"]
    assert relay.get("connections", 0) >= 2 * N_DRONES, relay
    assert relay.get("bytes_to_target", 0) > 0 and relay.get("bytes_to_client", 0) > 0
    walls = [r["wall_s"] for r in rep["rounds"]]
    print(
        f"\nnamespaced mission ({DELAY_MS:g} ms one-way, {LOSS_PERCENT:g} % loss): round wall "
        f"mean {sum(walls) / len(walls):.3f} s, max {max(walls):.3f} s; resends "
        f"{rep['summary'].get('resends')}; dropped {sum(rep['_dropped'].values())} packets"
    )


def test_secured_mission_across_hosts(hosts: netns.Hosts, tmp_path: Path) -> None:
    # --secure-zenoh (user/password, per-companion ACL on the router) and MAVLink signing: each
    # companion uses the config file and key the mission wrote, with its own --zenoh-connect
    # (which replaces the config's connect endpoint, the simhost's own view).
    rep = run_namespaced_mission(
        hosts, tmp_path, delay_ms=DELAY_MS, rounds=6, extra=("--secure-zenoh", "--signing")
    )
    assert rep["config"]["secure_zenoh"] is True and rep["config"]["signing"] is True
    assert rep["complete"] is True and rep["summary"]["late_reports"] == 0
    assert all(r["max_live_vs_planned_m"] <= FLOAT32_M for r in rep["rounds"])
    companions = json.loads((tmp_path / "mission" / "companions.json").read_text())["companions"]
    for k, c in companions.items():
        args = c["args"]
        assert args[args.index("--zenoh-config") + 1].endswith(f"companion-{k}.json5")
        assert "--signing-key" in args


def test_teardown_removes_every_namespace_even_when_setup_fails() -> None:
    why = netns.unavailable()
    if why:
        pytest.skip(f"namespaced hosts: {why}")
    h = netns.Hosts(2, loss_percent=5.0)
    with contextlib.suppress(RuntimeError), h:
        assert len(netns.existing_namespaces(h.prefix)) == 3
        sleeper = subprocess.Popen([*h.exec_prefix(h.companion(1)), "sleep", "60"])
        deadline = time.monotonic() + 5.0
        while h.pids(h.companion(1)) != [sleeper.pid] and time.monotonic() < deadline:
            time.sleep(0.02)
        assert h.pids(h.companion(1)) == [sleeper.pid]
        raise RuntimeError("the test fails half-way")
    assert sleeper.wait(5.0) != 0  # ended by the teardown
    assert netns.existing_namespaces(h.prefix) == [] and netns.any_links(h.prefix) == []
    # a build that fails half-way (companion 1's address is refused) also leaves nothing behind
    bad = netns.Hosts(3)
    bad.companion_ip = lambda k: f"10.77.0.{300 if k == 1 else 10 + k}"  # type: ignore[method-assign]
    with pytest.raises(netns.NetnsError, match=r"10\.77\.0\.300"), bad:
        pass
    assert netns.existing_namespaces(bad.prefix) == []


def test_without_root_the_reason_is_given(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(netns.os, "geteuid", lambda: 1000)
    assert "needs root" in (netns.unavailable() or "")
    monkeypatch.setattr(netns.os, "geteuid", lambda: 0)
    monkeypatch.setattr(netns.shutil, "which", lambda tool: None if tool == "nft" else "/x")
    assert "nftables" in (netns.unavailable() or "")
