"""The companion process when its flight-controller link is lost and comes back (the simulated
vehicle, TCP): the vehicle's state is read again first, the last target is resumed only if the
vehicle still holds it, otherwise dropped (no stale target: no jump back), counted and logged."""

from __future__ import annotations

import time

import numpy as np
import pytest

from protocol.messages import RoundAnnouncement, encode
from simhost.vehicle import VehicleServer
from tests.integration.test_companion_daemon import (
    RUN,
    Watcher,
    companion_args,
    observation,
)

pytestmark = pytest.mark.integration


def _events(cp, name: str) -> list[dict]:  # type: ignore[no-untyped-def]
    return [e for e in cp.events() if e.get("event") == name]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("moved", [False, True], ids=["held", "moved-meanwhile"])
def test_link_lost_and_back(
    vehicle,
    zenoh_router,
    zenoh_client,
    companion_process,
    wait_until,
    moved: bool,
) -> None:
    v, srv = vehicle
    w = Watcher(zenoh_client())
    cp = companion_process(*companion_args(srv, zenoh_router, "--explore", "predict"))
    w.ready()
    ann = RoundAnnouncement(RUN, 0, (0, 1, 5), (2, 3), "predict", 0, 5.0)
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(observation(v, ann)))
    st = w.wait_status(lambda s: s.round == 0 and s.state == "done")
    target = st.target_ned
    assert target is not None and v.wait_for_target(target, 3.0)
    port = srv.port
    srv.close()  # the link goes away
    assert wait_until(lambda: _events(cp, "mavlink_link_lost"), 5.0)
    if moved:  # someone flew it meanwhile (another link): the target is stale now
        v.place((target[0] + 3.0, target[1], target[2]))
    else:
        v.place(target)
    received = v.counters["setpoints_received"]
    restored = VehicleServer(v, port)
    restored.start()
    try:
        assert wait_until(lambda: _events(cp, "mavlink_link_restored"), 5.0)
        ready = wait_until(lambda: [e for e in _events(cp, "vehicle_ready") if e["t"] > 0][1:], 5.0)
        assert ready, cp.events()[-10:]
        time.sleep(0.6)
        status = w.last()
        assert status is not None
        assert status.counters["mavlink_link_lost"] == 1
        assert status.counters["mavlink_link_restored"] == 1
        if moved:
            assert _events(cp, "stale_target_dropped")
            assert status.counters["stale_targets_dropped"] == 1
            assert v.counters["setpoints_received"] == received  # no jump back
            assert np.hypot(*(np.array(v.position_ned[:2]) - target[:2])) > 2.5
        else:
            assert "resumed_target_ned" in ready[-1]
            assert v.counters["setpoints_received"] > received  # streamed again
        assert cp.proc.poll() is None
    finally:
        restored.close()
    assert cp.stop() == 0
