"""The mission's use of a SITL fleet: what :class:`simhost.mission.Mission` calls when
``cfg.fleet.sitl`` is set (kept here so the lifecycle's own edits stay a few lines).

* :func:`start_fleet`: the processes and the ground station's links, on the mission's stack.
* :func:`prepare_fleet`: every vehicle ready (streams, EKF, GUIDED, armed, at altitude), then
  the conductor adopts the fleet's SERIAL0 links as its ground-station links (faults use them).
* :func:`slot_move_model`: a silent mission's move model from the vehicles' own speed and
  acceleration limits (WPNAV_SPEED, WPNAV_ACCEL read from ArduCopter), in wall seconds.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from companion.slots import MoveModel

if TYPE_CHECKING:
    from simhost.sitl.fleet import SitlFleet
    from simhost.sitl.host import FleetHost

#: seconds (simulated) from a move's end to seeing it settled on SITL (SETTLE_* thresholds):
#: measured 1.5-3.5 s after moves of 0.1-12 m (docs/sitl.md)
SITL_SETTLE_S = 4.0
#: the position controller's profile is slower than a trapezoid at WPNAV_SPEED/ACCEL (jerk
#: limited, PSC shaping): 5 m took 3.7 s to within 0.5 m (README measured), the model says 2.4 s
SITL_MOVE_MARGIN = 1.8


def start_fleet(m: FleetHost) -> SitlFleet:
    from simhost.sitl.fleet import SitlFleet

    cfg, plan = m.cfg, m.plan
    sitl = cfg.fleet.sitl
    assert plan is not None and sitl is not None
    fleet = SitlFleet(
        plan.start_xy,
        binary=sitl.binary,
        out_dir=m.out / "sitl",
        base_port=cfg.network.base_port,
        speedup=sitl.speedup,
        defaults=sitl.defaults,
        boot_timeout_s=sitl.boot_timeout_s,
        geo=sitl.origin,
        tlog=m.tlog,
        signing_key=m.signing_key,
    )
    fleet.altitude_m = cfg.fleet.altitude_m  # the companions' --altitude-m (companion_args)
    m._stack.callback(m._read_fleet)  # after the fleet is closed
    m._stack.callback(fleet.close)  # every process ended by its pid, on every way out
    fleet.start()
    assert m.events is not None
    m.events.log("sitl_started", pids=fleet.pids, binary=str(sitl.binary), speedup=sitl.speedup)
    m.say(f"{len(fleet)} ArduCopter SITL started (speedup {sitl.speedup:g}, {fleet.out_dir})")
    if m.silent is not None:
        m.fleet = fleet
        model, info = slot_move_model(m)
        m.silent.set_move_model(model, info, companion_move_args(model))
        m.say(
            f"silent slots of {m.silent.slot_s:g} s (minimum {m.silent.minimum['slot_s']} s from "
            f"WPNAV_SPEED {info['wpnav_speed_mps']:g} m/s, WPNAV_ACCEL "
            f"{info['wpnav_accel_mps2']:g} m/s2, speedup {sitl.speedup:g})"
        )
    return fleet


def companion_move_args(model: MoveModel) -> tuple[str, ...]:
    """The companion's ``--max-speed-mps``, ``--max-accel-mps2``, ``--settle-s`` giving the same
    move times as ``model`` with the companion's own margin (1.2): the times scale by c when the
    speed is divided by c and the acceleration by c squared."""
    c = model.margin / MoveModel().margin
    return (
        "--max-speed-mps",
        repr(model.max_speed_mps / c),
        "--max-accel-mps2",
        repr(model.max_accel_mps2 / (c * c)),
        "--settle-s",
        repr(model.settle_s),
    )


def _hold_after_rounds(m: FleetHost) -> None:
    """After every round ran, with ``--sitl-final-hold-s S``: every vehicle holds its last
    target for S simulated seconds while its truth and EKF are sampled (the fleet's
    :meth:`~simhost.sitl.fleet.SitlFleet.measure_hold`); the report's final positions are read
    after it (the formation at rest, not the last round's settling)."""
    hold_s = m.cfg.fleet.sitl.final_hold_s
    if hold_s <= 0 or m.plan is None or len(m.results) < len(m.plan.schedule):
        return
    w = m.fleet.measure_hold(hold_s)
    m.say(
        f"final hold of {hold_s:g} s (simulated): truth wander up to {w['max_truth_wander_m']:.4f}"
        f" m, EKF vs truth {w['min_ekf_vs_truth_m']:.4f}-{w['max_ekf_vs_truth_m']:.4f} m"
    )


def prepare_fleet(m: FleetHost) -> None:
    fleet, conductor, cfg = m.fleet, m.conductor, m.cfg
    assert conductor is not None
    t = time.monotonic()
    fleet.prepare(cfg.fleet.altitude_m, events=m.events)
    conductor.adopt_links(fleet.gcs_links(), altitude_m=cfg.fleet.altitude_m)
    m.timings["prepare_vehicles_s"] = time.monotonic() - t
    m._stack.callback(lambda: _hold_after_rounds(m))  # first of the teardown
    m.timings["sitl_start_to_ready_s"] = max(
        r.get("at_altitude_s", 0.0) for r in fleet.timings.values()
    )
    m.say(
        f"SITL vehicles EKF ready, GUIDED, armed, at {cfg.fleet.altitude_m:g} m "
        f"({m.timings['sitl_start_to_ready_s']:.1f} s after start)"
    )


def read_params(fleet: SitlFleet, k: int, names: tuple[str, ...], timeout_s: float) -> dict:
    """PARAM_REQUEST_READ each name on the ground station's link; ``{name: value}``."""
    import threading

    link = fleet.links[k]
    got: dict[str, float] = {}
    cond = threading.Condition()

    def on(msg: Any) -> None:
        if msg.get_msgId() == 22:  # PARAM_VALUE
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            with cond:
                got[name.rstrip("\x00")] = float(msg.param_value)
                cond.notify_all()

    link.add_listener(on)
    deadline = time.monotonic() + timeout_s
    for name in names:
        while name not in got and time.monotonic() < deadline:
            pkt = link.encoder.pack("param_request_read", k + 1, 1, name.encode(), -1)
            link.send_bytes(pkt)
            with cond:
                cond.wait(0.5)
    return {n: got[n] for n in names if n in got}


def slot_move_model(m: FleetHost) -> tuple[MoveModel, dict[str, Any]]:
    """The silent slot's move model on SITL: the vehicles' own WPNAV_SPEED and WPNAV_ACCEL (the
    slowest vehicle's), stretched for ArduCopter's shaped profile, plus its settling, all
    divided by the speedup (the slot clock is the wall's)."""
    fleet = m.fleet
    sitl = m.cfg.fleet.sitl
    speeds, accels = [], []
    for k in range(len(fleet)):
        p = read_params(fleet, k, ("WPNAV_SPEED", "WPNAV_ACCEL"), 5.0)
        speeds.append(p.get("WPNAV_SPEED", 500.0) / 100.0)
        accels.append(p.get("WPNAV_ACCEL", 250.0) / 100.0)
    s = sitl.speedup
    model = MoveModel(
        kind="kinematic",
        max_speed_mps=min(speeds) * s,  # wall metres per second
        max_accel_mps2=min(accels) * s * s,
        settle_s=SITL_SETTLE_S / s,
        margin=SITL_MOVE_MARGIN,
    )
    return model, {
        "wpnav_speed_mps": min(speeds),
        "wpnav_accel_mps2": min(accels),
        "speedup": s,
        "settle_s_sim": SITL_SETTLE_S,
        "margin": SITL_MOVE_MARGIN,
    }
