"""Planning for noisy bearings: what the noise is (:class:`NoiseSpec`) and what a noisy plan
predicts (:class:`NoisePrediction`, the ``"noise"`` record of a plan's JSON). Pure.

``plan(..., noise=NoiseSpec(...))`` (:mod:`simhost.planner.plan`):

* **predict** (the live companion then runs :mod:`companion.estimation`): the schedule is chosen
  on the expected final error under noise (:func:`simhost.planner.noise_search.noise_aware_codes`:
  the GA on the covariance-model fitness, then a coordinate-descent polish; ``round-robin`` keeps
  its schedule), and the predicted trajectory is the seeded closed-loop noisy mission
  (:func:`simhost.planner.noisy.simulate_noisy_mission` with the sensor seed), whose estimates
  and covariances the record carries;
* **probe** (today's behaviour, unchanged): the schedule is chosen as without noise, and the
  predicted trajectory is the seeded noisy probe simulation
  (:func:`simhost.planner.probe_noisy.simulate_noisy_probe`); a probe round has no fused
  estimate, so the estimates are absent (null).

Both record the Cramér-Rao bound of the chosen schedule per drone
(:func:`companion.estimation.crlb_rms_m` at sigma and K, emitters exact at their desired places).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.estimation import NetworkModel, crlb_rms_m, expected_rms_m
from companion.explore import PredictMode, ProbeMode
from companion.peje.params import SearchParams
from protocol.geometry import Formation
from simhost.planner.encoding import gene_table
from simhost.planner.noise_fitness import final_covariances, soft_max_error_m
from simhost.planner.noise_search import DEFAULT_POLISH_SWEEPS, NoiseSearch
from simhost.planner.noisy import NoisyMission, NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.probe_noisy import ProbeNoise, simulate_noisy_probe

FloatArray = NDArray[np.float64]

#: ``NoisePrediction.fitness`` values.
FITNESS_MODEL = "covariance-model"  # the expected final error (simhost.planner.noise_fitness)
FITNESS_NOISE_FREE = "noise-free"  # the mode's own noise-free fitness (probe), or round-robin


class InvalidNoiseSpec(ValueError):
    """Noise options that cannot be planned for; names the option and the value."""


@dataclass(frozen=True)
class NoiseSpec:
    """The bearing noise a plan is made for (SI units; the CLI takes degrees).

    ``noise_std_rad`` > 0 the bearing noise; ``snapshots`` K per round; ``hover_std_m`` every
    vehicle's position wander per round and axis; ``heading_drift_rad`` the random walk of the
    heading between a round's snapshots (None: a fresh uniform heading per snapshot, the
    sensor's default); ``miss_probability`` the chance a signal is missed; ``sensor_seed`` the
    mission's sensor seed (None: the plan's seed, as ``emcon-simhost mission`` defaults it);
    ``polish_sweeps`` the schedule polish's sweep limit (0: the GA alone);
    ``odometry_drift_m`` the random walk per round and axis of every vehicle's reported local
    position (:mod:`simhost.hover`).
    """

    noise_std_rad: float
    snapshots: int = 1
    hover_std_m: float = 0.0
    heading_drift_rad: float | None = None
    miss_probability: float = 0.0
    sensor_seed: int | None = None
    polish_sweeps: int = DEFAULT_POLISH_SWEEPS
    odometry_drift_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.odometry_drift_m) and self.odometry_drift_m >= 0):
            raise InvalidNoiseSpec(
                f"odometry drift must be finite and >= 0, got {self.odometry_drift_m}"
            )
        if not (math.isfinite(self.noise_std_rad) and self.noise_std_rad > 0):
            raise InvalidNoiseSpec(f"noise std must be finite and > 0, got {self.noise_std_rad}")
        if not (isinstance(self.snapshots, int) and self.snapshots >= 1):
            raise InvalidNoiseSpec(f"snapshots must be an integer >= 1, got {self.snapshots!r}")
        if not (math.isfinite(self.hover_std_m) and self.hover_std_m >= 0):
            raise InvalidNoiseSpec(f"hover error must be finite and >= 0, got {self.hover_std_m}")
        d = self.heading_drift_rad
        if d is not None and not (math.isfinite(d) and d >= 0):
            raise InvalidNoiseSpec(f"heading drift must be finite and >= 0, got {d}")
        if not (math.isfinite(self.miss_probability) and 0 <= self.miss_probability < 1):
            raise InvalidNoiseSpec(
                f"miss probability must be in [0, 1), got {self.miss_probability}"
            )
        s = self.sensor_seed
        if s is not None and not (isinstance(s, int) and s >= 0):
            raise InvalidNoiseSpec(f"sensor seed must be an integer >= 0, got {s!r}")
        if self.polish_sweeps < 0:
            raise InvalidNoiseSpec(f"polish sweeps must be >= 0, got {self.polish_sweeps}")

    def mission_config(self, formation: Formation, float32_transport: bool) -> NoisyMissionConfig:
        """The closed-loop noisy mission of the estimator (defaults for everything else)."""
        return NoisyMissionConfig(
            noise_std_rad=self.noise_std_rad,
            snapshots=self.snapshots,
            heading_drift_rad=self.heading_drift_rad,
            hover_std_m=self.hover_std_m,
            miss_probability=self.miss_probability,
            formation=formation,
            float32_transport=float32_transport,
            odometry_drift_m=self.odometry_drift_m,
        )

    def network_model(self, formation: Formation) -> NetworkModel:
        """The covariance model the noise-aware fitness plans with: the estimator's own."""
        return self.mission_config(formation, False).network_model()

    def probe_noise(self) -> ProbeNoise:
        """The noisy probe simulation's sensor (the heading is drawn as the mission's is)."""
        return ProbeNoise(
            noise_std_rad=self.noise_std_rad,
            miss_probability=self.miss_probability,
            hover_std_m=self.hover_std_m,
            random_heading=self.heading_drift_rad is None,
        )


def _finite_or_none(a: Any) -> Any:
    """Nested lists of an array with NaN / inf as None (JSON has neither)."""
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 0:
        v = float(arr)
        return v if math.isfinite(v) else None
    return [_finite_or_none(x) for x in arr]


@dataclass(frozen=True, eq=False)
class NoisePrediction:
    """What a noisy plan predicts besides the trajectory (module docstring).

    ``crlb_rms_m`` (N,) per-drone bound (inf for FY00 and FY01, which never receive);
    ``expected_rms_m`` (N,) the covariance model's final per-drone RMS (predict only) and
    ``expected_error_m`` its soft maximum, the fitness the schedule was chosen on
    (``ga_expected_error_m`` the GA's best before the polish); ``estimate_xy`` (R, N, 2) and
    ``estimate_cov_m2`` (R, N, 2, 2) each receiver's fused estimate of its position during
    every round and its covariance (NaN where it did not receive), ``status`` (R, N) the fusion
    status ("" when not receiving), ``moved`` (R, N) whether it changed its target: the seeded
    closed-loop simulation (predict only; None for probe).
    """

    spec: NoiseSpec
    explore: str
    sensor_seed: int
    fitness: str
    crlb_rms_m: FloatArray
    snapshots_per_round: int
    expected_rms_m: FloatArray | None = None
    expected_error_m: float | None = None
    ga_expected_error_m: float | None = None
    polish_sweeps: int = 0
    estimate_xy: FloatArray | None = None
    estimate_cov_m2: FloatArray | None = None
    status: tuple[tuple[str, ...], ...] | None = None
    moved: NDArray[np.bool_] | None = None

    @property
    def crlb_worst_m(self) -> float:
        """The worst receiving drone's bound."""
        b = self.crlb_rms_m[np.isfinite(self.crlb_rms_m)]
        return float(b.max()) if b.size else math.inf

    @classmethod
    def of_mission(
        cls,
        spec: NoiseSpec,
        explore: str,
        sensor_seed: int,
        fitness: str,
        crlb: FloatArray,
        mission: NoisyMission,
        expected_rms: FloatArray,
        expected_error_m: float,
        ga_expected_error_m: float | None,
        polish_sweeps: int,
    ) -> NoisePrediction:
        return cls(
            spec=spec,
            explore=explore,
            sensor_seed=sensor_seed,
            fitness=fitness,
            crlb_rms_m=crlb,
            snapshots_per_round=spec.snapshots,
            expected_rms_m=expected_rms,
            expected_error_m=expected_error_m,
            ga_expected_error_m=ga_expected_error_m,
            polish_sweeps=polish_sweeps,
            estimate_xy=mission.estimate_xy,
            estimate_cov_m2=mission.estimate_cov_m2,
            status=mission.status,
            moved=mission.moved,
        )

    def to_json_dict(self) -> dict[str, Any]:
        """The plan JSON's ``"noise"`` record (docs/noise.md, "Planning for noise")."""
        s = self.spec
        drift = s.heading_drift_rad
        out: dict[str, Any] = {
            "noise_deg": math.degrees(s.noise_std_rad),
            "noise_std_rad": s.noise_std_rad,
            "snapshots": s.snapshots,
            "hover_error_m": s.hover_std_m,
            "heading_drift_deg": None if drift is None else math.degrees(drift),
            "miss_probability": s.miss_probability,
            "sensor_seed": self.sensor_seed,
            "estimator": "fused" if self.estimate_xy is not None else "probe",
            "fitness": self.fitness,
            "polish_sweeps": self.polish_sweeps,
            "expected_error_m": self.expected_error_m,
            "ga_expected_error_m": self.ga_expected_error_m,
            "expected_rms_m": None
            if self.expected_rms_m is None
            else _finite_or_none(self.expected_rms_m),
            "crlb_rms_m": _finite_or_none(self.crlb_rms_m),
            "crlb_worst_m": self.crlb_worst_m,
            "estimate_xy": None if self.estimate_xy is None else _finite_or_none(self.estimate_xy),
            "estimate_cov_m2": None
            if self.estimate_cov_m2 is None
            else _finite_or_none(self.estimate_cov_m2),
            "status": None if self.status is None else [list(r) for r in self.status],
            "moved": None if self.moved is None else np.asarray(self.moved).tolist(),
        }
        if s.odometry_drift_m > 0:  # plans without it keep their keys
            out["odometry_drift_m"] = s.odometry_drift_m
        return out


def predict_noisy(
    start_xy: FloatArray,
    codes: NDArray[np.int64],
    explore: str,
    search: SearchParams,
    formation: Formation,
    float32_transport: bool,
    spec: NoiseSpec,
    plan_seed: int,
    chosen: NoiseSearch | None = None,
) -> tuple[FloatArray, NoisePrediction]:
    """The noisy plan's trajectory (R+1, N, 2) and record for the chosen gene ``codes`` (R,)
    (module docstring); ``chosen`` the noise-aware search that chose them, if any."""
    table = gene_table(formation)
    schedule = table.schedule(codes)
    seed = plan_seed if spec.sensor_seed is None else spec.sensor_seed
    crlb = crlb_rms_m(schedule, spec.noise_std_rad, spec.snapshots, formation)
    if explore == ProbeMode.name:
        traj = simulate_noisy_probe(
            start_xy, codes, search, formation, [seed], spec.probe_noise(), float32_transport
        )[0]
        return traj, NoisePrediction(spec, explore, seed, FITNESS_NOISE_FREE, crlb, spec.snapshots)
    if explore != PredictMode.name:
        raise InvalidNoiseSpec(
            f"planning for noise is defined for the {PredictMode.name} and {ProbeMode.name} "
            f"explore modes, not {explore}"
        )
    cfg = spec.mission_config(formation, float32_transport)
    mission = simulate_noisy_mission(start_xy, schedule, cfg, seed)
    model = cfg.network_model()
    own = final_covariances(np.asarray(codes, dtype=np.int64)[None], model)
    return mission.positions_xy, NoisePrediction.of_mission(
        spec,
        explore,
        seed,
        FITNESS_MODEL if chosen is not None else FITNESS_NOISE_FREE,
        crlb,
        mission,
        expected_rms_m(own[0]),
        float(soft_max_error_m(own, model)[0]),
        None if chosen is None else chosen.ga_error_m,
        0 if chosen is None else chosen.polish_sweeps,
    )
