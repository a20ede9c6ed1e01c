"""The scenario: every section composed."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from dg_env.params import limits as lim
from dg_env.params.earth import EARTH_RADIUS_M
from dg_env.params.episode import ControlLimits, Episode, Reward
from dg_env.params.gnss import Gnss
from dg_env.params.instrument import ErrorSource, InitialErrors, Instrument
from dg_env.params.motion import Trajectory, Vehicle
from dg_env.params.units import DEG, MAX_LATITUDE_DEG
from dg_env.params.variations import FilterOptions, Mismatch, Randomize, Weave


@dataclass(frozen=True)
class Scenario:
    """A complete scenario: trajectory, instrument errors, GNSS, prior, limits, reward, episode."""

    name: str
    description: str
    instrument: Instrument = field(metadata={"yaml": "instrument"})
    vehicle: Vehicle = field(default_factory=Vehicle, metadata={"yaml": "vehicle"})
    trajectory: Trajectory = field(default_factory=Trajectory, metadata={"yaml": "trajectory"})
    gnss: Gnss = field(default_factory=Gnss, metadata={"yaml": "gnss"})
    initial: InitialErrors = field(
        default_factory=InitialErrors, metadata={"yaml": "initial_errors"}
    )
    limits: ControlLimits = field(
        default_factory=ControlLimits, metadata={"yaml": "control_limits"}
    )
    reward: Reward = field(default_factory=Reward, metadata={"yaml": "reward"})
    episode: Episode = field(default_factory=Episode, metadata={"yaml": "episode"})
    mismatch: Mismatch = field(default_factory=Mismatch, metadata={"yaml": "mismatch"})
    filter_options: FilterOptions = field(
        default_factory=FilterOptions, metadata={"yaml": "filter"}
    )
    randomize: Randomize = field(default_factory=Randomize, metadata={"yaml": "randomize"})
    # repr=False: the three-action envs (and so the reference-cost table, whose fingerprint is
    # the repr) do not depend on it; equality and hashing still compare it
    weave: Weave = field(default_factory=Weave, repr=False, metadata={"yaml": "weave"})

    def __post_init__(self) -> None:
        traj = self.trajectory
        if traj.is_set and self.vehicle.turn_rate_radps != 0.0:
            raise ValueError(
                "vehicle.turn_rate_dps: must be 0 when a trajectory is given (turn in a leg)"
            )
        speed = self.vehicle.speed_mps
        for i, leg in enumerate(traj.legs):
            if leg.kind == "stop" and speed != 0.0:
                raise ValueError(
                    f"trajectory.legs[{i}]: a 'stop' leg entered at {speed} m/s; end the leg "
                    "before it with kind: speed, speed_mps: 0"
                )
            if leg.speed_mps is not None:
                if abs(leg.speed_mps - speed) > lim.MAX_VEHICLE_ACCEL_MPS2 * leg.duration_s:
                    raise ValueError(
                        f"trajectory.legs[{i}]: a 'speed' leg from {speed} to {leg.speed_mps} "
                        f"m/s in {leg.duration_s} s exceeds {lim.MAX_VEHICLE_ACCEL_MPS2:g} m/s²"
                    )
                speed = leg.speed_mps
        h = self.episode.dt_s
        for key, src in zip(("gyro_x", "gyro_z", "accelerometer"), self.error_sources, strict=True):
            if src.random_mu_per_s * h > lim.MAX_MU_DT:
                raise ValueError(
                    f"instrument.{key}.random_mu_per_s × episode.dt_s: {src.random_mu_per_s:g} /s"
                    f" × {h:g} s = {src.random_mu_per_s * h:.4g}, more than {lim.MAX_MU_DT:g} "
                    "(the discretization loses its accuracy)"
                )
        n_steps = self.episode.n_steps
        if n_steps > lim.MAX_STEPS:
            raise ValueError(
                f"episode.duration_s / episode.dt_s: {n_steps} steps, more than {lim.MAX_STEPS}"
            )
        memory = lim.episode_memory_bytes(n_steps, not self.time_invariant, self.mismatch.is_set)
        if memory > lim.MAX_EPISODE_BYTES:
            raise ValueError(
                f"episode.duration_s / episode.dt_s: {n_steps} steps of this scenario need about "
                f"{memory / 2**20:.0f} MiB, more than {lim.MAX_EPISODE_BYTES / 2**20:.0f} MiB"
            )
        if self.randomize.is_set:
            for ok, what in (
                (
                    not traj.is_set and self.vehicle.turn_rate_radps == 0.0,
                    "no fixed trajectory (no trajectory section, vehicle.turn_rate_dps 0); "
                    "randomize.trajectory draws legs",
                ),
                (not self.mismatch.is_set, "not with a mismatch section"),
                (not self.filter_options.gating, "not with an innovation gate"),
            ):
                if not ok:
                    raise ValueError(f"randomize: {what}")
            self._check_procedural_latitude()
        if self.weave.is_set and not self.randomize.trajectory.is_set:
            raise ValueError(
                "weave: needs randomize.trajectory (the route, drawn per episode; a straight "
                "route is legs: [1, 1] with turn, speed and stop probabilities 0)"
            )

    def _check_procedural_latitude(self) -> None:
        # drawn legs move the latitude by at most V_max · T h / R: it must stay inside ±89°
        rz = self.randomize
        if not rz.trajectory.is_set:
            return
        lat = rz.latitude_rad or (self.vehicle.latitude_rad, self.vehicle.latitude_rad)
        # the fastest speed a leg reaches (dg_env.sim.procedural.speed_range)
        v_max = rz.speed_mps[1] if rz.speed_mps is not None else 1.5 * self.vehicle.speed_mps
        reach = v_max * self.episode.n_steps * self.episode.dt_s / EARTH_RADIUS_M
        worst = max(abs(lat[0]), abs(lat[1])) + reach
        if worst >= MAX_LATITUDE_DEG * DEG:
            raise ValueError(
                f"randomize.trajectory: legs at up to {v_max:g} m/s for {self.episode.n_steps} "
                f"steps reach latitude {worst / DEG:.3g} deg from the drawn ones, beyond "
                f"±{MAX_LATITUDE_DEG:g} deg (narrow latitude_deg or speed_mps, or shorten "
                "the episode)"
            )

    @property
    def n_steps(self) -> int:
        """Number of steps in an episode."""
        return self.episode.n_steps

    @property
    def error_sources(self) -> tuple[ErrorSource, ErrorSource, ErrorSource]:
        """The three error sources in state order: gyro X, gyro Z, accelerometer."""
        ins = self.instrument
        return (ins.gyro_x, ins.gyro_z, ins.accelerometer)

    @property
    def filter_is_exact(self) -> bool:
        """True when every initial state is drawn from the filter's own prior (``nominal``).

        Then the Kalman filter is the exact conditional mean and KF + LQG is the proven
        optimum of the quadratic cost; with fixed systematic values (``paper``) it is not, nor
        with GNSS faults the filter does not model or an innovation gate (a nonlinear filter).
        A randomized scenario is not either: even where its filter knows the drawn values, the
        ``lqg`` agent is built on the nominal run, so there is no proven optimum to compare to.
        """
        return (
            not self.mismatch.is_set
            and not self.gnss.has_faults
            and not self.randomize.is_set
            and not self.filter_options.gating
            and all(src.systematic_truth == "prior" for src in self.error_sources)
        )

    @property
    def time_invariant(self) -> bool:
        """True when the model matrices are the same at every step (no turn, no trajectory)."""
        return self.vehicle.turn_rate_radps == 0.0 and not self.trajectory.is_set

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level sections replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)
