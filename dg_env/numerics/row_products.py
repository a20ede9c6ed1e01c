"""Batched matrix-vector products whose rows do not depend on the batch they are computed in.

The equivalence the env promises (N envs seeded s, …, s + N − 1 equal N single envs, bit for
bit) needs every row of a batched product to get the same floating-point arithmetic whatever
N is and wherever the row sits in the batch. Two routes give that:

- :func:`matvec` (``einsum``): per-row matrices, or a matrix that changes with the step. Its
  loops do not depend on the batch, but it runs no faster than about 2 GFLOP/s.
- :func:`block_matvec` (BLAS): one matrix shared by every row. A BLAS product picks its
  kernels, edge handling and threads by the shape of the whole product, so one product over
  the N rows may round row i differently for different N (with this project's OpenBLAS, a
  one-row product goes to gemv and rounds differently from the same row among others; other
  builds may switch kernels or threads at other sizes). Here the rows are cut into
  blocks of exactly :data:`ROW_BLOCK` (the batch is padded with zero rows up to a multiple of
  it), and ``np.matmul`` of the stacked (N / ROW_BLOCK, ROW_BLOCK, p) array runs one dgemm
  of the same fixed shape per block, too small for BLAS to thread. Every row then goes
  through the same kernel at a position the kernel treats like any other, whatever its
  neighbours: the same bits at any N (``tests/sim/test_step_linear_algebra.py`` checks rows at
  random
  positions among random neighbours, and the env tests compare N envs with N single envs).
  About 8× faster than ``einsum`` at N = 4096, and faster for a single row too.

Notes
-----
For a shared M (m, p), row i of the product is :math:`(M v_i)^T = v_i^T M^T`; the rows are
stacked as V (N_pad, p) and the product is V Mᵀ, computed block by block.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ROW_BLOCK = 16
"""Rows per BLAS call in :func:`block_matvec`; batches are padded to a multiple of it."""


def padded_rows(n: int) -> int:
    """The smallest multiple of :data:`ROW_BLOCK` that holds ``n`` rows (at least one block).

    >>> padded_rows(1), padded_rows(16), padded_rows(17)
    (16, 16, 32)
    """
    return max(1, -(-n // ROW_BLOCK)) * ROW_BLOCK


def matvec(M: Array, v: Array) -> Array:
    """M v for M (..., m, p), v (..., p) with ``einsum``: any batch shape, per-row matrices."""
    return np.einsum("...ij,...j->...i", M, v)


def block_matvec(v: Array, M_T: Array) -> Array:
    """Rows M vᵢ (N_pad, m) of a shared M, from v (N_pad, p) and M_T = Mᵀ (p, m), contiguous.

    N_pad must be a multiple of :data:`ROW_BLOCK` (:func:`padded_rows`); pad with zero rows.
    """
    n_pad, p = v.shape
    if n_pad % ROW_BLOCK:
        raise ValueError(f"v must have a multiple of {ROW_BLOCK} rows, got {n_pad}")
    # one fixed-shape dgemm per block of ROW_BLOCK rows: V Mᵀ
    return np.matmul(v.reshape(-1, ROW_BLOCK, p), M_T).reshape(n_pad, M_T.shape[1])


def take_rows(a: NDArray[Any], index: int | NDArray[np.int64]) -> NDArray[Any]:
    """``a[index]`` for one step (an int) or one index per env (an (N,) array).

    ``ndarray.take`` gathers rows about 3× faster than fancy indexing (the method, not
    ``np.take``: one Python call less, which a batch of one notices).
    """
    return a[index] if isinstance(index, int) else a.take(index, axis=0)
