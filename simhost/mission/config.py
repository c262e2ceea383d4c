"""The mission's configuration: nested frozen dataclasses, built once by the CLI.

:class:`MissionConfig` groups what ``emcon-simhost mission`` takes by the part that uses it:
:class:`NetworkConfig` (Zenoh and MAVLink endpoints), :class:`SensorConfig` (the bearing model),
:class:`CompanionsConfig` (the child processes), :class:`FleetConfig` (the simulated vehicles),
:class:`ConductorConfig` (the round clock), :class:`TimingConfig` (announced rounds or a
silent mission on the companions' own clocks), :class:`FaultsConfig` (the parsed
:class:`~simhost.faults.Fault` objects) and :class:`PlanConfig` (the schedule).
:meth:`MissionConfig.to_dict` flattens it to the keys ``report.json``'s ``config`` and the
``mission_start`` event have always had.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from protocol.formation_spec import formation_record
from protocol.geometry import PAPER_FORMATION, Formation
from protocol.ids import DEFAULT_BASE_PORT, vehicle_url

if TYPE_CHECKING:
    from simhost.faults import Fault
    from simhost.sensor import SensorModel
    from simhost.vehicle.personality import Personality

DEFAULT_ZENOH_PORT = 7447


class MissionError(RuntimeError):
    """The mission could not run (bad configuration, companions never came up, ...)."""


@dataclass(frozen=True)
class NetworkConfig:
    """Where everything talks: the run's Zenoh keys, the router, the vehicles' MAVLink ports."""

    run: str = "mission"  # Zenoh key chunk emcon/<run>/...
    zenoh_listen: str = f"tcp/127.0.0.1:{DEFAULT_ZENOH_PORT}"  # the embedded router's endpoint
    router: str | None = None  # an external router to join instead
    secure_zenoh: bool = False  # user/password and per-companion ACL on the embedded router
    signing: bool = False  # MAVLink 2 signing (a fresh key in out_dir)
    vehicle_host: str = "127.0.0.1"  # address the vehicles' TCP servers listen on
    base_port: int = DEFAULT_BASE_PORT  # FY0k listens on base_port + 10 k
    gcs_udp: str | None = None  # HOST:PORT of a ground station to stream to

    def vehicle_url(self, k: int) -> str:
        """MAVLink URL of drone ``k``'s vehicle (companions and the ground station use it)."""
        return vehicle_url(self.vehicle_host, self.base_port, k)

    def gcs_udp_address(self) -> tuple[str, int] | None:
        if not self.gcs_udp:
            return None
        host, _, port = self.gcs_udp.rpartition(":")
        return host or "127.0.0.1", int(port)


@dataclass(frozen=True)
class SensorConfig:
    """The bearing sensor (:class:`simhost.sensor.SensorModel`)."""

    noise_deg: float = 0.0  # bearing noise standard deviation
    miss_probability: float = 0.0  # chance a signal is missed
    hide_emitter_ids: bool = False  # withhold every emitter number but FY00's and FY01's
    seed: int = 1
    snapshots: int = 1  # K snapshots per round observation (needs noise_deg > 0)
    heading_drift_deg: float | None = None  # heading random walk per snapshot; None: fresh

    @property
    def heading_drift_rad(self) -> float | None:
        import math

        return None if self.heading_drift_deg is None else math.radians(self.heading_drift_deg)

    def model(self) -> SensorModel:
        import numpy as np

        from simhost.sensor import SensorModel

        return SensorModel(
            noise_std_rad=float(np.radians(self.noise_deg)),
            miss_probability=self.miss_probability,
            hide_emitter_ids=self.hide_emitter_ids,
            random_heading=self.heading_drift_deg is None,
            seed=self.seed,
        )


@dataclass(frozen=True)
class CompanionsConfig:
    """The ``emcon-companion`` child processes."""

    spawn: bool = True  # False: companions run elsewhere; the mission waits for them
    extra_args: tuple[str, ...] = ()  # appended to every companion's command line
    timeout_s: float = 30.0  # to come up (alive, ready, subscribed), also after a restart


@dataclass(frozen=True)
class FleetConfig:
    """The simulated vehicles."""

    dynamics: str = "instant"  # "instant" | "kinematic"
    altitude_m: float = 10.0  # take-off altitude, the mission altitude every vehicle holds
    autopilot: str = "ardupilot"  # the vehicles' personality (simhost.vehicle.PERSONALITIES)
    hover_error_m: float = 0.0  # std per axis of the hold error about the target, per round
    odometry_drift_m_per_round: float = 0.0  # random walk of the reported local position
    sitl: Any = None  # simhost.sitl.config.SitlConfig: real ArduCopter SITL (--vehicles sitl)

    @property
    def vehicles(self) -> str:
        """Which vehicles fly: ``sim`` (built-in) or ``sitl`` (real ArduCopter processes)."""
        return "sim" if self.sitl is None else getattr(self.sitl, "kind", "sitl")

    def personality(self) -> Personality:
        """A new personality object of :attr:`autopilot` (ValueError naming the known ones)."""
        from simhost.vehicle.registry import get_personality

        return get_personality(self.autopilot)


@dataclass(frozen=True)
class ConductorConfig:
    """The round clock."""

    round_timeout_s: float = 10.0  # wait this long for a round's reports
    resend_after_s: float | None = None  # None: 1 s in predict mode, 5 s in probe mode


TIMINGS = ("announced", "slotted")


@dataclass(frozen=True)
class TimingConfig:
    """Who keeps the rounds: the conductor, announcing each one and waiting for its reports
    (``announced``, the test harness), or every companion on its own clock (``slotted``, a silent
    mission: the mission is briefed once, then nothing is sent; docs/simhost.md)."""

    mode: str = "announced"
    slot_s: float | None = None  # slotted: slot length D (None: the documented minimum)
    guard_s: float = 0.25  # slotted: moves settled this long before a slot ends
    lead_s: float = 1.5  # slotted: slot 0 starts this long after the brief is put
    sense_period_s: float = 0.1  # slotted: a receiver's sensor repeats its observation this often

    def __post_init__(self) -> None:
        if self.mode not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {self.mode!r}")
        if self.slot_s is not None and not (self.slot_s > 2 * self.guard_s):
            raise ValueError(
                f"--slot-s {self.slot_s} must exceed twice the guard ({2 * self.guard_s:g} s)"
            )
        if not 0 <= self.guard_s < 10:
            raise ValueError(f"--guard-s must be in [0, 10), got {self.guard_s}")

    @property
    def slotted(self) -> bool:
        return self.mode == "slotted"


@dataclass(frozen=True)
class FaultsConfig:
    """The faults to inject (parsed :class:`~simhost.faults.Fault` objects, in option order)."""

    faults: tuple[Fault, ...] = ()
    seed: int = 1


@dataclass(frozen=True)
class PlanConfig:
    """The schedule: planned (GA-IADNS, GA, round-robin) or loaded from a file."""

    start: str | None = None  # table9 | random:<fraction>:<seed> | FILE; None: table9 on the
    # paper's formation, random:0.1:0 on others (simhost.planner.starts.default_start_spec)
    explore: str = "predict"
    algorithm: str = "ga-iadns"
    schedule_file: str | None = None
    rounds: int | None = None  # N_adj; None: the default (30)
    generations: int | None = None
    population: int | None = None
    seed: int = 1
    #: the ADNS search (w, h, ΔS0, N_inter) where it differs from SearchParams' defaults, as
    #: ``(field, value)`` pairs: ``--grid-w --grid-h --step0-m --n-inter``; on SITL a probe
    #: mission's smaller default (``simhost.sitl.config.SITL_PROBE_SEARCH``)
    search: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class MissionConfig:
    """Everything ``emcon-simhost mission`` takes; see :mod:`simhost.mission_cli`."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    companions: CompanionsConfig = field(default_factory=CompanionsConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)
    conductor: ConductorConfig = field(default_factory=ConductorConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    formation: Formation = field(default=PAPER_FORMATION)
    out_dir: str = "out/mission"
    json_path: str | None = None  # also write report.json here

    @property
    def run(self) -> str:
        return self.network.run

    @property
    def noisy(self) -> bool:
        """Bearing noise configured: the companions run the fused estimator (predict)."""
        return self.sensor.noise_deg > 0

    def noise_spec(self) -> Any:
        """The :class:`simhost.planner.noise_plan.NoiseSpec` of the mission (None noise-free):
        what the noise-aware planner plans for and what the companions assume."""
        import math

        from simhost.planner.noise_plan import InvalidNoiseSpec, NoiseSpec

        s, f = self.sensor, self.fleet
        if not self.noisy:
            extras = {
                "--snapshots": s.snapshots != 1,
                "--heading-drift-deg": s.heading_drift_deg is not None,
                "--hover-error-m": f.hover_error_m != 0.0,
                "--odometry-drift-m-per-round": f.odometry_drift_m_per_round != 0.0,
            }
            given = [k for k, on in extras.items() if on]
            if given:
                raise InvalidNoiseSpec(f"{', '.join(given)} need --noise-deg > 0")
            return None
        if self.timing.slotted and (f.hover_error_m > 0 or f.odometry_drift_m_per_round > 0):
            raise InvalidNoiseSpec(
                "--hover-error-m and --odometry-drift-m-per-round are for announced missions "
                "(a silent mission's slot clock does not move the vehicles' hold errors)"
            )
        return NoiseSpec(
            noise_std_rad=math.radians(s.noise_deg),
            snapshots=s.snapshots,
            hover_std_m=f.hover_error_m,
            heading_drift_rad=s.heading_drift_rad,
            miss_probability=s.miss_probability,
            sensor_seed=s.seed,
            odometry_drift_m=f.odometry_drift_m_per_round,
        )

    def to_dict(self) -> dict[str, Any]:
        """The flat dict of the mission's settings (the keys report readers know)."""
        from simhost.faults import config_values

        n, s, c, p = self.network, self.sensor, self.companions, self.plan
        from simhost.planner.starts import default_start_spec

        d: dict[str, Any] = {
            "start": p.start if p.start is not None else default_start_spec(self.formation),
            "explore": p.explore,
            "algorithm": p.algorithm,
            "schedule_file": p.schedule_file,
            "rounds": p.rounds,
            "dynamics": self.fleet.dynamics,
            "noise_deg": s.noise_deg,
            "miss_probability": s.miss_probability,
            "hide_emitter_ids": s.hide_emitter_ids,
            "signing": n.signing,
            "secure_zenoh": n.secure_zenoh,
            "spawn": c.spawn,
            "base_port": n.base_port,
            "out_dir": self.out_dir,
            "json_path": self.json_path,
            "seed": p.seed,
            "run": n.run,
            "zenoh_listen": n.zenoh_listen,
            "router": n.router,
            "altitude_m": self.fleet.altitude_m,
            "round_timeout_s": self.conductor.round_timeout_s,
            "companion_timeout_s": c.timeout_s,
            "companion_args": list(c.extra_args),
            "gcs_udp": n.gcs_udp,
            "vehicle_host": n.vehicle_host,
            "plan_generations": p.generations,
            "plan_population": p.population,
            "formation": formation_record(self.formation),
            "resend_after_s": self.conductor.resend_after_s,
            **config_values(self.faults.faults),
            "autopilot": self.fleet.autopilot,
        }
        if self.timing.slotted:  # announced missions keep the keys they always had
            d["timing"] = self.timing.mode
            d["slot_s"] = self.timing.slot_s
            d["guard_s"] = self.timing.guard_s
        if self.noisy:  # noise-free missions keep the keys they always had
            d["snapshots"] = s.snapshots
            d["heading_drift_deg"] = s.heading_drift_deg
            d["hover_error_m"] = self.fleet.hover_error_m
            d["odometry_drift_m_per_round"] = self.fleet.odometry_drift_m_per_round
        if self.fleet.sitl is not None:  # built-in missions keep the keys they always had
            d["vehicles"] = self.fleet.vehicles
            d.update(self.fleet.sitl.to_dict())
        if s.seed != p.seed:
            d["sensor_seed"] = s.seed
        if self.faults.seed != p.seed:
            d["faults_seed"] = self.faults.seed
        return d
