"""Property: every scenario the loader accepts inside the schema's ranges runs finite.

The strategy is built from the params' metadata (``tests/scenario_schema.py``): each key is
drawn inside its documented range (ends, floors, uniform and log-uniform values) or left to
the base scenario, with the cross-field rules the loader enforces (legs only without a turn
rate, a stop entered at 0 m/s, randomize only on straight runs without a mismatch or a gate, a
gate before its consecutive limit). Over a short episode of every scenario it accepts, with
actions at the action Box's corners and inside it, observations are finite and inside the
observation Box and rewards finite, in the vector env (which the single env equals bit for
bit, ``tests/envs/test_vector_env.py``).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scenario_schema import FieldSpec, scenario_fields

from dg_env.envs.vector import DirectionalGyroVectorEnv
from dg_env.envs.weave import WeaveVectorEnv
from dg_env.params import limits as lim
from dg_env.scenarios import ScenarioError, load_scenario
from dg_env.sim.plan import compile_scenario
from dg_env.task.spaces import OBS_LOG_SIGMA

FIELDS = {f.dotted: f for f in scenario_fields()}
MAX_TEST_STEPS = 120
"""Episodes drawn here have 10 … 120 steps (of any h in the range): a short episode each."""
STEPS_RUN = 40
TABLE = "_table"
"""Where a drawn document carries its CSV table's text (written beside it, not in the YAML)."""
N_ENVS = 3
CORNERS = np.array([[x, z, v] for x in (-1, 1) for z in (-1, 1) for v in (-1, 1)], np.float32)


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="dgprop") as d:
        yield Path(d)


def test_every_numeric_field_is_bounded() -> None:
    """Each number of the schema has a finite range (the premise of the property below)."""
    for spec in FIELDS.values():
        if spec.numeric:
            assert spec.lo is not None and spec.hi is not None, spec.dotted
            assert math.isfinite(spec.lo) and math.isfinite(spec.hi), spec.dotted
            assert spec.lo < spec.hi, spec.dotted


def _low_high(spec: FieldSpec) -> tuple[float, float, bool, bool]:
    assert spec.lo is not None and spec.hi is not None
    if spec.floor is not None:
        return max(spec.lo, spec.floor), spec.hi, False, spec.hi_open
    return spec.lo, spec.hi, spec.lo_open, spec.hi_open


def number(spec: FieldSpec, lo: float | None = None, hi: float | None = None) -> Any:
    """Values inside a field's range (optionally narrowed): its ends, uniform, log-uniform."""
    low, high, lo_open, hi_open = _low_high(spec)
    low = low if lo is None else max(low, lo)
    high = high if hi is None else min(high, hi)
    options = [st.floats(low, high, exclude_min=lo_open, exclude_max=hi_open)]
    ends = [v for v, is_open in ((low, lo_open), (high, hi_open)) if not is_open]
    if ends:
        options.append(st.sampled_from(ends))
    if low > 0 or (low == 0 and high > 1e-6):
        a = math.log10(max(low, 1e-6 * high))
        b = math.log10(high)
        options.append(
            st.floats(a, b).map(lambda e: 10.0**e).filter(lambda v: low < v < high or v in ends)
        )
    return st.one_of(*options)


def _maybe(draw: Any, spec: FieldSpec, p_omit: float = 0.3, **narrow: float) -> Any:
    if draw(st.floats(0, 1)) < p_omit:
        return None
    return draw(number(spec, **narrow))


def _put(doc: dict[str, Any], dotted: str, value: Any) -> None:
    if value is None:
        return
    *sections, key = dotted.split(".")
    node = doc
    for part in sections:
        node = node.setdefault(part, {})
    node[key] = value


MODES = ("straight", "turn", "legs", "csv", "randomize")


@st.composite
def scenario_documents(draw: Any, modes: tuple[str, ...] = MODES) -> dict[str, Any]:
    """A scenario file's content (a mapping) inside the schema's ranges."""
    mode = draw(st.sampled_from(modes))
    doc: dict[str, Any] = {"extends": draw(st.sampled_from(["paper", "nominal"]))}
    # the plain numbers of every section but those with cross-field rules
    special = ("vehicle.turn_rate_dps", "episode.", "trajectory.", "randomize.", "filter.")
    special += ("gnss.outages", "mismatch.", "weave.")  # a weave needs randomize.trajectory
    # the episode first: h in its range, 10 … MAX_TEST_STEPS steps; μ h ≤ MAX_MU_DT
    dt = draw(number(FIELDS["episode.dt_s"]))
    n = draw(st.integers(lim.MIN_STEPS, MAX_TEST_STEPS))
    for dotted, spec in FIELDS.items():
        if dotted.startswith(special) or (not spec.numeric and spec.kind != "literal"):
            continue
        if spec.kind == "literal":
            if draw(st.booleans()):
                _put(doc, dotted, draw(st.sampled_from(spec.choices)))
            continue
        narrow = {"hi": lim.MAX_MU_DT / dt * (1 - 1e-9)} if spec.key == "random_mu_per_s" else {}
        _put(doc, dotted, _maybe(draw, spec, **narrow))
    _put(doc, "episode.dt_s", dt)
    _put(doc, "episode.duration_s", dt * n)
    _put(doc, "episode.divergence_limit_deg", _maybe(draw, FIELDS["episode.divergence_limit_deg"]))
    if mode == "turn":
        _put(doc, "vehicle.turn_rate_dps", draw(number(FIELDS["vehicle.turn_rate_dps"])))
    if mode == "legs":
        doc.setdefault("vehicle", {})["turn_rate_dps"] = 0.0
        doc["trajectory"] = {"legs": draw(_legs(doc["vehicle"].get("speed_mps", 20.0)))}
    if mode == "csv":
        doc.setdefault("vehicle", {})["turn_rate_dps"] = 0.0
        doc["trajectory"] = {"csv": "drawn.csv", TABLE: draw(_table(dt * n))}
    if draw(st.booleans()):
        doc.setdefault("gnss", {})["outages"] = draw(st.lists(_outage(), max_size=2))
    if mode == "randomize":
        doc.setdefault("vehicle", {})["turn_rate_dps"] = 0.0
        doc["randomize"] = draw(_randomize())
    else:
        if draw(st.booleans()):
            doc["mismatch"] = {
                k: _maybe(draw, FIELDS[f"mismatch.{k}"], 0.4)
                for k in ("drift_factor", "gyro_scale_factor_ppm")
            }
            doc["mismatch"]["vehicle_acceleration_sensed"] = draw(st.booleans())
            doc["mismatch"] = {k: v for k, v in doc["mismatch"].items() if v is not None}
        if draw(st.booleans()):
            gate: dict[str, Any] = {
                "gate_probability": draw(number(FIELDS["filter.gate_probability"]))
            }
            if draw(st.booleans()):
                gate["gate_max_consecutive"] = draw(st.integers(1, lim.MAX_STEPS))
            doc["filter"] = gate
    return doc


STRAIGHT_ROUTE = {"legs": [1, 1], "turn_probability": 0.0, "speed_probability": 0.0}
STRAIGHT_ROUTE["stop_probability"] = 0.0


@st.composite
def weave_documents(draw: Any) -> dict[str, Any]:
    """A weave scenario: a randomized document on a straight procedural route (what the
    section needs), its weave keys drawn inside their ranges (the rate limit always)."""
    doc = draw(scenario_documents(modes=("randomize",)))
    doc["randomize"]["trajectory"] = dict(STRAIGHT_ROUTE)
    weave = {"heading_rate_limit_dps": draw(number(FIELDS["weave.heading_rate_limit_dps"]))}
    for key in ("route_ref_m", "route_weight"):
        _put(weave, key, _maybe(draw, FIELDS[f"weave.{key}"]))
    doc["weave"] = weave
    return doc


@st.composite
def _legs(draw: Any, speed: float) -> list[dict[str, Any]]:
    legs: list[dict[str, Any]] = []
    duration = FIELDS["trajectory.legs[0].duration_s"]
    for kind in draw(
        st.lists(st.sampled_from(["straight", "turn", "speed", "stop"]), min_size=1, max_size=4)
    ):
        if kind == "stop" and speed != 0.0:
            # a stop is entered at 0 m/s: brake first, within the acceleration limit
            brake = speed / lim.MAX_VEHICLE_ACCEL_MPS2
            legs.append(
                {"kind": "speed", "speed_mps": 0.0, "duration_s": draw(number(duration, lo=brake))}
            )
            speed = 0.0
        leg: dict[str, Any] = {"kind": kind}
        if kind == "turn":
            rate = draw(number(FIELDS["trajectory.legs[0].turn_rate_dps"]))
            least = lim.MIN_TURN_RATE_DPS
            leg["turn_rate_dps"] = rate if abs(rate) >= least else math.copysign(least, rate)
        if kind == "speed":
            new = draw(number(FIELDS["trajectory.legs[0].speed_mps"]))
            leg["speed_mps"] = new
            least = abs(new - speed) / lim.MAX_VEHICLE_ACCEL_MPS2
            leg["duration_s"] = (
                draw(number(duration, lo=least)) if least > 0 else draw(number(duration))
            )
            speed = new
        else:
            leg["duration_s"] = draw(number(duration))
        legs.append(leg)
    return legs


@st.composite
def _table(draw: Any, duration: float) -> str:
    """A trajectory CSV reaching ``duration``, inside the table's bounds and slope limits."""
    with_latitude = draw(st.booleans())
    rows = ["time_s,heading_deg,speed_mps" + (",latitude_deg" if with_latitude else "")]
    t, heading, speed = 0.0, draw(st.floats(-360, 360)), draw(st.floats(0, lim.MAX_SPEED_MPS))
    for k in range(draw(st.integers(2, 6))):
        if k:
            # the last row at or past the episode's end
            step = duration if k == 5 else draw(st.floats(1e-3, duration))
            t = t + step
            turn = 0.999 * lim.MAX_TURN_RATE_DPS * min(step, 3.0)
            heading += draw(st.floats(-turn, turn))
            change = 0.999 * lim.MAX_VEHICLE_ACCEL_MPS2 * step
            speed = min(max(speed + draw(st.floats(-change, change)), 0.0), lim.MAX_SPEED_MPS)
        row = f"{t!r},{heading!r},{speed!r}"
        if with_latitude:
            row += f",{draw(st.floats(-88.99, 88.99))!r}"
        rows.append(row)
    if t < duration:
        rows.append(f"{t + duration!r},{heading!r},{speed!r}" + (",0.0" if with_latitude else ""))
    return "\n".join(rows) + "\n"


@st.composite
def _outage(draw: Any) -> dict[str, Any]:
    return {
        "start_s": draw(number(FIELDS["gnss.outages[0].start_s"])),
        "duration_s": draw(number(FIELDS["gnss.outages[0].duration_s"])),
    }


@st.composite
def _randomize(draw: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("latitude_deg", "heading_deg", "speed_mps", "drift_scale", "noise_scale"):
        if draw(st.booleans()):
            spec = FIELDS[f"randomize.{key}"]
            a, b = sorted((draw(number(spec)), draw(number(spec))))
            out[key] = [a, b]
    if not out:
        out["speed_mps"] = [0.0, lim.MAX_SPEED_MPS]
    out["filter_knows_levels"] = draw(st.booleans())
    return out


def _corners(width: int) -> np.ndarray:
    # every corner of the action Box [-1, 1]^width
    grid = np.array(np.meshgrid(*[(-1.0, 1.0)] * width, indexing="ij"))
    return grid.reshape(width, -1).T.astype(np.float32)


def _check_run(env: Any, seed: int, steps: int = STEPS_RUN) -> None:
    space = env.single_observation_space
    width = env.single_action_space.shape[0]
    corners = CORNERS if width == 3 else _corners(width)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    for k in range(steps):
        if k < len(corners):
            actions = np.repeat(corners[k][None], N_ENVS, axis=0)
        else:
            corner = corners[rng.integers(len(corners), size=N_ENVS)]
            inside = rng.uniform(-1, 1, size=(N_ENVS, width)).astype(np.float32)
            actions = np.where(rng.random((N_ENVS, 1)) < 0.5, corner, inside)
        obs, reward, _, _, info = env.step(actions)
        assert np.all(np.isfinite(reward)), (k, reward)
        rows.append(obs)
        if "final_obs" in info:
            rows += [o for o, m in zip(info["final_obs"], info["_final_obs"], strict=True) if m]
    for row in np.vstack(rows):
        assert np.all(np.isfinite(row)), row
        assert space.contains(row.astype(np.float32)), row


@settings(  # max_examples from the profile: 300, or 30 in the fast tier (tests/conftest.py)
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(doc=scenario_documents(), seed=st.integers(0, 2**31 - 1), v1=st.booleans())
def test_accepted_scenarios_run_finite_inside_the_boxes(
    workdir: Path, doc: dict[str, Any], seed: int, v1: bool
) -> None:
    # v0's observation, or v1's with the limit entries (25–27) and their Box
    scenario = _load_drawn(workdir, doc)
    env = DirectionalGyroVectorEnv(num_envs=N_ENVS, scenario=scenario, observe_limits=v1)
    try:
        _check_run(env, seed)
    finally:
        env.close()


@settings(  # a third of the profile's examples (100, or 10 in the fast tier): each builds a
    # procedural route model; 100 still draw every weave key at its ends
    max_examples=max(10, settings().max_examples // 3),
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(doc=weave_documents(), seed=st.integers(0, 2**31 - 1))
def test_accepted_weave_scenarios_run_finite_inside_the_boxes(
    workdir: Path, doc: dict[str, Any], seed: int
) -> None:
    # the weave env: four actions (the corners of [-1, 1]^4 first), its 31 observations
    scenario = _load_drawn(workdir, doc)
    try:
        env = WeaveVectorEnv(N_ENVS, scenario)
    except ValueError as exc:
        # a known limit, found by this property: at long steps (h ≈ 50 s) with speeds to
        # 300 m/s the procedural routes' fitted step model misses the exact one by ~1e-18 in
        # its smallest noise entries, past the fit check's tolerance; the env refuses, naming
        # the scenario and what narrows it (dg_env/sim/procedural.py, moving_model)
        assert "procedural routes' step model is not reached" in str(exc), str(exc)
        assume(False)
    try:
        _check_run(env, seed)
    finally:
        env.close()


def _load_drawn(workdir: Path, doc: dict[str, Any]) -> Any:
    # the drawn document as a file (its CSV beside it), loaded; a draw that breaks a cross-field
    # rule only a draw inside the ranges can break is discarded
    path = workdir / "drawn.yaml"
    table = doc.get("trajectory", {}).pop(TABLE, None)
    if table is not None:
        (workdir / "drawn.csv").write_text(table)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        # only the cross-field rules a draw inside the ranges can break: legs that reach the
        # pole, and an episode of fewer than MIN_STEPS steps after rounding
        assert "latitude reaches" in str(exc) or "steps" in str(exc), str(exc)
        assume(False)
    return scenario


def test_sigma_stays_inside_the_box_over_the_longest_unobservable_run(workdir: Path) -> None:
    """V = 0 and no GNSS (γ unobservable) for 10 000 steps of 60 s with the largest drifts,
    noises and prior σ: the filter's σ grows the most there; log10 σ must stay below the
    Box's high (20). Measured: at most 6.9 (σ_γ)."""
    path = workdir / "long.yaml"
    gyro = {"systematic_dph": 1000.0, "random_rms_dph": 1000.0, "random_mu_per_s": 1e-6}
    path.write_text(
        yaml.safe_dump(
            {
                "extends": "paper",
                "vehicle": {"speed_mps": 0.0, "latitude_deg": 88.9},
                "instrument": {
                    "gyro_x": dict(gyro),
                    "gyro_z": dict(gyro),
                    "accelerometer": {
                        "systematic_mps2": 1.0,
                        "random_rms_mps2": 1.0,
                        "random_mu_per_s": 1e-6,
                    },
                    "accel_noise_rms_mps2": 1.0,
                },
                "gnss": {
                    "velocity_noise_rms_mps": 10.0,
                    "outages": [{"start_s": 0.0, "duration_s": lim.MAX_DURATION_S}],
                },
                "initial_errors": {
                    "tilt_arcmin": 600.0,
                    "heading_deg": 90.0,
                    "velocity_mps": 100.0,
                },
                "episode": {"dt_s": 60.0, "duration_s": 600_000.0},
            }
        )
    )
    compiled = compile_scenario(load_scenario(path))
    log_sigma = compiled.static_obs[:, OBS_LOG_SIGMA.start - 9 : OBS_LOG_SIGMA.stop - 9]
    assert np.all(np.isfinite(log_sigma))
    assert log_sigma.max() < 20.0, log_sigma.max()
