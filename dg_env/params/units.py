"""Units: one factor per datasheet unit, to SI (multiply a YAML value by it)."""

from __future__ import annotations

import math

DEG = math.pi / 180.0
"""One degree [rad]."""
ARCMIN = DEG / 60.0
"""One arc minute [rad]."""
DEG_PER_H = DEG / 3600.0
"""One degree per hour [rad/s]."""
DEG_PER_S = DEG
"""One degree per second [rad/s]."""
DEG_PER_MIN = DEG / 60.0
"""One degree per minute [rad/s]."""
G0 = 9.80665
"""Standard gravity g [m/s²] (also the unit behind ``mg``)."""
MILLI_G = 1e-3 * G0
"""One milli-g [m/s²]."""
MAX_LATITUDE_DEG = 89.0
"""|φ| must stay below this: V_E / (R cos φ) blows up at the poles."""
