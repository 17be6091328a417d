"""The beam section, the per-run coefficients in internal units, and the failure criterion.

Dimension-free: R_B = λ r̄, A = πR_B², I = πR_B⁴/4, J_t = πR_B⁴/2 = 2I, G_B = E_B/(2(1 + ν_B))
(docs/model.md §3);
masses m = ρ_DE (4/3)π r³ and inertias J = 0.4 m r²; the Rankine equivalent stress
σ_eq = ½(σ_N + sqrt(σ_N² + 4τ²)), σ_N = N/A + M R_B/I, τ = |T| R_B/J_t. Every caller
(engine, statics, calibration, analysis) uses these; the compiled kernel implements the
same expressions and is tested against them.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxdem import defaults
from jaxdem.engine.state import Geometry, Params, pytree_dataclass
from jaxdem.units import Units


def section(radius_ratio, mean_radius):
    """Beam radius R_B = λ r̄, area A = πR_B², second moment I = πR_B⁴/4."""
    rb = radius_ratio * mean_radius
    return rb, jnp.pi * rb**2, 0.25 * jnp.pi * rb**4


def equivalent_stress(N, M, A, I, rb, T=None, J_t=None):
    """Rankine σ_eq of a beam with axial force N, largest bending moment magnitude M and
    torsion moment T. Without torsion (2D, T None) σ_eq = max(σ_N, 0): the square root
    cancels exactly. Reciprocals instead of divisions: the engine's hot path."""
    sigma_n = N * (1.0 / A) + M * (rb / I)
    if T is None:
        return jnp.maximum(sigma_n, 0.0)
    tau = jnp.abs(T) * (rb / J_t)
    return 0.5 * (sigma_n + jnp.sqrt(sigma_n**2 + 4.0 * tau**2))


@pytree_dataclass
class Coef:
    """Per-run constants derived from `Params` in internal units (computed once per chunk)."""

    inv_m: jax.Array
    inv_J: jax.Array
    mass: jax.Array
    inertia: jax.Array
    EA: jax.Array
    EI: jax.Array
    A: jax.Array
    I: jax.Array
    rb: jax.Array
    strength: jax.Array
    dt: jax.Array
    k_axial: jax.Array  # (M,) E A / L0 per bond (hoisted out of the step)
    k_bend: jax.Array  # (M,) 2 E I / L0 per bond
    k_twist: jax.Array  # (M,) G J_t / L0 = E I / ((1 + ν) L0) per bond (3D: torsion)


def masses(radius, rho):
    """(m, J) of spheres of `radius` and density `rho` (any consistent units)."""
    m = rho * (4.0 / 3.0 * math.pi) * radius**3
    return m, defaults.INERTIA_FACTOR * m * radius**2


def coefficients(params: Params, geo: Geometry, units: Units, dtype) -> Coef:
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    E = c(params.beam.young) / units.pressure
    m, J = masses(geo.radius, c(params.de_density) / units.density)
    rb, A, I = section(c(params.beam.radius_ratio), geo.mean_radius)
    return Coef(inv_m=1.0 / m, inv_J=1.0 / J, mass=m, inertia=J, EA=E * A, EI=E * I,
                A=A, I=I, rb=rb, strength=c(params.beam.strength) / units.pressure,
                dt=c(params.dt) / units.time, k_axial=E * A / geo.L0, k_bend=2.0 * E * I / geo.L0,
                k_twist=E * I / ((1.0 + c(params.beam.poisson)) * geo.L0))
