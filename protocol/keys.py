"""Zenoh key expressions of one run (see ``docs/protocol.md``).

* ``emcon/<run>/round``              RoundAnnouncement (simhost conductor publishes)
* ``emcon/<run>/uav/<k>/bearings``   BearingObservation for receiver k (simhost sensor publishes)
* ``emcon/<run>/uav/<k>/probe``      queryable (simhost sensor): get payload ProbeRequest,
                                     reply BearingObservation measured where vehicle k now is
* ``emcon/<run>/uav/<k>/status``     CompanionStatus (companion k publishes)
* ``emcon/<run>/alive/uav/<k>``      liveliness token of companion k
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


def uav_from_key(key: str) -> int | None:
    """The ``<k>`` of a ``.../uav/<k>/...`` or ``.../alive/uav/<k>`` key, or None."""
    parts = str(key).split("/")
    for i, part in enumerate(parts[:-1]):
        if part == "uav" and parts[i + 1].isdigit():
            k = int(parts[i + 1])
            return k if k <= MAX_UAV_ID else None
    return None
