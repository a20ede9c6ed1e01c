"""A trajectory table read strictly from CSV (``trajectory: {csv: ...}``): columns, numbers,
rates."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from dg_env.params import DEG, MAX_LATITUDE_DEG
from dg_env.params import limits as lim
from dg_env.scenarios.builder import DECIMAL_NUMBER
from dg_env.scenarios.paths import is_file, why_not_a_file
from dg_env.scenarios.scenario_error import ScenarioError

MAX_CSV_BYTES = 2**20
"""Largest trajectory CSV [bytes], checked before it is parsed."""


MAX_CSV_ROWS = 100_000
"""Most rows in a trajectory CSV."""


CSV_COLUMNS = ("time_s", "heading_deg", "speed_mps", "latitude_deg")
"""Columns of a trajectory CSV; the last is optional."""


def _csv_rows(path: Path, where: str) -> list[tuple[int, list[str]]]:
    # (line, cells) of the non-comment rows; the file's content is never quoted
    if not is_file(path):
        raise ScenarioError(f"{where}.csv: trajectory file {path} {why_not_a_file(path)}")
    if path.suffix.lower() != ".csv":
        raise ScenarioError(f"{where}.csv: {path} is not a .csv file")
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_CSV_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({type(exc).__name__})") from None
    if len(raw) > MAX_CSV_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_CSV_BYTES} bytes")
    try:
        # utf-8-sig: a leading byte-order mark (spreadsheets write one) is not part of the header
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    rows: list[tuple[int, list[str]]] = []
    try:
        for row in reader:
            if row and not row[0].lstrip().startswith("#"):
                rows.append((reader.line_num, row))
            if len(rows) > MAX_CSV_ROWS + 1:
                raise ScenarioError(f"{path}: more than {MAX_CSV_ROWS} rows")
    except csv.Error as exc:
        raise ScenarioError(f"{path} line {reader.line_num}: not a CSV table ({exc})") from None
    return rows


def _csv_number(text: str, where: str) -> float:
    cell = text.strip()
    if not DECIMAL_NUMBER.match(cell):
        raise ScenarioError(f"{where}: expected a number")
    value = float(cell)
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite")
    return value


def read_trajectory_csv(
    path: Path, latitude_rad: float, duration_s: float, where: str
) -> tuple[tuple[float, float, float, float], ...]:
    """Rows (t [s], heading [rad], speed [m/s], latitude [rad]) of a trajectory CSV, in SI.

    The header must be ``time_s,heading_deg,speed_mps`` or that plus ``,latitude_deg``; times
    start at 0, increase strictly and reach the episode's end (at most ``MAX_DURATION_S``);
    speeds are in [0, 300] m/s; |latitude| < MAX_LATITUDE_DEG (89 deg); |heading| ≤ 36 000 deg;
    between rows the (unwrapped) heading turns at most 45 deg/s and the speed changes by at
    most 100 m/s². Without a latitude column, ``latitude_rad`` is held. The file is a ``.csv``
    of at most :data:`MAX_CSV_BYTES` and :data:`MAX_CSV_ROWS` rows, UTF-8.

    Raises
    ------
    ScenarioError
        Naming the file, the line and the column (never quoting the file's content).
    """
    rows = _csv_rows(path, where)
    if not rows:
        raise ScenarioError(f"{path}: empty trajectory file")
    header = tuple(c.strip() for c in rows[0][1])
    if header not in (CSV_COLUMNS[:3], CSV_COLUMNS):
        raise ScenarioError(
            f"{path} line {rows[0][0]}: header must be {','.join(CSV_COLUMNS[:3])}"
            "[,latitude_deg] (the file's is not shown)"
        )
    table: list[tuple[float, float, float, float]] = []
    lines: list[int] = []
    bounds = {
        "time_s": (0.0, lim.MAX_DURATION_S),
        "heading_deg": (-lim.MAX_TABLE_HEADING_DEG, lim.MAX_TABLE_HEADING_DEG),
        "speed_mps": (0.0, lim.MAX_SPEED_MPS),
    }
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise ScenarioError(
                f"{path} line {line}: expected {len(header)} values, got {len(row)}"
            )
        vals = [
            _csv_number(v, f"{path} line {line}, column {c}")
            for v, c in zip(row, header, strict=True)
        ]
        for v, c in zip(vals, header, strict=True):
            lo, hi = bounds.get(c, (-math.inf, math.inf))
            if not lo <= v <= hi:
                raise ScenarioError(
                    f"{path} line {line}, column {c}: must be in [{lo:g}, {hi:g}], got {v}"
                )
        t, heading, speed = vals[0], vals[1] * DEG, vals[2]
        lat = vals[3] * DEG if len(vals) == 4 else latitude_rad
        if len(vals) == 4 and not abs(vals[3]) < MAX_LATITUDE_DEG:
            raise ScenarioError(
                f"{path} line {line}, column latitude_deg: |value| must be < "
                f"{MAX_LATITUDE_DEG:g}, got {vals[3]}"
            )
        if table and not t > table[-1][0]:
            raise ScenarioError(
                f"{path} line {line}, column time_s: times must increase, got {t} after "
                f"{table[-1][0]}"
            )
        if not table and t != 0.0:
            raise ScenarioError(f"{path} line {line}, column time_s: must start at 0, got {t}")
        table.append((t, heading, speed, lat))
        lines.append(line)
    if len(table) < 2 or table[-1][0] < duration_s:
        end = table[-1][0] if table else None
        raise ScenarioError(
            f"{path}: the table must reach the episode's end ({duration_s} s); last time {end}"
        )
    _check_table_rates(np.asarray(table), lines, path)
    return tuple(table)


def _check_table_rates(tab: np.ndarray, lines: list[int], path: Path) -> None:
    # the slopes the kinematics use (heading unwrapped, as dg_env.physics.kinematics does)
    dt = np.diff(tab[:, 0])
    for col, values, limit, unit in (
        ("heading_deg", np.unwrap(tab[:, 1]) / DEG, lim.MAX_TURN_RATE_DPS, "deg/s"),
        ("speed_mps", tab[:, 2], lim.MAX_VEHICLE_ACCEL_MPS2, "m/s²"),
    ):
        rate = np.abs(np.diff(values)) / dt
        if np.any(rate > limit):
            j = int(np.argmax(rate > limit))
            raise ScenarioError(
                f"{path} line {lines[j + 1]}, column {col}: changes at {rate[j]:.4g} {unit} "
                f"since the row before, more than {limit:g} {unit}"
            )
