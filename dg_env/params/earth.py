"""The Earth's constants: rotation rate and radius (a spherical Earth, as in the paper)."""

EARTH_RATE_RADPS = 7.292115e-5
"""Earth rotation rate U [rad/s]."""
EARTH_RADIUS_M = 6_371_000.0
"""Earth radius R [m] (spherical Earth, as in the paper)."""
