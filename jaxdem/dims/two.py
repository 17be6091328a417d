"""The 2D dimension: DEs in the plane with one rotation θ about z; the 2D beam law.

Chord d = d0 + (u_j − u_i), L = |d|, e = d/L, n = (−e_y, e_x); chord rotation
β = atan2(d0 × d, d0 · d) ∈ (−π, π]; φ_i = θ_i − β, φ_j = θ_j − β, wrapped to [−π, π].

    U = ½ (E A / L0)(L − L0)² + (2 E I / L0)(φ_i² + φ_i φ_j + φ_j²)

N = (E A / L0)(L − L0); M_i = (2EI/L0)(2φ_i + φ_j); M_j = (2EI/L0)(φ_i + 2φ_j);
V = (M_i + M_j)/L; force on j: F_j = −N e + V n, on i: −F_j; moments −M_i on i, −M_j on j
(docs/model.md §3).

Round-off: the extension is computed cancellation-free as (2 d0·du + du·du)/(L + L0)
and the chord cross product as d0 × du (d0 × d0 = 0), so float32 keeps the strain and
rotation signal of small displacements. β uses `atan2`, an octant-reduced polynomial
(|error| ≤ 4.5e-16 rad on (−π, π], relative ≤ 5e-16) that vectorises: XLA lowers
`jnp.arctan2` to a scalar libm call (≈ 15 ns a bond on CPU).

`bond_law` is the hot path: elementwise on struct-of-arrays inputs (any shape), no dot
products, so XLA fuses it into a few loops; `forces`/`energy` are the one-bond API
(tests, the statics Jacobian). The engine calls the module-level interface at the end
(`stiffness_of`, `law_args`, `law`, `no_law`, `loads`, `bond_energy`, `bond_frames`,
`rest_rotation`, `drift_rotation`, `kick_spin`, `element_loads`, `DOFS`, `dof_scales`,
`dof_mass`, `rigid_dofs`), which every dimension provides.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

# atan(z)/z = Σ c_k z^(2k) on |z| ≤ tan(π/8): least-squares on Chebyshev nodes in 40-digit
# arithmetic (mpmath); max |z·P(z²) − atan z| = 5.6e-17 there.
_ATAN_COEF = (1.0, -0.3333333333332858, 0.19999999998882076, -0.14285714182978565,
              0.11111106255995819, -0.09090774712795827, 0.07689975128569665,
              -0.06640410811535268, 0.056892235017660546, -0.043504452574300106,
              0.021163217481242648)
_TAN_PI_8 = math.tan(math.pi / 8)


def atan2(y, x):
    """atan2(y, x) in (−π, π] without a libm call: reduce to t = y/x or −x/y (|t| ≤ 1),
    then t > tan(π/8) by atan t = ±π/4 + atan z, z = (t ∓ 1)/(1 ± t), all in one signed
    division (so the derivative at y = 0 is 1/x, as it must be for the statics Jacobian),
    and an 11-term odd polynomial. Matches `jnp.arctan2` to ≤ 4.5e-16 rad in float64
    (relative ≤ 2e-16 near 0); atan2(0, 0) = 0."""
    steep = jnp.abs(y) > jnp.abs(x)
    num = jnp.where(steep, -x, y)
    den = jnp.where(steep, y, x)
    big = jnp.abs(num) > _TAN_PI_8 * jnp.abs(den)
    s = jnp.where((num < 0) == (den < 0), 1.0, -1.0).astype(num.dtype)  # sign of t
    z = (jnp.where(big, num - s * den, num)
         / jnp.where(big, den + s * num, jnp.where(den == 0, 1.0, den).astype(den.dtype)))
    w = z * z
    p = _ATAN_COEF[-1]
    for c in _ATAN_COEF[-2::-1]:
        p = p * w + c
    base = jnp.where(steep, jnp.copysign(math.pi / 2, y),
                     jnp.where(x < 0, jnp.copysign(math.pi, y), 0.0))
    return (base + jnp.where(big, s * (math.pi / 4), 0.0)) + z * p


def wrap_angle(a):
    """a wrapped to [−π, π]: end rotations relative to the chord are small for an intact
    bond, so a DE or fragment that has turned past π (β jumps by 2π) feels no spurious
    moment."""
    return a - (2.0 * math.pi) * jnp.round(a * (0.5 / math.pi))


def kinematics(d0x, d0y, L0, dux, duy):
    """(d_x, d_y, L, L − L0, β) of a chord, elementwise."""
    dx, dy = d0x + dux, d0y + duy
    L = jnp.sqrt(dx * dx + dy * dy)
    ext = (2.0 * (d0x * dux + d0y * duy) + (dux * dux + duy * duy)) / (L + L0)
    beta = atan2(d0x * duy - d0y * dux, d0x * dx + d0y * dy)
    return dx, dy, L, ext, beta


def bond_law(d0x, d0y, L0, dux, duy, theta_i, theta_j, k_axial, k_bend):
    """Closed-form loads, elementwise over bonds: (F_jx, F_jy, M_i, M_j, N).

    k_axial = E A / L0, k_bend = 2 E I / L0 (per bond or scalar)."""
    dx, dy, L, ext, beta = kinematics(d0x, d0y, L0, dux, duy)
    phi_i, phi_j = wrap_angle(theta_i - beta), wrap_angle(theta_j - beta)
    N = k_axial * ext
    M_i = k_bend * (2.0 * phi_i + phi_j)
    M_j = k_bend * (phi_i + 2.0 * phi_j)
    inv_L = 1.0 / L
    V = (M_i + M_j) * inv_L
    # F_j = −N e + V n with e = d/L, n = (−e_y, e_x)
    return (-N * dx - V * dy) * inv_L, (V * dx - N * dy) * inv_L, M_i, M_j, N


def bond_energy_law(d0x, d0y, L0, dux, duy, theta_i, theta_j, k_axial, k_bend):
    """Bond energy U, elementwise over bonds."""
    _, _, _, ext, beta = kinematics(d0x, d0y, L0, dux, duy)
    phi_i, phi_j = wrap_angle(theta_i - beta), wrap_angle(theta_j - beta)
    return 0.5 * k_axial * ext**2 + k_bend * (phi_i**2 + phi_i * phi_j + phi_j**2)


def energy(d0, du, L0, theta_i, theta_j, EA, EI):
    """Bond energy U of one beam (test oracle: forces are −∇U)."""
    return bond_energy_law(d0[0], d0[1], L0, du[0], du[1], theta_i, theta_j, EA / L0,
                           2.0 * EI / L0)


def forces(d0, du, L0, theta_i, theta_j, EA, EI):
    """Closed form for one beam: (F_j (2,), M_i, M_j, N). F_i = −F_j; moments on the
    DEs are −M_i and −M_j."""
    fx, fy, M_i, M_j, N = bond_law(d0[0], d0[1], L0, du[0], du[1], theta_i, theta_j,
                                   EA / L0, 2.0 * EI / L0)
    return jnp.stack([fx, fy]), M_i, M_j, N


bond_forces = jax.vmap(forces, in_axes=(0, 0, 0, 0, 0, None, None))



# --- the dimension interface (every jaxdem.dims module provides these) ---------------

DIM = 2
ROTATION_DOFS = 1  # θ about z
DOFS = DIM + ROTATION_DOFS  # per DE in the static solver: [u_x, u_y, θ]


class Loads(NamedTuple):
    """Per-bond loads as (M,) columns: force on j (on i: its negative), moment on DE i
    and on DE j, axial force N, the largest bending moment magnitude and the torsion
    moment (None in 2D) that the failure criterion reads."""

    force_j: tuple
    moment_i: tuple
    moment_j: tuple
    axial: jax.Array
    bending: jax.Array
    torsion: None


def rest_rotation(n: int, dtype):
    return jnp.zeros((n,), dtype)


def zero_spin(n: int, dtype):
    return jnp.zeros((n,), dtype)


def kick_spin(omega, tau, inv_J, dt):
    """ω + ½Δt τ/J."""
    return omega + 0.5 * dt * tau * inv_J


def drift_rotation(rot, omega_half, dt):
    """θ + Δt ω½."""
    return rot + dt * omega_half


def chord_change(u, i, j):
    """du = u_j − u_i as two (M,) columns. u is gathered as one complex number per DE
    (u_x + i u_y): XLA's CPU gather costs per gathered element, so this halves it
    (measured ≈ 2× faster than two real gathers); the subtraction is the same."""
    c = jax.lax.complex(u[:, 0], u[:, 1])
    du = c[j] - c[i]
    return jnp.real(du), jnp.imag(du)


def stiffness_of(coef) -> tuple:
    """The per-bond stiffnesses the law takes: (k_A, k_B) (no torsion in 2D)."""
    return coef.k_axial, coef.k_bend


def law_args(u, rot, geo, k) -> tuple:
    """The bond law's inputs, struct-of-arrays (M,) columns; k = `stiffness_of(coef)`."""
    k_axial, k_bend = k
    dux, duy = chord_change(u, geo.i, geo.j)
    return (geo.d0[:, 0], geo.d0[:, 1], geo.L0, dux, duy, rot[geo.i], rot[geo.j], k_axial, k_bend)


def law(args):
    """`bond_law` on `law_args`: the raw per-bond outputs (what the engine's `lax.cond`
    returns; `loads` turns them into `Loads` outside it, where XLA fuses the signs and
    the bending maximum into their consumers instead of materialising them)."""
    return bond_law(*args)


def no_law(args):
    z = jnp.zeros_like(args[3])
    return z, z, z, z, z


def loads(raw) -> Loads:
    """The engine's `Loads` from `law`'s outputs."""
    fx, fy, M_i, M_j, N = raw
    return Loads(force_j=(fx, fy), moment_i=(-M_i,), moment_j=(-M_j,), axial=N,
                 bending=jnp.maximum(jnp.abs(M_i), jnp.abs(M_j)), torsion=None)


def bond_energy(args):
    """U of every bond (M,), from `law_args`."""
    return bond_energy_law(*args)


def bond_frames(d0):
    """Reference bond frames: none in 2D (the chord angle is measured from d0)."""
    del d0
    return None


def element_loads(q, d0, L0, EA, EI, GJ):
    """Generalised loads on [u_ix, u_iy, θ_i, u_jx, u_jy, θ_j] of one beam (the static
    solver's element: its Jacobian at q = 0 is minus the element stiffness). GJ: no
    torsion in 2D."""
    del GJ
    Fj, Mi, Mj, _ = forces(d0, q[3:5] - q[0:2], L0, q[2], q[5], EA, EI)
    return jnp.concatenate([-Fj, -Mi[None], Fj, -Mj[None]])


@jax.jit
def element_stiffness(d0, L0, EA, EI, GJ):
    """(M, 6, 6) element stiffness matrices at the reference: minus the Jacobian (jacfwd)
    of `element_loads` at zero end DOFs."""
    k = jax.jacfwd(element_loads)
    return -jax.vmap(k, in_axes=(None, 0, 0, None, None, None))(
        jnp.zeros(2 * DOFS, d0.dtype), d0, L0, EA, EI, GJ)


def dof_scales(length: float):
    """(load scale, DOF scale) per element DOF for E = 1 and lengths in `length`:
    loads scale as [E L², E L², E L³], DOFs as [L, L, 1]."""
    L = length
    return np.array([L**2, L**2, L**3] * 2), np.array([L, L, 1.0] * 2)


def dof_mass(mass, inertia):
    """Mass of every DOF in the static solver's order (3p + c)."""
    return np.stack([mass, mass, inertia], axis=1).ravel()


def linear_failure_loads(loads, e0):
    """(largest bending moment magnitude, torsion moment) of linear element loads (M, 6)
    on [u_i, θ_i, u_j, θ_j]: no torsion in 2D."""
    del e0
    return jnp.maximum(jnp.abs(loads[:, 2]), jnp.abs(loads[:, 5])), None


def rigid_dofs(axis: int) -> tuple:
    """Per-DE DOFs of the rigid modes that prescribing the `axis` translation of the two
    faces leaves free: the other translation (the rotation moves the faces)."""
    return (1 - axis,)
