"""A fleet of simulated vehicles (:class:`Fleet`): N vehicles, one TCP server each, one I/O loop."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from protocol.ids import DEFAULT_BASE_PORT, vehicle_port
from protocol.mavlink import TlogWriter
from simhost.vehicle.ardupilot import ArduCopter
from simhost.vehicle.gcs_udp import GcsUdpEndpoint
from simhost.vehicle.kinematics import SimVehicle
from simhost.vehicle.loop import IoLoop
from simhost.vehicle.personality import Personality
from simhost.vehicle.server import VehicleServer


class Fleet:
    """N vehicles, one TCP server each on ``base_port + 10*k``, all on one :class:`IoLoop`.

    ``personality``: the autopilot every vehicle behaves like (default ArduCopter; one object
    shared by all vehicles, see :mod:`simhost.vehicle.registry`).
    ``gcs_udp``: one ground-station UDP endpoint for every vehicle
    (:class:`~simhost.vehicle.gcs_udp.GcsUdpEndpoint`: two-way, answers come back to the GCS).
    """

    def __init__(
        self,
        origins_xy: Sequence[Sequence[float]],
        *,
        base_port: int = DEFAULT_BASE_PORT,
        dynamics: str = "instant",
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        gcs_udp: tuple[str, int] | None = None,
        host: str = "127.0.0.1",
        altitude_m: float = 0.0,
        vehicle_kwargs: dict[str, Any] | None = None,
        personality: Personality | None = None,
    ) -> None:
        self.base_port = base_port
        self.loop = IoLoop("fleet-io")
        self.personality: Personality = personality if personality is not None else ArduCopter()
        self.vehicles = [
            SimVehicle(
                k,
                origin,
                dynamics=dynamics,
                altitude_m=altitude_m,
                personality=self.personality,
                **(vehicle_kwargs or {}),
            )
            for k, origin in enumerate(origins_xy)
        ]
        self.gcs_endpoint = (
            GcsUdpEndpoint(gcs_udp, self.loop, signing_key=signing_key, tlog=tlog)
            if gcs_udp is not None
            else None
        )
        self.servers = [
            VehicleServer(
                v,
                vehicle_port(base_port, v.drone_id),
                signing_key=signing_key,
                tlog=tlog,
                host=host,
                loop=self.loop,
                gcs_endpoint=self.gcs_endpoint,
            )
            for v in self.vehicles
        ]
        self.host = host

    def url(self, drone_id: int) -> str:
        return f"tcp:{self.host}:{vehicle_port(self.base_port, drone_id)}"

    def __len__(self) -> int:
        return len(self.vehicles)

    def __getitem__(self, drone_id: int) -> SimVehicle:
        return self.vehicles[drone_id]

    def __iter__(self) -> Iterator[SimVehicle]:
        return iter(self.vehicles)

    def start(self) -> None:
        self.loop.start()
        started: list[VehicleServer] = []
        try:
            if self.gcs_endpoint is not None:
                self.gcs_endpoint.open()
            for s in self.servers:
                s.start()
                started.append(s)
        except OSError:
            for s in started:
                s.close()
            if self.gcs_endpoint is not None:
                self.gcs_endpoint.close()
            self.loop.close()
            raise

    def close(self) -> None:
        for s in self.servers:
            s.close()
        if self.gcs_endpoint is not None:
            self.gcs_endpoint.close()
        self.loop.close()

    def __enter__(self) -> Fleet:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def counters(self) -> list[dict[str, int]]:
        return [v.counters for v in self.vehicles]


__all__ = ["Fleet"]
