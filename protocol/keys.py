"""Zenoh key expressions of one run (see ``docs/protocol.md``).

* ``emcon/<run>/round``              RoundAnnouncement (simhost conductor publishes)
* ``emcon/<run>/uav/<k>/bearings``   BearingObservation for receiver k (simhost sensor publishes)
* ``emcon/<run>/uav/<k>/probe``      queryable (simhost sensor): get payload ProbeRequest,
                                     reply BearingObservation measured where vehicle k now is
* ``emcon/<run>/uav/<k>/status``     CompanionStatus (companion k publishes)
* ``emcon/<run>/alive/uav/<k>``      liveliness token of companion k
* ``emcon/<run>/mission``            MissionBrief, the one pre-mission message of a silent mission

Silent missions (``--timing slotted``) use only drone k's *onboard bus*,
``emcon/<run>/uav/<k>/onboard/**``: the keys a companion computer reaches over its own vehicle's
wiring (sensor, status probe), never the radio. Everything outside an onboard prefix is the
radio (docs/protocol.md, "Timings"):

* ``emcon/<run>/uav/<k>/onboard/bearings``  BearingObservation from drone k's own sensor
* ``emcon/<run>/uav/<k>/onboard/probe``     queryable of drone k's own sensor (probe mode)
* ``emcon/<run>/uav/<k>/onboard/status``    CompanionStatus, tapped only by the simulator
"""

from __future__ import annotations

import re

PREFIX = "emcon"
MAX_UAV_ID = 254  # sysid = k + 1 must fit MAVLink's 1..255
_RUN_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


def check_run(run: object) -> str:
    """Return ``run`` if it is a valid single key chunk (``[A-Za-z0-9_.-]{1,64}``), else raise."""
    if not isinstance(run, str) or not _RUN_RE.match(run):
        raise ValueError(f"run name must match [A-Za-z0-9_.-]{{1,64}}, got {run!r}")
    return run


def check_uav(k: object) -> int:
    """Return ``k`` as an int if it is a drone number in 0..254, else raise ValueError."""
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= MAX_UAV_ID:
        raise ValueError(f"uav id must be an integer in 0..{MAX_UAV_ID}, got {k!r}")
    return k


def run_prefix(run: str) -> str:
    return f"{PREFIX}/{check_run(run)}"


def round_key(run: str) -> str:
    return f"{run_prefix(run)}/round"


def bearings_key(run: str, k: int) -> str:
    return f"{run_prefix(run)}/uav/{check_uav(k)}/bearings"


def probe_key(run: str, k: int) -> str:
    return f"{run_prefix(run)}/uav/{check_uav(k)}/probe"


def status_key(run: str, k: int) -> str:
    return f"{run_prefix(run)}/uav/{check_uav(k)}/status"


def alive_key(run: str, k: int) -> str:
    return f"{alive_prefix(run)}/{check_uav(k)}"


def alive_prefix(run: str) -> str:
    """``emcon/<run>/alive/uav``: liveliness tokens are ``alive_prefix(run)/<k>``."""
    return f"{run_prefix(run)}/alive/uav"


def alive_selector(run: str) -> str:
    """Selector matching every companion's liveliness token of a run."""
    return f"{alive_prefix(run)}/*"


def status_selector(run: str) -> str:
    """Selector matching every companion's status of a run."""
    return f"{run_prefix(run)}/uav/*/status"


def bearings_selector(run: str) -> str:
    return f"{run_prefix(run)}/uav/*/bearings"


def mission_key(run: str) -> str:
    """``emcon/<run>/mission``: the pre-mission :class:`~protocol.messages.MissionBrief`."""
    return f"{run_prefix(run)}/mission"


ONBOARD = "onboard"


def onboard_prefix(run: str, k: int) -> str:
    """``emcon/<run>/uav/<k>/onboard``: drone k's onboard bus (never the radio)."""
    return f"{run_prefix(run)}/uav/{check_uav(k)}/{ONBOARD}"


def onboard_bearings_key(run: str, k: int) -> str:
    return f"{onboard_prefix(run, k)}/bearings"


def onboard_probe_key(run: str, k: int) -> str:
    return f"{onboard_prefix(run, k)}/probe"


def onboard_status_key(run: str, k: int) -> str:
    return f"{onboard_prefix(run, k)}/status"


def onboard_status_selector(run: str) -> str:
    """Selector matching every drone's onboard status of a run (the simulator's tap)."""
    return f"{run_prefix(run)}/uav/*/{ONBOARD}/status"


def onboard_selector(run: str, k: int | None = None) -> str:
    """Every key of drone ``k``'s onboard bus (every drone's when ``k`` is None)."""
    if k is None:
        return f"{run_prefix(run)}/uav/*/{ONBOARD}/**"
    return f"{onboard_prefix(run, k)}/**"


def onboard_uav(key: str, run: str) -> int | None:
    """The drone whose onboard bus ``key`` belongs to (``emcon/<run>/uav/<k>/onboard/...``), or
    None for a radio key (anything else, other runs included)."""
    parts = str(key).split("/")
    if (
        len(parts) >= 6
        and parts[0] == PREFIX
        and parts[1] == run
        and parts[2] == "uav"
        and parts[3].isdigit()
        and parts[4] == ONBOARD
    ):
        k = int(parts[3])
        return k if k <= MAX_UAV_ID and str(k) == parts[3] else None
    return None


def uav_from_key(key: str) -> int | None:
    """The ``<k>`` of a ``.../uav/<k>/...`` or ``.../alive/uav/<k>`` key, or None."""
    parts = str(key).split("/")
    for i, part in enumerate(parts[:-1]):
        if part == "uav" and parts[i + 1].isdigit():
            k = int(parts[i + 1])
            return k if k <= MAX_UAV_ID else None
    return None
