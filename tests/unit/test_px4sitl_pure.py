"""The PX4 SITL backend's pure parts: its start-script links, its ports, the PX4 fault rules
(no process started)."""

from __future__ import annotations

import pytest

from simhost.evidence import FLOAT32_M, PX4_NO_JUMP_M, no_jump_m, plan_check, real_autopilot
from simhost.faults import FaultSpecError, parse_options
from simhost.faults.gps_loss import GPS_OFF
from simhost.px4sitl.process import Px4Ports, mavlink_rc


def test_links_of_an_instance() -> None:
    p = Px4Ports(17)
    rc = mavlink_rc(p, 3)
    assert "mavlink start -x -u 18587 -r 4000000 -f -o 18487" in rc  # ground station
    assert "mavlink stream -r 10 -s HEARTBEAT -u 18587" in rc  # mode changes to 0.1 s
    assert "mavlink start -x -u 14597 -r 4000000 -f -m onboard -o 14557" in rc  # companion
    assert "mavlink start -x -u 18687 -r 400000 -o 18387" in rc  # spare: MAVSDK
    assert "-m custom -o 19427" in rc  # SIH truth
    assert len(set(p.all())) == len(p.all()) == 8


def test_ports_of_distinct_instances_never_meet() -> None:
    seen: dict[int, int] = {}
    for n in range(11, 40):
        for port in Px4Ports(n).all():
            assert port not in seen, (port, n, seen.get(port))
            seen[port] = n


def test_gps_off_parameter_per_backend() -> None:
    assert GPS_OFF == {"sitl": ("SIM_GPS1_ENABLE", 9), "px4-sitl": ("SIM_GPS_USED", 6)}


def test_real_autopilot_rules() -> None:
    px4 = {"config": {"vehicles": "px4-sitl"}, "complete": True, "rounds": []}
    sim = {"config": {"vehicles": "sim"}, "rounds": [{"max_live_vs_planned_m": 0.5}]}
    assert real_autopilot(px4) == "px4-sitl" and real_autopilot(sim) is None
    assert no_jump_m(px4) == PX4_NO_JUMP_M and no_jump_m(sim) == FLOAT32_M
    checks: dict[str, bool] = {}
    plan_check(px4, checks)
    assert checks == {"real autopilot: every round completed": True}
    checks = {}
    plan_check(sim, checks)
    assert checks == {"live = plan every round": False}


def test_mavsdk_handover_parses_and_needs_px4() -> None:
    (f,) = parse_options({"mavsdk_handover": ["4@2"]})
    assert (f.uav, f.round) == (4, 2)
    with pytest.raises(FaultSpecError):
        parse_options({"mavsdk_handover": ["4@2:x"]})


@pytest.mark.parametrize(
    ("vs_ekf_m", "agrees"), [(0.0, True), (0.3, True), (0.7, False), (None, False)]
)
def test_mavsdk_telemetry_check_takes_exact_agreement_as_agreement(
    vs_ekf_m: float | None, agrees: bool
) -> None:
    # 0.0 (MAVSDK and the ground station read the same LOCAL_POSITION_NED) once failed the row:
    # the check read it as "not measured"
    from simhost.evidence import Case, CaseRun
    from simhost.faults.mavsdk_handover import MavsdkHandover

    ev = {"fault": "mavsdk_handover", "uav": 4, "round": 2, "sysid": 5, "moved_m": 0.3}
    ev["telemetry_vs_ekf_m"] = vs_ekf_m
    rep = {"config": {"vehicles": "px4-sitl"}, "rounds": [], "faults": {"events": [ev]}}
    run = CaseRun(Case("c", (), ("mavsdk_handover",)), None, 0, "", "", rep)  # type: ignore[arg-type]
    checks: dict[str, bool] = {}
    MavsdkHandover.evaluate("mavsdk_handover", run, checks)
    (key,) = [k for k in checks if k.startswith("MAVSDK telemetry agrees")]
    assert checks[key] is agrees
    assert checks["MAVSDK discovered the vehicle (its MAV_SYS_ID)"]
