"""Exact rational linear algebra for the rank test: a float's value is a rational, exactly.

``Fraction(float)`` is the float's exact value, so products and Gauss-Jordan elimination over
these give the exact rank of the matrices the model computed (no tolerance to choose).
"""

from __future__ import annotations

from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
ExactMatrix = list[list[Fraction]]
"""A matrix of exact rationals, as a list of rows."""


def to_exact(M: Array) -> ExactMatrix:
    """The exact rational values of a float matrix's entries (``Fraction(float)`` is exact)."""
    return [[Fraction(float(v)) for v in row] for row in np.atleast_2d(M)]


def exact_matmul(X: ExactMatrix, Y: ExactMatrix) -> ExactMatrix:
    """X Y in rational arithmetic."""
    cols = list(zip(*Y, strict=True))
    return [
        [sum((a * b for a, b in zip(row, col, strict=True)), Fraction(0)) for col in cols]
        for row in X
    ]


class ExactRank(NamedTuple):
    """Exact rank of a rational matrix and a basis of its null space."""

    rank: int
    null_basis: ExactMatrix
    """(n − rank) vectors of length n; vector j has 1 at its free column and 0 at the others."""


def exact_rank(M: ExactMatrix) -> ExactRank:
    """Rank and null-space basis of M by Gauss-Jordan elimination over the rationals."""
    R = [list(r) for r in M]
    n_rows, n_cols = len(R), len(R[0])
    pivots: list[int] = []
    row = 0
    for col in range(n_cols):
        pivot = next((i for i in range(row, n_rows) if R[i][col] != 0), None)
        if pivot is None:
            continue
        R[row], R[pivot] = R[pivot], R[row]
        # scale the pivot row to 1, then clear the column above and below (reduced echelon)
        inv = 1 / R[row][col]
        R[row] = [v * inv for v in R[row]]
        for i in range(n_rows):
            if i != row and R[i][col] != 0:
                f = R[i][col]
                R[i] = [a - f * b for a, b in zip(R[i], R[row], strict=True)]
        pivots.append(col)
        row += 1
        if row == n_rows:
            break
    free = [c for c in range(n_cols) if c not in pivots]
    basis: ExactMatrix = []
    for fc in free:
        # x_free = 1, other free = 0, pivot variables from the reduced rows: x_p = −R[p, fc]
        v = [Fraction(0)] * n_cols
        v[fc] = Fraction(1)
        for r_i, pc in enumerate(pivots):
            v[pc] = -R[r_i][fc]
        basis.append(v)
    return ExactRank(rank=len(pivots), null_basis=basis)
