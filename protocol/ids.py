"""Drone numbers, MAVLink identities and vehicle ports: each defined once, here.

* Drone ``k`` (FY0k, ``0 <= k < MAX_DRONES``) is MAVLink system ``sysid_of(k) = k + 1`` (ArduPilot
  SITL numbers instance i as sysid i + 1); its autopilot is component 1, its companion computer
  component 191 (MAV_COMP_ID_ONBOARD_COMPUTER). A ground station is 255/190; the mission's
  ground station (the conductor) has one link per vehicle, each its own MAVLink source with its
  own sequence counter: link k is 255/``gcs_compid_of(k)`` (189 for FY00, down), so ``mavloss``
  on a mission's tlog sees gap-free sequences (one 255/190 identity with ten counters read as
  99 % loss), and a user's QGroundControl or MAVProxy (255/190) on ``--gcs-udp`` is a source of
  its own.
* Its simulated vehicle listens on TCP ``vehicle_port(base_port, k) = base_port + 10 k`` (SITL's
  SERIAL0 numbering, 5760 + 10 k by default).
* FY00 and FY01 (:data:`REFERENCE_IDS`) emit in every round.
* ``MAX_DRONES`` = 250 keeps every sysid in 1..250, clear of the GCS's 255, and every port of the
  default base below 8260.
"""

from __future__ import annotations

REFERENCE_IDS: tuple[int, int] = (0, 1)
"""The always-on emitters: FY00 (the formation's origin) and FY01 (its +x reference). Their numbers
are always known to a receiver (the paper's bias-free FY00 and FY01)."""

MAX_DRONES = 250
DEFAULT_BASE_PORT = 5760
PORT_STRIDE = 10

AUTOPILOT_COMPID = 1
COMPANION_COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER


def gcs_compid_of(k: int) -> int:
    """Component id of the mission ground station's link to drone ``k``: 189 - k down to 2,
    then 192 up to 253 (never 0 broadcast, 1 autopilot, 190 a user's GCS, 191 companion;
    distinct for every drone)."""
    k = check_drone(k)
    top = GCS_COMPID - 1
    return top - k if k <= top - 2 else COMPANION_COMPID + 1 + k - (top - 1)


def check_drone(k: object) -> int:
    """``k`` as an int if it is a drone number in ``0..MAX_DRONES - 1``, else ValueError."""
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < MAX_DRONES:
        raise ValueError(f"drone number must be an integer in 0..{MAX_DRONES - 1}, got {k!r}")
    return k


def sysid_of(k: int) -> int:
    """MAVLink system id of drone ``k`` (its autopilot and its companion share it)."""
    return check_drone(k) + 1


def drone_of_sysid(sysid: int) -> int | None:
    """Drone number of a MAVLink system id, or None for one that is no drone (e.g. a GCS)."""
    k = int(sysid) - 1
    return k if 0 <= k < MAX_DRONES else None


def vehicle_port(base_port: int, k: int) -> int:
    """TCP port of drone ``k``'s (simulated) vehicle: ``base_port + 10 k``."""
    port = int(base_port) + PORT_STRIDE * check_drone(k)
    if not 0 < port < 65536:
        raise ValueError(f"vehicle port {port} of drone {k} (base {base_port}) is not a TCP port")
    return port


def vehicle_url(host: str, base_port: int, k: int) -> str:
    """MAVLink URL of drone ``k``'s vehicle: ``tcp:HOST:PORT``."""
    return f"tcp:{host}:{vehicle_port(base_port, k)}"
