"""The companion's altitude rule (pure; times are passed in): which altitude to hold, and when a
target may be sent at all.

The hold altitude (above the vehicle's start point, the local NED origin) is, first found:

1. **configured**: ``--altitude-m`` (the mission altitude given to this companion);
2. **announced**: the round announcement's ``altitude_m`` (the conductor's mission altitude);
3. **settled**: the altitude the vehicle reports once it is airborne (EXTENDED_SYS_STATE
   landed_state IN_AIR) and its climb has settled (|vz| below :attr:`AltitudeRule.settle_speed_mps`
   and the altitude inside a :attr:`AltitudeRule.settle_band_m` band for
   :attr:`AltitudeRule.settle_time_s`). It is taken once per flight (forgotten when the vehicle
   reports ON_GROUND), so a companion started before takeoff waits through the climb instead of
   taking the altitude at the first armed+GUIDED it sees (the bug of 0-5 m holds).

**The ground** (the vertical frame): every altitude here is above the ground, which is at NED
down :attr:`AltitudeRule.ground_down_m` of the vehicle's local frame: 0 (ArduCopter: the local
origin is home, on the ground) until :meth:`AltitudeRule.on_home` gives HOME_POSITION.z (PX4:
the local origin is the EKF's, measured 1.8-2.2 m *below* the ground, and its height drifts;
home is set at arming, on the ground). A hold of ``a`` m is NED down ``ground_down_m - a``
(:meth:`AltitudeRule.down_of`); the companion's autopilot says whether it takes the ground from
home (:attr:`companion.autopilot.base.Autopilot.ground_from_home`).

Never a target below the floor (:attr:`AltitudeRule.min_altitude_m` above the start, default 2 m),
nor while the vehicle reports anything but IN_AIR (on the ground, taking off, landing, or no
EXTENDED_SYS_STATE yet): :meth:`AltitudeRule.readiness` says why not, :meth:`AltitudeRule.gate`
refuses such a down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from protocol.autopilot_modes import (
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
)

DEFAULT_MIN_ALTITUDE_M = 2.0
_LANDED_NAMES = {
    0: "UNDEFINED",
    MAV_LANDED_STATE_ON_GROUND: "ON_GROUND",
    MAV_LANDED_STATE_IN_AIR: "IN_AIR",
    MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
    MAV_LANDED_STATE_LANDING: "LANDING",
}


class AltitudeRefused(ValueError):
    """A target altitude the rule does not allow (below the floor, vehicle not airborne)."""


@dataclass
class AltitudeRule:
    """See the module docstring. Feed it :meth:`on_landed_state` and :meth:`on_position`."""

    configured_m: float | None = None
    min_altitude_m: float = DEFAULT_MIN_ALTITUDE_M
    settle_speed_mps: float = 0.1
    settle_band_m: float = 0.1
    settle_time_s: float = 1.0
    announced_m: float | None = field(default=None, init=False)
    settled_m: float | None = field(default=None, init=False)
    landed_state: int | None = field(default=None, init=False)
    altitude_m: float | None = field(default=None, init=False)  # the vehicle's, last reported
    vz_mps: float | None = field(default=None, init=False)
    ground_down_m: float = field(default=0.0, init=False)  # NED down of the ground (home)
    home_known: bool = field(default=False, init=False)  # a HOME_POSITION was taken
    _still_since_s: float | None = field(default=None, init=False)
    _band: tuple[float, float] = field(default=(0.0, 0.0), init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_altitude_m) and self.min_altitude_m >= 0):
            raise ValueError(f"min_altitude_m must be finite and >= 0, got {self.min_altitude_m!r}")
        if self.configured_m is not None:
            self._check_hold("configured altitude", self.configured_m)

    def _check_hold(self, what: str, altitude_m: float) -> float:
        a = float(altitude_m)
        if not math.isfinite(a):
            raise AltitudeRefused(f"{what} {altitude_m!r} is not finite")
        if a < self.min_altitude_m:
            raise AltitudeRefused(
                f"{what} {a:g} m is below the floor of {self.min_altitude_m:g} m above the start"
            )
        return a

    # ---- inputs ------------------------------------------------------------------------------
    def on_landed_state(self, landed_state: int) -> None:
        self.landed_state = int(landed_state)
        if self.landed_state == MAV_LANDED_STATE_ON_GROUND:
            self.settled_m = None  # a new flight settles again
            self._still_since_s = None

    def on_home(self, down_m: float) -> None:
        """HOME_POSITION.z: the ground's NED down in the local frame (PX4)."""
        d = float(down_m)
        if math.isfinite(d):
            self.ground_down_m = d
            self.home_known = True

    def down_of(self, altitude_m: float) -> float:
        """NED down of ``altitude_m`` above the ground."""
        return self.ground_down_m - float(altitude_m)

    def on_position(self, t_s: float, down_m: float, vz_mps: float) -> None:
        """One LOCAL_POSITION_NED (``down_m`` = z, ``vz_mps`` = vz, both NED)."""
        alt, vz = self.ground_down_m - float(down_m), float(vz_mps)
        if not (math.isfinite(alt) and math.isfinite(vz)):
            return
        self.altitude_m, self.vz_mps = alt, vz
        if self.landed_state != MAV_LANDED_STATE_IN_AIR or abs(vz) > self.settle_speed_mps:
            self._still_since_s = None
            return
        if self._still_since_s is None:
            self._still_since_s, self._band = t_s, (alt, alt)
            return
        lo, hi = min(self._band[0], alt), max(self._band[1], alt)
        if hi - lo > self.settle_band_m:
            self._still_since_s, self._band = t_s, (alt, alt)
            return
        self._band = (lo, hi)
        if self.settled_m is None and t_s - self._still_since_s >= self.settle_time_s:
            self.settled_m = alt

    def announce(self, altitude_m: float | None) -> str | None:
        """Take the round announcement's altitude; the reason when it is refused (below the
        floor), else None."""
        if altitude_m is None:
            return None
        try:
            self.announced_m = self._check_hold("announced altitude", altitude_m)
        except AltitudeRefused as exc:
            return str(exc)
        return None

    # ---- decisions ------------------------------------------------------------------------------
    @property
    def source(self) -> str | None:
        """Where the hold altitude comes from: configured, announced, settled (or None)."""
        if self.configured_m is not None:
            return "configured"
        if self.announced_m is not None:
            return "announced"
        if self.settled_m is not None:
            return "settled"
        return None

    def hold_altitude_m(self) -> float | None:
        """The altitude to hold (m above the start), or None while none is known."""
        for a in (self.configured_m, self.announced_m, self.settled_m):
            if a is not None:
                return a
        return None

    @property
    def airborne(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_IN_AIR

    def readiness(self) -> str | None:
        """Why no target may be sent now (None: targets may be sent)."""
        if self.landed_state is None:
            return "no EXTENDED_SYS_STATE (landed state) from the vehicle yet"
        if not self.airborne:
            name = _LANDED_NAMES.get(self.landed_state, str(self.landed_state))
            return f"vehicle not airborne (landed state {name}): no targets"
        hold = self.hold_altitude_m()
        if hold is None:
            at = "" if self.altitude_m is None else f" (at {self.altitude_m:.2f} m"
            if at and self.vz_mps is not None:
                at += f", climbing {-self.vz_mps:.2f} m/s"
            return f"waiting for the vehicle's climb to settle{at + ')' if at else ''}"
        if hold < self.min_altitude_m:
            return (
                f"hold altitude {hold:g} m is below the floor of {self.min_altitude_m:g} m "
                "above the start"
            )
        return None

    def gate(self, down_m: float) -> None:
        """Raise :class:`AltitudeRefused` unless a target at NED down ``down_m`` may be sent."""
        why = self.readiness()
        if why is not None:
            raise AltitudeRefused(why)
        self._check_hold("target altitude", self.ground_down_m - float(down_m))


__all__ = ["DEFAULT_MIN_ALTITUDE_M", "AltitudeRefused", "AltitudeRule"]
