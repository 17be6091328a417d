"""A differentiable sparse linear solve: `lax.custom_linear_solve` around scipy's LU.

    K(p) u = b(p)   →   u̇ = K⁻¹ (ḃ − K̇ u)          (forward mode)
                        p̄ = −(K⁻ᵀ ū)ᵀ ∂K/∂p u + …  (reverse mode, one adjoint solve)

The matrix is given by its COO values (traced, JAX) on a fixed pattern (host arrays).
The matvec is plain JAX (so JAX differentiates K(p)); the solve itself is a host
callback to `scipy.sparse.linalg.splu`, never differentiated: implicit differentiation
needs only further solves with the same (symmetric) matrix. The last factorisation is
cached by the bytes of the values, so a value-and-gradient costs one factorisation and
one forward plus one backward (or one per tangent) triangular solve pair.
"""

from __future__ import annotations

import hashlib

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

STATS = {"factorizations": 0, "solves": 0}  # counters (tests and benchmarks read them)
_CACHE: dict = {}


def _factor(values: np.ndarray, rows: np.ndarray, cols: np.ndarray, n: int):
    key = (hashlib.blake2b(np.ascontiguousarray(values).tobytes(), digest_size=16).digest(),
           rows.size, n)
    lu = _CACHE.get(key)
    if lu is None:
        K = sp.csc_matrix((values, (rows, cols)), shape=(n, n))
        lu = spla.splu(K, permc_spec="COLAMD")
        STATS["factorizations"] += 1
        _CACHE.clear()  # keep one factorisation: forward and backward share it
        _CACHE[key] = lu
    return lu


def solve(values, rhs, rows: np.ndarray, cols: np.ndarray, symmetric: bool = True):
    """u with K u = rhs, K = coo(values, rows, cols) (n × n, n = rhs.size)."""
    n = rhs.shape[0]
    rows_j, cols_j = jnp.asarray(rows), jnp.asarray(cols)

    def matvec(x):
        return jax.ops.segment_sum(values * x[cols_j], rows_j, num_segments=n)

    def host_solve(vals, b):
        STATS["solves"] += 1
        lu = _factor(np.asarray(vals, np.float64), rows, cols, n)
        return lu.solve(np.asarray(b, np.float64)).astype(b.dtype)

    def _solve(_matvec, b):
        out = jax.ShapeDtypeStruct(b.shape, b.dtype)
        return jax.pure_callback(host_solve, out, values, b, vmap_method="sequential")

    return jax.lax.custom_linear_solve(matvec, rhs, _solve, symmetric=symmetric)
