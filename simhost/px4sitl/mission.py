"""The mission's use of a PX4 SITL fleet (the ``px4-sitl`` twin of :mod:`simhost.sitl.mission`):
what :class:`simhost.mission.Mission` calls through :func:`simhost.backends.mission_hooks`.

* :func:`start_fleet`: the PX4 processes and their links, on the mission's stack.
* :func:`prepare_fleet`: every vehicle a PX4 ground station's way (global position and home,
  arm, takeoff, hover, OFFBOARD once its companion streams), then the conductor adopts the
  ground station links (faults use them).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from simhost.px4sitl.fleet import Px4Fleet
    from simhost.sitl.host import FleetHost


def start_fleet(m: FleetHost) -> Px4Fleet:
    from simhost.px4sitl.fleet import Px4Fleet

    cfg, plan = m.cfg, m.plan
    px4 = cfg.fleet.sitl
    assert plan is not None and px4 is not None
    if m.silent is not None:
        raise ValueError("--timing slotted is not supported with --vehicles px4-sitl yet")
    fleet = Px4Fleet(
        plan.start_xy,
        px4_dir=px4.px4_dir,
        out_dir=m.out / "px4",
        speed_factor=px4.speed_factor,
        boot_timeout_s=px4.boot_timeout_s,
        offboard_timeout_s=max(60.0, cfg.companions.timeout_s),
        geo=px4.origin,
        tlog=m.tlog,
        signing_key=m.signing_key,
    )
    fleet.altitude_m = cfg.fleet.altitude_m  # the companions hold it above the ground
    m._stack.callback(m._read_fleet)  # after the fleet is closed
    m._stack.callback(fleet.close)  # every process ended by its pid, on every way out
    fleet.start()
    assert m.events is not None
    m.events.log(
        "px4_started", pids=fleet.pids, instances=fleet.instances, px4_dir=str(px4.px4_dir)
    )
    m.say(
        f"{len(fleet)} PX4 SITL (SIH) started, instances {fleet.instances} "
        f"(speed factor {px4.speed_factor:g}, {fleet.out_dir})"
    )
    return fleet


def _hold_after_rounds(m: FleetHost) -> None:
    """After every round ran: the hover wander of the final hold (truth, 10 s)."""
    from simhost.px4sitl.fleet import HOVER_MEASURE_S

    if m.plan is None or len(m.results) < len(m.plan.schedule):
        return
    if getattr(m.fleet, "hover_wander_m", None) is not None:  # measured already (a test)
        return
    w = m.fleet.measure_hover(HOVER_MEASURE_S)
    m.say(f"hover wander over a {HOVER_MEASURE_S:g} s hold (truth): {w:.3f} m")


def prepare_fleet(m: FleetHost) -> None:
    fleet, conductor, cfg = m.fleet, m.conductor, m.cfg
    assert conductor is not None
    t = time.monotonic()
    fleet.prepare(cfg.fleet.altitude_m, events=m.events)
    conductor.adopt_links(fleet.gcs_links(), altitude_m=cfg.fleet.altitude_m)
    m.timings["prepare_vehicles_s"] = time.monotonic() - t
    m._stack.callback(lambda: _hold_after_rounds(m))  # first of the teardown
    m.timings["sitl_start_to_ready_s"] = max(
        r.get("offboard_s", r.get("at_altitude_s", 0.0)) for r in fleet.timings.values()
    )
    m.say(
        f"PX4 vehicles armed, OFFBOARD, at {cfg.fleet.altitude_m:g} m above home "
        f"({m.timings['sitl_start_to_ready_s']:.1f} s after start)"
    )
