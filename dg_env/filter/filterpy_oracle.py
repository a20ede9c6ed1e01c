"""filterpy's ``KalmanFilter`` set up with the env's model: the oracle of
:mod:`dg_env.filter.kalman`.

The tests run both on seeded sequences and compare them (``tests/filter/test_filterpy_oracle.py``),
and
``eval/bench_env.py`` times a loop of these filters against the batched env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from dg_env.filter.kalman import symmetrize

Array = NDArray[Any]


def make_filterpy(
    x0: Array, P0: Array, Phi: Array, Gamma: Array, Qd: Array, H: Array, R: Array
) -> KalmanFilter:
    """A ``filterpy.kalman.KalmanFilter`` set up with the same model (reference oracle).

    filterpy's update already uses the Joseph form; :func:`filterpy_step` adds the
    symmetrization so both implementations agree to rounding.
    """
    n, m = Gamma.shape
    kf = KalmanFilter(dim_x=n, dim_z=H.shape[0], dim_u=m)
    kf.x = np.array(x0, dtype=float).reshape(n, 1)
    kf.P = np.array(P0, dtype=float)
    kf.F, kf.B, kf.Q, kf.H, kf.R = Phi.copy(), Gamma.copy(), Qd.copy(), H.copy(), R.copy()
    return kf


def filterpy_step(kf: KalmanFilter, u: Array, y: Array) -> None:
    """One predict (with u) and update (with y) of a filterpy filter, P symmetrized."""
    kf.predict(u=np.asarray(u, dtype=float).reshape(-1, 1))
    kf.P = symmetrize(kf.P)
    kf.update(np.asarray(y, dtype=float).reshape(-1, 1))
    kf.P = symmetrize(kf.P)
