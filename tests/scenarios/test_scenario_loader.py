"""The strict scenario loader: each bad input is an error naming the key and the file."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from dg_env.params import DEG, DEG_PER_H, Scenario
from dg_env.scenarios import ScenarioError, bundled_scenarios, load_scenario

WriteYaml = Callable[..., Path]


def _error(path: Path) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return str(info.value)


# one case per kind of bad input: (YAML after "extends: paper", substrings the message must hold)
BAD_INPUTS = {
    "malformed-yaml": ("vehicle: [1, 2\n", ["malformed YAML"]),
    "unknown-key": ("vehicle:\n  speeed_mps: 20\n", ["speeed_mps", "allowed keys", "speed_mps"]),
    "unknown-section": ("vehicel:\n  speed_mps: 20\n", ["vehicel"]),
    "wrong-type": ("vehicle:\n  speed_mps: fast\n", ["vehicle.speed_mps", "expected a number"]),
    "boolean-for-number": ("vehicle:\n  speed_mps: true\n", ["vehicle.speed_mps", "boolean"]),
    "negative-speed": ("vehicle:\n  speed_mps: -1\n", ["vehicle.speed_mps", ">= 0"]),
    "zero-mu": ("instrument:\n  gyro_x:\n    random_mu_per_s: 0\n", ["gyro_x.random_mu_per_s"]),
    "bad-literal": (
        "instrument:\n  gyro_x:\n    systematic_truth: maybe\n",
        ["gyro_x.systematic_truth", "fixed"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_names_key_and_file(write_yaml: WriteYaml, case: str) -> None:
    body, expected = BAD_INPUTS[case]
    path = write_yaml("extends: paper\n" + body)
    msg = _error(path)
    assert str(path) in msg
    for text in expected:
        assert text in msg, (case, text, msg)


@pytest.mark.parametrize(
    ("section", "key"),
    [
        ("gyro_x", "random_rms_dph"),
        ("gyro_z", "random_rms_dph"),
        ("accelerometer", "random_rms_mps2"),
        ("gyro_x", "random_mu_per_s"),
        ("accelerometer", "random_mu_per_s"),
    ],
)
def test_negative_sigma_or_mu_names_key_and_file(
    write_yaml: WriteYaml, section: str, key: str
) -> None:
    path = write_yaml(f"extends: paper\ninstrument:\n  {section}:\n    {key}: -0.1\n")
    msg = _error(path)
    assert str(path) in msg and f"instrument.{section}.{key}" in msg


@pytest.mark.parametrize("h", [0, -1.0])
def test_nonpositive_step_names_key_and_file(write_yaml: WriteYaml, h: float) -> None:
    path = write_yaml(f"extends: paper\nepisode:\n  dt_s: {h}\n")
    msg = _error(path)
    assert str(path) in msg and "episode.dt_s" in msg


@pytest.mark.parametrize("lat", [89.0, -89.0, 90.0, -120.0])
def test_polar_latitude_names_key_and_file(write_yaml: WriteYaml, lat: float) -> None:
    path = write_yaml(f"extends: paper\nvehicle:\n  latitude_deg: {lat}\n")
    msg = _error(path)
    assert str(path) in msg and "vehicle.latitude_deg" in msg


def test_latitude_just_inside_the_limit_loads(write_yaml: WriteYaml) -> None:
    sc = load_scenario(write_yaml("extends: paper\nvehicle:\n  latitude_deg: -88.9\n"))
    assert sc.vehicle.latitude_rad == pytest.approx(-88.9 * DEG)


def test_missing_scenario_lists_bundled_names() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("no-such-scenario")
    msg = str(info.value)
    assert "no-such-scenario" in msg
    for name in bundled_scenarios():
        assert name in msg


def test_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "absent.yaml"
    assert str(path) in _error(path)


def test_extends_merges_over_the_base(write_yaml: WriteYaml) -> None:
    base = load_scenario("paper")
    sc = load_scenario(
        write_yaml(
            "extends: paper\nvehicle:\n  heading_deg: 10\ninstrument:\n"
            "  gyro_z:\n    systematic_dph: 1.5\n"
        )
    )
    assert sc.vehicle.heading_rad == pytest.approx(10 * DEG)
    assert sc.instrument.gyro_z.systematic == pytest.approx(1.5 * DEG_PER_H)
    # untouched keys, including siblings inside a merged section, come from the base
    assert sc.vehicle.speed_mps == base.vehicle.speed_mps
    assert sc.vehicle.latitude_rad == base.vehicle.latitude_rad
    assert sc.instrument.gyro_z.random_rms == base.instrument.gyro_z.random_rms
    assert sc.instrument.gyro_x == base.instrument.gyro_x
    assert sc.episode == base.episode


def test_extends_chain_resolves_relative_paths(write_yaml: WriteYaml) -> None:
    write_yaml("extends: paper\nvehicle:\n  speed_mps: 5\n", "mid.yaml")
    sc = load_scenario(write_yaml("extends: mid.yaml\nvehicle:\n  heading_deg: 90\n", "top.yaml"))
    assert (sc.vehicle.speed_mps, sc.vehicle.heading_rad) == (5.0, pytest.approx(90 * DEG))


def test_circular_extends_is_an_error(write_yaml: WriteYaml) -> None:
    write_yaml("extends: b.yaml\n", "a.yaml")
    path = write_yaml("extends: a.yaml\n", "b.yaml")
    assert "circular" in _error(path)


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_every_bundled_scenario_loads(name: str) -> None:
    sc = load_scenario(name)
    assert isinstance(sc, Scenario) and sc.n_steps >= 1
    assert all(math.isfinite(s.random_rms) and s.random_mu_per_s > 0 for s in sc.error_sources)


def test_pyyaml_exponent_string_is_coerced(write_yaml: WriteYaml) -> None:
    text = "extends: paper\ninstrument:\n  accelerometer:\n    random_rms_mps2: 1e-5\n"
    # the premise: PyYAML (YAML 1.1) reads 1e-5 without a dot as a string
    assert yaml.safe_load(text)["instrument"]["accelerometer"]["random_rms_mps2"] == "1e-5"
    sc = load_scenario(write_yaml(text))
    assert sc.instrument.accelerometer.random_rms == 1e-5


def test_datasheet_units_are_converted_once() -> None:
    sc = load_scenario("paper")
    assert sc.instrument.gyro_x.systematic == pytest.approx(0.2 * DEG_PER_H, rel=1e-15)
    assert sc.vehicle.latitude_rad == pytest.approx(60 * DEG, rel=1e-15)


# ------------------------------------------------------------ messages that say what is wrong


def test_a_trajectory_csv_with_a_byte_order_mark_loads_as_without(
    write_yaml: Callable[[str, str], Path], tmp_path: Path
) -> None:
    table = "time_s,heading_deg,speed_mps,latitude_deg\n0,45,20,60\n300,45,20,60\n"
    (tmp_path / "plain.csv").write_text(table, encoding="utf-8")
    (tmp_path / "bom.csv").write_text(table, encoding="utf-8-sig")
    assert (tmp_path / "bom.csv").read_bytes().startswith(b"\xef\xbb\xbf")
    plain, bom = (
        load_scenario(write_yaml(f"extends: paper\ntrajectory:\n  csv: {name}\n", f"{name}.yaml"))
        for name in ("plain.csv", "bom.csv")
    )
    assert bom.trajectory.table == plain.trajectory.table


def test_a_folder_named_as_a_file_is_called_a_folder(
    write_yaml: Callable[[str, str], Path], tmp_path: Path
) -> None:
    (tmp_path / "legs.csv").mkdir()
    path = write_yaml("extends: paper\ntrajectory:\n  csv: legs.csv\n", "folder.yaml")
    with pytest.raises(ScenarioError, match="is a folder, not a file"):
        load_scenario(path)
    (tmp_path / "scenario.yaml").mkdir()
    with pytest.raises(ScenarioError, match="is a folder, not a file"):
        load_scenario(tmp_path / "scenario.yaml")


def test_extends_takes_every_name_load_scenario_takes(
    write_yaml: Callable[[str, str], Path],
) -> None:
    sc = load_scenario(write_yaml("extends: weave-heading-1deg\nname: mine\n", "mine.yaml"))
    base = load_scenario("weave-heading-1deg")
    assert sc.name == "mine" and sc.weave == base.weave and sc.vehicle == base.vehicle
