"""Closed forms of the step's linear algebra: results known exactly, checked to rounding.

The closed-loop matrix (the truth's product, then the filter's), the blocked product's rows
independent of the batch.
"""

from __future__ import annotations

import numpy as np
import pytest

from dg_env.numerics import row_products
from dg_env.sim.plan import closed_loop_matrix
from dg_env.sim.state import CompiledScenario

# ---------------------------------------------------------------- the step's linear algebra


def test_closed_loop_matrix_is_truth_then_filter(paper_core: CompiledScenario) -> None:
    # [x⁺; y; x̂⁻; ν] = C [x; u; z; e; x̂] equals the truth's product, then the filter's on its y
    M, G = paper_core.truth_map[0], paper_core.innovation_map[0]
    C = closed_loop_matrix(M, G)
    rng = np.random.default_rng(7)
    scale = np.sqrt(np.diag(paper_core.law.P0))
    x, x_hat = scale * rng.standard_normal((2, 50, 9))
    u, ze = 1e-4 * rng.standard_normal((50, 3)), rng.standard_normal((50, 11))
    out = np.concatenate([x, u, ze, x_hat], axis=1) @ C.T
    xy = np.concatenate([x, u, ze], axis=1) @ M.T
    prior_nu = np.concatenate([x_hat, u, xy[:, 9:]], axis=1) @ G.T
    np.testing.assert_allclose(out[:, :11], xy, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(out[:, 11:], prior_nu, rtol=1e-9, atol=1e-15)
    # the truth does not see the estimate; the filter's x̂⁻ does not see the truth
    assert np.all(C[:11, 23:] == 0.0)
    assert np.all(C[11:20, :9] == 0.0) and np.all(C[11:20, 12:23] == 0.0)


@pytest.mark.parametrize("which", ["closed_loop", "filter"])
def test_block_matvec_rows_do_not_depend_on_the_batch(
    paper_core: CompiledScenario, which: str
) -> None:
    # a row's product has the same bits at any place in any batch, among any neighbours
    assert paper_core.closed_loop_T is not None
    M_T = (
        paper_core.closed_loop_T
        if which == "closed_loop"
        else paper_core.innovation_map[0].T.copy()
    )
    rng = np.random.default_rng(11)
    n, p = 4096, M_T.shape[0]
    v = rng.standard_normal((n, p)) * rng.uniform(1e-6, 1e3, (n, 1))
    full = row_products.block_matvec(v, M_T)
    for _ in range(100):
        i, m = rng.integers(n), int(rng.integers(1, 80))
        pos = int(rng.integers(m))
        batch = rng.standard_normal((row_products.padded_rows(m), p)) * 1e5
        batch[m:] = 0.0
        batch[pos] = v[i]
        np.testing.assert_array_equal(row_products.block_matvec(batch, M_T)[pos], full[i])
    with pytest.raises(ValueError, match="multiple of 16 rows"):
        row_products.block_matvec(v[:17], M_T)
