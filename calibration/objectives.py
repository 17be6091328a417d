"""Differentiable objectives of the calibration: the macroscopic E, ν and σ_f of a sample
as functions of the beam parameters (E_B, λ = R_B/r̄, σ_B^f).

1. `StaticModel` — linear statics with implicit differentiation. With lengths in r̄ and
   E_B = 1 the stiffness is K(λ) = A Kₐ + I K_b (A = πλ², I = πλ⁴/4, Kₐ/K_b the axial and
   bending parts, assembled once), so u = K_ff⁻¹ b(λ) does not depend on E_B and

       E = E_B · σ̄(λ)/ε,   ν = −ε_y/ε,   σ_1 = σ_B^f · σ̄(λ) / max_b σ_eq,b(λ)

   (σ̄ the boundary stress, σ_eq the Rankine stress of bond b, both for the imposed unit
   strain). σ_1 is the macroscopic stress at the first bond failure: the analytic
   first-failure strength. One factorisation and one solve give the values; a gradient
   is one more solve (reverse: adjoint; forward: one per parameter) — `jaxdem.tensile.static`
   is the non-differentiable twin it is tested against.

2. `dynamic_modulus` — E from the dynamic tensile test: `jax.grad` through the
   velocity-Verlet `lax.scan` of the engine (`jaxdem.engine.driver.chunk`), no breaking, with
   `jax.checkpoint` on each record so that reverse mode stores one carry per record plus
   one record's residuals (see docs/calibration.md for the measured memory).

3. `masked_strength` — the real model: UTS of the engine's masked (hard-break) tensile
   test under `StrengthProtocol`. Bond deletion is not differentiable; `StaticModel`'s σ_1
   is its surrogate: for the dense samples the peak is the first failure (brittle), the
   UTS is homogeneous of degree 1 in σ_B^f and independent of E_B in the quasi-static
   limit, and the surrogate's slopes agree with the masked model's finite differences
   (tests/calibration/test_strength.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from calibration import sparse
from jaxdem import defaults, dims
from jaxdem.engine.beam import equivalent_stress, section
from jaxdem.engine.state import BeamParams
from jaxdem.sample.base import Sample, faces
from jaxdem.statics import linear as statics
from jaxdem.tensile.loading import check_axis, section_area
from jaxdem.tensile.record import face_stresses
from jaxdem.tensile.static import constraints


# --- 1. statics with implicit differentiation ---------------------------------------

class StaticModel:
    """Differentiable linear statics of `sample` under the tensile-test boundary
    conditions (docs/model.md §5). Host precomputation happens once here; `response` is pure JAX.
    """

    def __init__(self, sample: Sample, axis=None, poisson: float = defaults.BEAM_POISSON):
        self.sample = sample
        axis = check_axis(sample, axis)  # None: x in 2D, z in 3D
        d = dims.of(sample.dim)
        k = d.DOFS
        rbar = sample.mean_radius
        x0, pairs, n = sample.position / rbar, sample.pairs, sample.n_particles
        d0 = x0[pairs[:, 1]] - x0[pairs[:, 0]]
        L0 = np.linalg.norm(d0, axis=1)
        d0j, L0j = jnp.asarray(d0), jnp.asarray(L0)
        self._ka = np.asarray(statics.local_stiffness(d0j, L0j, 1.0, 0.0))  # (M, 2k, 2k)
        # the bending part also carries the torsion stiffness G_B J_t = E_B I/(1 + ν_B) (3D)
        self._kb = np.asarray(statics.local_stiffness(d0j, L0j, 0.0, 1.0, 1.0 / (1.0 + poisson)))
        self._e0 = d0 / L0[:, None]
        dofs = statics.element_dofs(sample)
        self._dofs, self._k, self._dim, self.axis = dofs, k, d.DIM, axis
        self._faces = faces(sample, axis)
        tr = (axis + 1) % sample.dim
        self._tr, self._tr_faces = tr, faces(sample, tr)
        ext = sample.extent() / rbar
        self.length, self.width = float(ext[axis]), float(ext[tr])
        self.s0 = section_area(sample, axis) / rbar**2
        fixed, uc = constraints(sample, axis, self.length)  # unit strain: u = ε L, ε = 1
        free = np.flatnonzero(~fixed)
        self._uc = uc
        width = dofs.shape[1]
        # COO pattern of every local entry, then the unique entries of K_ff
        rows = np.repeat(dofs, width, axis=1).ravel()
        cols = np.tile(dofs, (1, width)).ravel()
        slot = -np.ones(k * n, np.int64)
        slot[free] = np.arange(free.size)
        ff = (slot[rows] >= 0) & (slot[cols] >= 0)
        fc = (slot[rows] >= 0) & fixed[cols] & (uc[cols] != 0)
        key = slot[rows[ff]] * free.size + slot[cols[ff]]
        ukey, inv = np.unique(key, return_inverse=True)
        self._ff, self._ff_inv, self._n_ff = np.flatnonzero(ff), inv, ukey.size
        self._ff_rows, self._ff_cols = (ukey // free.size).astype(np.int64), (ukey % free.size).astype(np.int64)
        self._fc, self._fc_rows, self._fc_u = np.flatnonzero(fc), slot[rows[fc]], uc[cols[fc]]
        self._free, self.n_free = free, free.size
        self._jit = jax.jit(self.response)

    def _values(self, radius_ratio):
        _, A, I = section(radius_ratio, 1.0)  # lengths in r̄
        return A * jnp.asarray(self._ka) + I * jnp.asarray(self._kb), A, I  # (M, 6, 6)

    def response(self, young, radius_ratio) -> dict:
        """Macroscopic young [Pa], poisson [-] and strength_ratio σ_1/σ_B^f [-] (the
        first-failure surrogate) for beam modulus `young` [Pa] and ratio λ — JAX, traced."""
        k, A, I = self._values(radius_ratio)
        kv = k.reshape(-1)
        vals = jax.ops.segment_sum(kv[self._ff], jnp.asarray(self._ff_inv), num_segments=self._n_ff)
        rhs = -jax.ops.segment_sum(kv[self._fc] * self._fc_u, jnp.asarray(self._fc_rows),
                                   num_segments=self.n_free)
        uf = sparse.solve(vals, rhs, self._ff_rows, self._ff_cols)
        u = jnp.asarray(self._uc).at[self._free].set(uf)
        q = u[self._dofs]  # (M, 6)
        kq = jnp.einsum("mab,mb->ma", k, q)  # K_local q = −(linear end loads)
        rows = jnp.asarray(self._dofs.ravel())
        f = -jax.ops.segment_sum(kq.ravel(), rows, num_segments=u.size)  # loads on the DEs
        nd, dim = self._k, self._dim
        low, high = self._faces
        s_min, s_max = face_stresses(f[self.axis::nd], low, high, self.s0)
        ratio = 0.5 * (s_min + s_max)  # E / E_B
        ut = u[self._tr::nd]
        t_low, t_high = self._tr_faces
        ey = (jnp.mean(ut[np.flatnonzero(t_high)]) - jnp.mean(ut[np.flatnonzero(t_low)])) / self.width
        e0 = jnp.asarray(self._e0)
        N = jnp.sum(kq[:, nd:nd + dim] * e0, axis=1)
        M, T = dims.of(dim).linear_failure_loads(kq, e0)  # bending (both ends), torsion (3D)
        s_eq = equivalent_stress(N, M, A, I, radius_ratio, T, None if T is None else 2.0 * I)  # σ_eq / E_B per unit strain
        return dict(young=young * ratio, poisson=-ey, strength_ratio=ratio / jnp.max(s_eq))

    def evaluate(self, young, radius_ratio) -> dict:
        """`response` as floats (jitted)."""
        out = self._jit(jnp.asarray(young, jnp.float64), jnp.asarray(radius_ratio, jnp.float64))
        return {k: float(v) for k, v in out.items()}

    def strength(self, beam: BeamParams) -> float:
        """First-failure surrogate σ_1 = σ_B^f · strength_ratio(λ) [Pa]."""
        return float(beam.strength) * self.evaluate(beam.young, beam.radius_ratio)["strength_ratio"]
