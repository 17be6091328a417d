"""One cohesive Euler–Bernoulli beam in 2D: energy, closed-form forces, failure stress.

Chord d = d0 + (u_j − u_i), L = |d|, e = d/L, n = (−e_y, e_x); chord rotation
β = atan2(d0 × d, d0 · d) (already wrapped to (−π, π]); φ_i = θ_i − β, φ_j = θ_j − β.

    U = ½ (E A / L0)(L − L0)² + (2 E I / L0)(φ_i² + φ_i φ_j + φ_j²)

N = (E A / L0)(L − L0); M_i = (2EI/L0)(2φ_i + φ_j); M_j = (2EI/L0)(φ_i + 2φ_j);
V = (M_i + M_j)/L; force on j: F_j = −N e + V n, on i: −F_j; moments −M_i on i, −M_j on j.
The extension is computed cancellation-free as (2 d0·du + du·du)/(L + L0), so float32
keeps the strain signal of small displacements (PERFORMANCE-NOTES.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def section(radius_ratio, mean_radius):
    """Beam radius R_B = λ r̄, area A = πR_B², second moment I = πR_B⁴/4."""
    rb = radius_ratio * mean_radius
    return rb, jnp.pi * rb**2, 0.25 * jnp.pi * rb**4


def _kinematics(d0, du, L0, theta_i, theta_j):
    d = d0 + du
    L = jnp.sqrt(d[0] ** 2 + d[1] ** 2)
    ext = (2.0 * jnp.dot(d0, du) + jnp.dot(du, du)) / (L + L0)
    beta = jnp.arctan2(d0[0] * d[1] - d0[1] * d[0], jnp.dot(d0, d))
    return d, L, ext, theta_i - beta, theta_j - beta


def energy(d0, du, L0, theta_i, theta_j, EA, EI):
    """Bond energy U of one beam (test oracle: forces are −∇U)."""
    _, _, ext, phi_i, phi_j = _kinematics(d0, du, L0, theta_i, theta_j)
    return 0.5 * EA / L0 * ext**2 + 2.0 * EI / L0 * (phi_i**2 + phi_i * phi_j + phi_j**2)


def forces(d0, du, L0, theta_i, theta_j, EA, EI):
    """Closed form for one beam: (F_j (2,), M_i, M_j, N). F_i = −F_j; moments on the
    DEs are −M_i and −M_j."""
    d, L, ext, phi_i, phi_j = _kinematics(d0, du, L0, theta_i, theta_j)
    N = EA / L0 * ext
    c = 2.0 * EI / L0
    M_i = c * (2.0 * phi_i + phi_j)
    M_j = c * (phi_i + 2.0 * phi_j)
    V = (M_i + M_j) / L
    e = d / L
    n = jnp.stack([-e[1], e[0]])
    return -N * e + V * n, M_i, M_j, N


bond_forces = jax.vmap(forces, in_axes=(0, 0, 0, 0, 0, None, None))
bond_energy = jax.vmap(energy, in_axes=(0, 0, 0, 0, 0, None, None))


def equivalent_stress(N, M_i, M_j, A, I, rb, T=0.0, J_t=1.0):
    """Rankine σ_eq = ½(σ_N + sqrt(σ_N² + 4τ²)), σ_N = N/A + max|M|·R_B/I, τ = |T|R_B/J_t."""
    sigma_n = N / A + jnp.maximum(jnp.abs(M_i), jnp.abs(M_j)) * rb / I
    tau = jnp.abs(T) * rb / J_t
    return 0.5 * (sigma_n + jnp.sqrt(sigma_n**2 + 4.0 * tau**2))


def equivalent_stress_2d(N, M_i, M_j, A, I, rb):
    """2D (τ = 0): σ_eq = max(σ_N, 0) — no square root needed."""
    sigma_n = N / A + jnp.maximum(jnp.abs(M_i), jnp.abs(M_j)) * rb / I
    return jnp.maximum(sigma_n, 0.0)
