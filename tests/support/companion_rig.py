"""One companion under test: drone FY03's simulated vehicle and the companion's command line.

For the integration tests that run ``emcon-companion`` as a child process against a simulated
vehicle over MAVLink TCP (the ``vehicle`` fixture of ``tests/integration/conftest.py``)."""

from __future__ import annotations

import numpy as np

from protocol.geometry import PAPER_FORMATION
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.ports import free_port

UAV = 3
ALT_M = 10.0


def start_vehicle(
    signing_key: bytes | None = None, ready: bool = True
) -> tuple[SimVehicle, VehicleServer]:
    """FY03's simulated vehicle 3 m east and 2 m south of its desired place (the paper's
    formation) at ``ALT_M``, in GUIDED and armed when ``ready``, its MAVLink TCP server started
    on a free port (the caller closes it)."""
    v = SimVehicle(UAV, PAPER_FORMATION.desired_xy(UAV) + np.array([3.0, -2.0]), altitude_m=ALT_M)
    if ready:
        v.set_mode(4)  # GUIDED
        v.arm()
    srv = VehicleServer(v, free_port(), signing_key=signing_key)
    srv.start()
    return v, srv


def companion_args(srv: VehicleServer, router: str, run: str, *extra: str) -> tuple[str, ...]:
    """``emcon-companion`` arguments for FY03 on ``srv``'s vehicle, connected to ``router``, in
    ``run``, with debug logs; then ``extra``."""
    return (
        "--uav",
        str(UAV),
        "--mavlink",
        f"tcp:127.0.0.1:{srv.port}",
        "--zenoh-connect",
        router,
        "--run",
        run,
        "--log-level",
        "debug",
        *extra,
    )
