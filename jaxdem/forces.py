"""Beam forces of all bonds, masked breaking, and their reduction onto the DEs.

Bonds are one vmapped closed-form function (`jaxdem.beam`). The per-end contributions
[fx, fy, moment] are concatenated (i-ends then j-ends, shape (2M, 3)) and reduced onto the
DEs either by `segment_sum` (a scatter-add) or by gathering through the padded
per-particle table (no scatter). Breaking is a mask: a bond whose σ_eq exceeds σ_B^f is
switched off for good at the step it happens and carries nothing from then on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxdem import beam
from jaxdem.state import Geometry

REDUCTIONS = ("segment_sum", "table")


def bond_end_loads(u, theta, intact, geo: Geometry, coef, breaking: bool):
    """(2M, 3) loads [fx, fy, moment] of every bond end, the new intact mask, and N, M."""
    du = u[geo.j] - u[geo.i]
    Fj, Mi, Mj, N = beam.bond_forces(geo.d0, du, geo.L0, theta[geo.i], theta[geo.j],
                                     coef.EA, coef.EI)
    if breaking:
        s = beam.equivalent_stress_2d(N, Mi, Mj, coef.A, coef.I, coef.rb)
        intact = intact & (s <= coef.strength)
    w = intact.astype(u.dtype)
    Fj = Fj * w[:, None]
    end_i = jnp.concatenate([-Fj, -(Mi * w)[:, None]], axis=1)
    end_j = jnp.concatenate([Fj, -(Mj * w)[:, None]], axis=1)
    return jnp.concatenate([end_i, end_j], axis=0), intact


def reduce_to_particles(loads, geo: Geometry, reduction: str):
    """Sum the (2M, 3) end loads onto the N DEs."""
    n = geo.n_particles
    if reduction == "segment_sum":
        ids = jnp.concatenate([geo.i, geo.j])
        return jax.ops.segment_sum(loads, ids, num_segments=n)
    if reduction == "table":
        padded = jnp.concatenate([loads, jnp.zeros((1, 3), loads.dtype)], axis=0)
        return padded[geo.table].sum(axis=1)
    raise ValueError(f"unknown reduction {reduction!r}; choose one of {REDUCTIONS}")


def particle_forces(u, theta, intact, geo: Geometry, coef, breaking: bool,
                    reduction: str = "segment_sum"):
    """Beam force (N, 2) and moment (N,) on every DE, and the updated intact mask."""
    loads, intact = bond_end_loads(u, theta, intact, geo, coef, breaking)
    out = reduce_to_particles(loads, geo, reduction)
    return out[:, :2], out[:, 2], intact


def strain_energy(u, theta, intact, geo: Geometry, coef):
    """Σ U over intact bonds (internal units)."""
    du = u[geo.j] - u[geo.i]
    U = beam.bond_energy(geo.d0, du, geo.L0, theta[geo.i], theta[geo.j], coef.EA, coef.EI)
    return jnp.sum(jnp.where(intact, U, 0.0))
