"""The truth's model where it differs from the filter's (a scenario's ``mismatch`` section).

The filter always runs the scenario's own model (:func:`dg_env.physics.discretize.model_sequence`).
The truth runs :func:`truth_model`: the same object when the scenario has no mismatch (every
bundled scenario but ``mismatch``), otherwise a model with

- gyro drifts ``drift_factor`` times the filter's: the systematic values (their truth and,
  for ``systematic_truth: prior``, their spread) and the Gauss-Markov RMS of X and Z;
- a torquer scale-factor error ε on the compensation of the trihedron rates, which leaves
  the residual rates ε ω_ξ in β̇ and ε ω_ζ in γ̇ (a known input the filter does not model);
- the vehicle's own acceleration in the accelerometer signal y1 (the paper neglects it for
  land vehicles): the specific force along the spin axis H, turned by γ from north, is
  a_N cos γ − a_E sin γ ≈ a_N − a_E γ.

Notes
-----
Truth step with the residual input d_k and the measurement offset c_{k+1}:

.. math::

    x_{k+1} = \\Phi_t x_k + \\Gamma_t (u_k + d_k) + L_t z_k, \\qquad
    d_k = \\varepsilon\\,[\\omega_\\xi,\\ \\omega_\\zeta,\\ 0](t_k + h/2),

    y_{k+1} = H_t x_{k+1} + [a_N(t_{k+1}),\\ 0] + \\sigma_y e_{k+1}, \\qquad
    (H_t)_{y_1,\\gamma} = -a_E(t_{k+1}),

with Φ_t, Γ_t, L_t of the truth's drifts. The fused step
(:func:`dg_env.physics.truth.step_matrix`) takes the offset
:math:`[\\Gamma_t d_k;\\ H_t \\Gamma_t d_k + c_{k+1}]` as an added vector.

References
----------
``docs/model.md``, "Tilt and heading error" (the compensation of ω_ξ and ω_ζ) and "Velocity
error and the levelling loop" (the accelerometer model without vehicle acceleration).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dg_env.params import ErrorSource, Scenario
from dg_env.physics.discretize import ModelSequence, model_sequence
from dg_env.physics.kinematics import kinematics, vehicle_acceleration
from dg_env.physics.model import StateIndex, trihedron_rates
from dg_env.physics.truth import InitialLaw, initial_law

Array = NDArray[np.float64]


def truth_scenario(scenario: Scenario) -> Scenario:
    """The scenario whose instrument is the truth's: gyro drifts scaled by ``drift_factor``."""
    f = scenario.mismatch.drift_factor
    if f == 1.0:
        return scenario
    ins = scenario.instrument

    def scaled(src: ErrorSource) -> ErrorSource:
        return dataclasses.replace(
            src, systematic=f * src.systematic, random_rms=f * src.random_rms
        )

    instrument = dataclasses.replace(ins, gyro_x=scaled(ins.gyro_x), gyro_z=scaled(ins.gyro_z))
    return scenario.replace(instrument=instrument)


class TruthModel(NamedTuple):
    """What the truth propagates with (the filter's model where there is no mismatch)."""

    model: ModelSequence
    """Φ_t, Γ_t, L_t, H_t, R of the truth (``H`` includes −a_E on γ if acceleration is sensed)."""
    law: InitialLaw
    """Truth's initial law (mean, std) with the filter's x̂0 and P0."""
    offset: Array | None
    """(T, 11) added to [x_{k+1}; y_{k+1}] each step, or None (no deterministic input)."""


@functools.lru_cache(maxsize=64)
def truth_model(scenario: Scenario) -> TruthModel:
    """The truth's model, initial law and per-step offsets for ``scenario`` (cached)."""
    filt = model_sequence(scenario)
    law = initial_law(scenario)
    mm = scenario.mismatch
    if not mm.is_set:
        return TruthModel(model=filt, law=law, offset=None)
    tsc = truth_scenario(scenario)
    seq = model_sequence(tsc)
    tl = initial_law(tsc)
    law = InitialLaw(
        truth_mean=tl.truth_mean, truth_std=tl.truth_std, x0_filter=law.x0_filter, P0=law.P0
    )
    T, h = scenario.n_steps, scenario.episode.dt_s
    t_nodes = np.arange(T + 1) * h
    H = np.array(seq.H)
    offset = np.zeros((T, 11))
    if mm.vehicle_acceleration_sensed:
        acc = vehicle_acceleration(scenario, t_nodes[1:])
        # y1 = g β + δa − a_E γ + a_N: −a_E on γ in H_t, a_N as an offset
        H[:, 0, StateIndex.GAMMA] = -acc.a_east_mps2
        offset[:, 9] = acc.a_north_mps2
    if mm.gyro_scale_factor != 0.0:
        mid = t_nodes[:-1] + 0.5 * h
        kin = kinematics(scenario, mid)
        rates = trihedron_rates(kin.latitude_rad, kin.v_north_mps, kin.v_east_mps)
        d = np.zeros((T, 3))
        # residual of the compensation: ε ω_ξ on β̇, ε ω_ζ on γ̇
        d[:, 0] = mm.gyro_scale_factor * rates.omega_xi
        d[:, 1] = mm.gyro_scale_factor * rates.omega_zeta
        Gd = np.einsum("tij,tj->ti", np.broadcast_to(seq.Gamma, (T, 9, 3)), d)
        offset[:, :9] = Gd
        offset[:, 9:] += np.einsum("tij,tj->ti", H, Gd)
    H.setflags(write=False)
    offset.setflags(write=False)
    model = seq._replace(H=H, time_invariant=bool(seq.time_invariant and np.all(H == H[0])))
    return TruthModel(model=model, law=law, offset=offset if offset.any() else None)
