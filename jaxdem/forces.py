"""Beam forces of all bonds, masked breaking, and their reduction onto the DEs.

Bonds are evaluated struct-of-arrays (`beam.bond_law` on (M,) columns: no per-bond
vectors, no dot products), so XLA fuses the law into a few vectorised loops. The bond-end
contributions [fx, fy, moment] (i-ends then j-ends) are reduced onto the DEs component by
component, either by `segment_sum` (a scatter-add; serial on CPU) or by gathering
through the padded per-particle table `geo.table` (no scatter; XLA splits it over the
cores). Breaking is a mask: a bond whose σ_eq exceeds σ_B^f is switched off for good at
the step it happens and carries nothing from then on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxdem import beam
from jaxdem.state import Geometry

REDUCTIONS = ("segment_sum", "table", "native")  # native: jaxdem.native (CPU kernel)


def resolve_reduction(reduction: str) -> str:
    """"auto" → "native" where the compiled CPU kernel is available (JAX on the CPU, a
    C++ compiler), else "table"; any other name is returned as given."""
    if reduction != "auto":
        return reduction
    from jaxdem import native
    return "native" if native.available() else "table"


def _chord_change(u, geo: Geometry):
    """du = u_j − u_i as two (M,) columns. u is gathered as one complex number per DE
    (u_x + i u_y): XLA's CPU gather costs per gathered element, so this halves it
    (measured ≈ 2× faster than two real gathers); the subtraction is the same."""
    c = jax.lax.complex(u[:, 0], u[:, 1])
    du = c[geo.j] - c[geo.i]
    return jnp.real(du), jnp.imag(du)


def _bond_law(args):
    return beam.bond_law(*args)


def _no_load(args):
    z = jnp.zeros_like(args[3])
    return z, z, z, z, z


def bond_columns(u, theta, intact, geo: Geometry, coef, breaking: bool):
    """Masked per-bond loads as columns (F_jx, F_jy, M_i, M_j) (M,), the new intact mask
    and N (unmasked while any bond is intact; zero once all are broken). F_i = −F_j;
    moments on the DEs are −M_i, −M_j."""
    dux, duy = _chord_change(u, geo)
    ka, kb = coef.k_axial, coef.k_bend  # EA/L0, 2EI/L0 per bond (integrate.coefficients)
    args = (geo.d0[:, 0], geo.d0[:, 1], geo.L0, dux, duy, theta[geo.i], theta[geo.j], ka, kb)
    # The law sits in a `lax.cond` because a conditional is a fusion boundary: without it
    # XLA CPU fuses the whole law into every consumer (each table gather / scatter),
    # recomputing it per bond end and component — with breaking off (no σ_eq consumer to
    # force one evaluation) that cost 54 vs 44 cpu ns/bond-step (table) and 70 vs 48
    # (segment_sum) on 78 k bonds; with the cond, 41 and 45. The predicate is real: a
    # sample with no intact bond carries no load. (Under vmap the cond becomes a select.)
    fx, fy, Mi, Mj, N = jax.lax.cond(jnp.any(intact), _bond_law, _no_load, args)
    if breaking:  # σ_eq of equivalent_stress_2d, with reciprocals instead of divisions
        sigma = N * (1.0 / coef.A) + jnp.maximum(jnp.abs(Mi), jnp.abs(Mj)) * (coef.rb / coef.I)
        intact = intact & (jnp.maximum(sigma, 0.0) <= coef.strength)
    zero = jnp.zeros((), u.dtype)
    mask = lambda x: jnp.where(intact, x, zero)  # noqa: E731  (one shared mask, fused)
    return (mask(fx), mask(fy), mask(Mi), mask(Mj)), intact, N


def bond_end_loads(u, theta, intact, geo: Geometry, coef, breaking: bool):
    """(2M, 3) loads [fx, fy, moment] of every bond end (i-ends then j-ends) and the new
    intact mask."""
    (fx, fy, Mi, Mj), intact, _ = bond_columns(u, theta, intact, geo, coef, breaking)
    end_i = jnp.stack([-fx, -fy, -Mi], axis=1)
    end_j = jnp.stack([fx, fy, -Mj], axis=1)
    return jnp.concatenate([end_i, end_j], axis=0), intact


def _ends(a_i, a_j, pad: bool):
    parts = [a_i, a_j] + ([jnp.zeros((1,), a_i.dtype)] if pad else [])
    return jnp.concatenate(parts)


def reduce_columns(columns, geo: Geometry, reduction: str):
    """Sum per-bond columns (F_jx, F_jy, M_i, M_j) onto the DEs: f (N, 2), tau (N,)."""
    fx, fy, Mi, Mj = columns
    ends = ((-fx, fx), (-fy, fy), (-Mi, -Mj))
    if reduction == "segment_sum":
        ids = jnp.concatenate([geo.i, geo.j])
        sx, sy, sm = (jax.ops.segment_sum(_ends(a, b, False), ids, num_segments=geo.n_particles)
                      for a, b in ends)
    elif reduction == "table":  # geo.table indexes the concatenated ends, padded with 2M
        # (f_x, f_y) gathered as one complex number per end: half the gathered elements
        fxy = jax.lax.complex(_ends(-fx, fx, True), _ends(-fy, fy, True))[geo.table].sum(axis=1)
        sx, sy = jnp.real(fxy), jnp.imag(fxy)
        sm = _ends(-Mi, -Mj, True)[geo.table].sum(axis=1)
    else:
        raise ValueError(f"unknown reduction {reduction!r}; choose one of {REDUCTIONS}")
    return jnp.stack([sx, sy], axis=1), sm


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
    if reduction == "native":
        from jaxdem import native
        return native.particle_forces(u, theta, intact, geo, coef, breaking)
    columns, intact, _ = bond_columns(u, theta, intact, geo, coef, breaking)
    f, tau = reduce_columns(columns, geo, reduction)
    return f, tau, intact


def strain_energy(u, theta, intact, geo: Geometry, coef):
    """Σ U over intact bonds (internal units)."""
    dux, duy = _chord_change(u, geo)
    ka, kb = coef.k_axial, coef.k_bend  # EA/L0, 2EI/L0 per bond (integrate.coefficients)
    U = beam.bond_energy_law(geo.d0[:, 0], geo.d0[:, 1], geo.L0, dux, duy,
                             theta[geo.i], theta[geo.j], ka, kb)
    return jnp.sum(jnp.where(intact, U, 0.0))
