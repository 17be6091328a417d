"""The 3D beam law (docs/model.md §3, "3D"): quaternion orientations, the corotated bond
frame, log-map end rotations, torsion. Not yet registered in `jaxdem.dims.DIMS`: the
engine, the static solver and the compiled kernel learn the third dimension in the 3D
work; this module is its law, tested on its own (tests/dims/test_three.py).

Orientations are unit quaternions q = (w, x, y, z), body to world, identity in the
reference configuration (stored relative to the reference, the rotational analogue of
the displacement form). For a bond (i, j) with reference chord d0 (length L0):

- reference frame C0 = [e0, a0, b0]: e0 = d0/L0; g = the world axis with the smallest
  |component| of e0 (the first on ties); a0 = normalise(g − (g·e0) e0); b0 = e0 × a0;
- end frames F_k = R(q_k) C0 (k = i, j);
- corotated frame C = [e, a, b]: e = d/L, ā = ½(F_i a0-column + F_j a0-column),
  a = normalise(ā − (ā·e) e), b = e × a;
- end rotations θ_k = log(Cᵀ F_k), in C's components (twist about e, bending about a, b);
- U = ½ k_A (L − L0)² + ½ k_T (θ_j1 − θ_i1)² + k_B Σ_{c=2,3} (θ_ic² + θ_ic θ_jc + θ_jc²),
  k_A = E_B A/L0, k_T = G_B J_t/L0, k_B = 2 E_B I/L0.

Loads are the exact negative gradients of U (by autodiff): the force on j is −∂U/∂u_j
(on i its negative), the moment on a DE is minus the derivative with respect to an
infinitesimal world-frame rotation of that DE, q → exp(φ) ⊗ q. The failure criterion
reads the generalised moments ∂U/∂θ: N = k_A (L − L0), T = k_T (θ_j1 − θ_i1),
M_k,c = k_B (2θ_kc + θ_lc).

Round-off: the extension is cancellation-free, (2 d0·du + du·du)/(L + L0), as in 2D; the
exponential and logarithm maps switch to their series near zero angle with the
double-`where` trick, so gradients stay finite at the reference configuration.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

DIM = 3
ROTATION_DOFS = 3
DOFS = DIM + ROTATION_DOFS  # [u_x, u_y, u_z, φ_x, φ_y, φ_z] per DE
_SMALL = 1e-12  # squared angle below which the maps use their series (exact to round-off)


# --- quaternions (w, x, y, z) and rotations ----------------------------------------------

def quat_mul(p, q):
    """Hamilton product p ⊗ q (rotation q, then p)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([pw * qw - px * qx - py * qy - pz * qz,
                      pw * qx + px * qw + py * qz - pz * qy,
                      pw * qy - px * qz + py * qw + pz * qx,
                      pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def quat_matrix(q):
    """The rotation matrix R(q) of a unit quaternion (..., 3, 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def quat_exp(v):
    """The unit quaternion of the rotation vector v (angle |v| about v/|v|), safe at 0."""
    t2 = jnp.sum(v * v, axis=-1)
    small = t2 < _SMALL
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    half = jnp.where(small, 0.5 - t2 / 48.0, jnp.sin(0.5 * t) / t)  # sin(t/2)/t
    w = jnp.where(small, 1.0 - t2 / 8.0, jnp.cos(0.5 * t))
    return jnp.concatenate([w[..., None], half[..., None] * v], axis=-1)


def rotation_log(R):
    """The rotation vector of a rotation matrix (angle < π), safe and differentiable at
    the identity: θ = vee(R − Rᵀ)/2 · φ/sin φ."""
    vee = jnp.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                     R[..., 1, 0] - R[..., 0, 1]], axis=-1) * 0.5
    s2 = jnp.sum(vee * vee, axis=-1)  # sin²φ
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)  # cos φ
    small = (s2 < _SMALL) & (c > 0.0)  # near the identity (near π: no series, φ/sin φ → ∞)
    s = jnp.sqrt(jnp.where(small, 1.0, jnp.maximum(s2, 1e-300)))
    ratio = jnp.where(small, 1.0 + s2 / 6.0, jnp.arctan2(s, c) / s)  # φ / sin φ
    return ratio[..., None] * vee


def drift_rotation(q, omega_half, dt):
    """q ← normalise(exp(Δt ω½) ⊗ q): the orientation's drift (ω in the world frame)."""
    q = quat_mul(quat_exp(dt * omega_half), q)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def rest_rotation(n: int, dtype):
    return jnp.zeros((n, 4), dtype).at[:, 0].set(1.0)


def zero_spin(n: int, dtype):
    return jnp.zeros((n, 3), dtype)


def kick_spin(omega, tau, inv_J, dt):
    """ω + ½Δt τ/J (isotropic spheres: no gyroscopic term)."""
    return omega + 0.5 * dt * tau * inv_J[:, None]


# --- one bond --------------------------------------------------------------------------

def reference_frame(d0):
    """C0 = [e0, a0, b0] (columns) of a reference chord d0 (3,): deterministic, so every
    program builds the same frames."""
    L0 = jnp.linalg.norm(d0)
    e0 = d0 / L0
    g = jax.nn.one_hot(jnp.argmin(jnp.abs(e0)), 3, dtype=d0.dtype)  # argmin: first on ties
    a0 = g - jnp.dot(g, e0) * e0
    a0 = a0 / jnp.linalg.norm(a0)
    return jnp.stack([e0, a0, jnp.cross(e0, a0)], axis=1)


def kinematics(d0, du, q_i, q_j):
    """(L − L0 cancellation-free, L, e, θ_i, θ_j) of one bond."""
    L0 = jnp.linalg.norm(d0)
    C0 = reference_frame(d0)
    d = d0 + du
    L = jnp.linalg.norm(d)
    ext = (2.0 * jnp.dot(d0, du) + jnp.dot(du, du)) / (L + L0)
    e = d / L
    Fi, Fj = quat_matrix(q_i) @ C0, quat_matrix(q_j) @ C0
    abar = 0.5 * (Fi[:, 1] + Fj[:, 1])
    a = abar - jnp.dot(abar, e) * e
    a = a / jnp.linalg.norm(a)
    C = jnp.stack([e, a, jnp.cross(e, a)], axis=1)
    return ext, L, e, rotation_log(C.T @ Fi), rotation_log(C.T @ Fj)


def energy(d0, du, q_i, q_j, k_axial, k_twist, k_bend):
    """U of one beam (docs/model.md §3, 3D)."""
    ext, _, _, ti, tj = kinematics(d0, du, q_i, q_j)
    twist = tj[0] - ti[0]
    bend = ti[1:] ** 2 + ti[1:] * tj[1:] + tj[1:] ** 2
    return 0.5 * k_axial * ext**2 + 0.5 * k_twist * twist**2 + k_bend * jnp.sum(bend)


def generalised_loads(d0, du, q_i, q_j, k_axial, k_twist, k_bend):
    """(N, T, M_i (2,), M_j (2,)): ∂U/∂(L, θ) — what the failure criterion reads."""
    ext, _, _, ti, tj = kinematics(d0, du, q_i, q_j)
    return (k_axial * ext, k_twist * (tj[0] - ti[0]), k_bend * (2.0 * ti[1:] + tj[1:]),
            k_bend * (ti[1:] + 2.0 * tj[1:]))


def _energy_of_perturbation(x, d0, du, q_i, q_j, k):
    """U with du → du + x[6:9] − x[0:3] and q_k → exp(x[φ_k]) ⊗ q_k: its gradient at x = 0
    gives the loads on [u_i, φ_i, u_j, φ_j]."""
    du = du + x[6:9] - x[0:3]
    q_i = quat_mul(quat_exp(x[3:6]), q_i)
    q_j = quat_mul(quat_exp(x[9:12]), q_j)
    return energy(d0, du, q_i, q_j, *k)


def end_loads(d0, du, q_i, q_j, k_axial, k_twist, k_bend):
    """Loads on [u_i, φ_i, u_j, φ_j] (12,) of one beam: −∇U, the force on i and j and
    the world-frame moment on each DE (exact: autodiff of the energy)."""
    x = jnp.zeros(4 * DIM, d0.dtype)
    return -jax.grad(_energy_of_perturbation)(x, d0, du, q_i, q_j, (k_axial, k_twist, k_bend))


bond_end_loads = jax.vmap(end_loads, in_axes=(0, 0, 0, 0, 0, 0, 0))
bond_energy = jax.vmap(energy, in_axes=(0, 0, 0, 0, 0, 0, 0))
