"""The 3D dimension (docs/model.md §3, "3D"): spheres with 6 DOFs, quaternion
orientations, the corotated bond frame, log-map end rotations, torsion.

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

Two forms of the same law: the one-bond functions (`kinematics`, `energy`, `end_loads`:
3×3 matrices, the readable oracle the tests check against) and the engine's hot path
(`bond_law`, `bond_energy_law`: struct-of-arrays (M,) columns, every frame written as its
difference from the reference — R_k = I + S_k, C = C0 + δC, Cᵀ F_k = I + X_k — so the small
rotations and strains of an intact bond never cancel against 1; float32 keeps them).
The hot path's loads are the exact gradient of its energy in closed form (`bond_law`),
checked against autodiff of the one-bond energy to round-off (tests/dims/test_three.py):
XLA's reverse mode of the column law cost ≈ 1.7 µs a bond on CPU (it recomputes the
shared forward in every consumer), the closed form a fraction of that.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.dims import two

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


def _angle_ratio(s2, c):
    """(φ/sin φ, sin φ) from sin²φ and cos φ, with the series near the identity (double
    `where`: finite gradients at zero angle; near π no series, φ/sin φ → ∞)."""
    small = (s2 < _SMALL) & (c > 0.0)
    s = jnp.sqrt(jnp.where(small, 1.0, jnp.maximum(s2, 1e-300)))
    return jnp.where(small, 1.0 + s2 / 6.0, two.atan2(s, c) / s), s


def rotation_log(R):
    """The rotation vector of a rotation matrix (angle < π), safe and differentiable at
    the identity: θ = vee(R − Rᵀ)/2 · φ/sin φ."""
    vee = jnp.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                     R[..., 1, 0] - R[..., 0, 1]], axis=-1) * 0.5
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)  # cos φ
    ratio, _ = _angle_ratio(jnp.sum(vee * vee, axis=-1), c)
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



# --- the engine's hot path: struct-of-arrays columns -----------------------------------

def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def _rot_delta(q, c):
    """S c with R(q) = I + S: S c = 2w (v × c) + 2(v (v·c) − |v|² c), q = (w, v); small
    for a small rotation (no 1 − 2(y² + z²) cancellation)."""
    w, v = q[0], q[1:]
    vc, vv = _dot(v, c), _dot(v, v)
    x = _cross(v, c)
    return tuple(2.0 * (w * x[k] + v[k] * vc - vv * c[k]) for k in range(3))


def _log_of_identity_plus(X):
    """(rotation vector of I + X, sin φ, cos φ) (X as rows of columns), as `rotation_log`."""
    vee = (0.5 * (X[2][1] - X[1][2]), 0.5 * (X[0][2] - X[2][0]), 0.5 * (X[1][0] - X[0][1]))
    c = 1.0 + 0.5 * (X[0][0] + X[1][1] + X[2][2])
    ratio, s = _angle_ratio(_dot(vee, vee), c)
    return _scale(ratio, vee), s, c


def _soa_kinematics(C0, L0, du, q_i, q_j):
    """The kinematics of every bond from columns (C0 = (e0, a0, b0) 3-tuples of (M,), du a
    3-tuple, q_i, q_j 4-tuples): a dict with ext = L − L0, L, the corotated frame e, a, b,
    s = ā·e, r = |a'|, the end frames' a-columns Fa_i, Fa_j, and θ_i, θ_j."""
    e0, a0, b0 = C0
    d = _add(_scale(L0, e0), du)
    L = jnp.sqrt(_dot(d, d))
    ext = (2.0 * L0 * _dot(e0, du) + _dot(du, du)) / (L + L0)
    inv_L = 1.0 / L
    de = _add(_scale(inv_L, du), _scale(-ext * inv_L, e0))  # e − e0
    S = [[_rot_delta(q, c) for c in C0] for q in (q_i, q_j)]  # S_k C0 columns
    dabar = _scale(0.5, _add(S[0][1], S[1][1]))  # ā − a0
    s = _dot(a0, de) + _dot(dabar, e0) + _dot(dabar, de)  # ā·e (a0·e0 = 0)
    e = _add(e0, de)
    dap = _add(dabar, _scale(-s, e))  # a' − a0, a' = ā − (ā·e) e
    h = 2.0 * _dot(a0, dap) + _dot(dap, dap)  # |a'|² − 1
    r = jnp.sqrt(1.0 + h)
    da = _add(_scale(1.0 / r, dap), _scale(-h / (r * (1.0 + r)), a0))  # a − a0
    db = _add(_add(_cross(de, a0), _cross(e0, da)), _cross(de, da))  # b − b0
    dC = (de, da, db)
    logs = []
    for Sk in S:
        F = [_add(C0[c], Sk[c]) for c in range(3)]
        X = [[_dot(C0[r_], Sk[c]) + _dot(dC[r_], F[c]) for c in range(3)] for r_ in range(3)]
        logs.append(_log_of_identity_plus(X))
    return dict(ext=ext, L=L, inv_L=inv_L, e=e, a=_add(a0, da), b=_add(b0, db), s=s, r=r,
                Fa_i=_add(a0, S[0][1]), Fa_j=_add(a0, S[1][1]), theta_i=logs[0][0],
                theta_j=logs[1][0], sc_i=logs[0][1:], sc_j=logs[1][1:])


def _generalised(k, k_axial, k_twist, k_bend):
    """(N, T, M_i2, M_i3, M_j2, M_j3) = ∂U/∂(L, θ) of the kinematics `k`."""
    ti, tj = k["theta_i"], k["theta_j"]
    return (k_axial * k["ext"], k_twist * (tj[0] - ti[0]), k_bend * (2.0 * ti[1] + tj[1]),
            k_bend * (2.0 * ti[2] + tj[2]), k_bend * (ti[1] + 2.0 * tj[1]),
            k_bend * (ti[2] + 2.0 * tj[2]))


def bond_energy_law(C0, L0, du, q_i, q_j, k_axial, k_twist, k_bend):
    """U of every bond, columns."""
    k = _soa_kinematics(C0, L0, du, q_i, q_j)
    ti, tj = k["theta_i"], k["theta_j"]
    twist = tj[0] - ti[0]
    return (0.5 * k_axial * k["ext"]**2 + 0.5 * k_twist * twist**2
            + k_bend * (ti[1]**2 + ti[1] * tj[1] + tj[1]**2 + ti[2]**2 + ti[2] * tj[2] + tj[2]**2))


# c2(θ) = 1/θ² − (1 + cos θ)/(2θ sin θ) of the inverse left Jacobian, series below θ² = 1e-2
# (next term θ⁸/47 900 160: below 3e-16 there; the direct form loses ≈ 3 digits at θ = 0.1)
_C2_SERIES = (1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 1.0 / 1209600.0)


def _jl_inv_t(theta, sin_cos, g):
    """J_l⁻ᵀ(θ) g = g + ½ θ × g + c2(θ) θ × (θ × g): how ∂U/∂θ becomes ∂U/∂w for a left
    perturbation θ = log(exp(w) Y) (w in the corotated frame); sin_cos: (sin |θ|, cos |θ|)
    from the logarithm."""
    t2 = _dot(theta, theta)
    small = t2 < 1e-2
    t2s = jnp.where(small, 1.0, t2)
    sin_t = jnp.where(small, 1.0, sin_cos[0])
    direct = 1.0 / t2s - (1.0 + sin_cos[1]) / (2.0 * jnp.sqrt(t2s) * sin_t)
    series = _C2_SERIES[0] + t2 * (_C2_SERIES[1] + t2 * (_C2_SERIES[2] + t2 * _C2_SERIES[3]))
    c2 = jnp.where(small, series, direct)
    x = _cross(theta, g)
    y = _cross(theta, x)
    return tuple(g[c] + 0.5 * x[c] + c2 * y[c] for c in range(3))


def bond_law(C0, L0, du, q_i, q_j, k_axial, k_twist, k_bend):
    """Loads of every bond, columns: (force on j (3), moment on DE i (3), moment on DE j
    (3), N, largest bending moment magnitude, T). Force on i: minus force on j.

    The exact gradient of U in closed form (docs/model.md §3, "3D"): with g_k = ∂U/∂θ_k,
    p_k = J_l⁻ᵀ(θ_k) g_k in the corotated frame C = [e, a, b], P_k = C p_k, Q = p_i + p_j,
    the frame's own rotation ψ (ψ_e = [½ φ_i·(F_ia × b) + ½ φ_j·(F_ja × b) − s b·δd/L]/r,
    ψ_a = −b·δd/L, ψ_b = a·δd/L) gives
    ∂U/∂d = N e + (Q_e s/r + Q_a) b/L − Q_b a/L and ∂U/∂φ_k = P_k − Q_e (F_ka × b)/(2r)."""
    k = _soa_kinematics(C0, L0, du, q_i, q_j)
    ti, tj = k["theta_i"], k["theta_j"]
    N, T, mi2, mi3, mj2, mj3 = _generalised(k, k_axial, k_twist, k_bend)
    p_i = _jl_inv_t(ti, k["sc_i"], (-T, mi2, mi3))
    p_j = _jl_inv_t(tj, k["sc_j"], (T, mj2, mj3))
    e, a, b, inv_L = k["e"], k["a"], k["b"], k["inv_L"]
    q_e, q_a, q_b = p_i[0] + p_j[0], p_i[1] + p_j[1], p_i[2] + p_j[2]
    cb = (q_e * k["s"] / k["r"] + q_a) * inv_L
    ca = q_b * inv_L
    force_j = tuple(-(N * e[c] + cb * b[c] - ca * a[c]) for c in range(3))  # −∂U/∂d
    half = 0.5 * q_e / k["r"]

    def moment(p, Fa):  # −∂U/∂φ
        x = _cross(Fa, b)
        return tuple(-(p[0] * e[c] + p[1] * a[c] + p[2] * b[c] - half * x[c]) for c in range(3))

    bending = jnp.sqrt(jnp.maximum(mi2 * mi2 + mi3 * mi3, mj2 * mj2 + mj3 * mj3))
    return (force_j, moment(p_i, k["Fa_i"]), moment(p_j, k["Fa_j"]), N, bending, T)


# --- the dimension interface (every jaxdem.dims module provides these) ---------------

class Loads(NamedTuple):
    """Per-bond loads as (M,) columns (see `jaxdem.dims.two.Loads`); torsion: T."""

    force_j: tuple
    moment_i: tuple
    moment_j: tuple
    axial: jax.Array
    bending: jax.Array
    torsion: jax.Array


def bond_frames(d0: np.ndarray) -> np.ndarray:
    """(M, 3, 3) reference frames C0 = [e0, a0, b0] (columns) of chords d0 (M, 3), on the
    host in float64: the rule of `reference_frame`, in numpy (a vmapped `reference_frame`
    recompiled for every bond count, ≈ 0.5 s each; tests/dims/test_three.py checks the
    two agree)."""
    d0 = np.asarray(d0, np.float64)
    e0 = d0 / np.linalg.norm(d0, axis=1, keepdims=True)
    g = np.eye(3)[np.argmin(np.abs(e0), axis=1)]  # argmin: first on ties
    a0 = g - np.sum(g * e0, axis=1, keepdims=True) * e0
    a0 /= np.linalg.norm(a0, axis=1, keepdims=True)
    return np.stack([e0, a0, np.cross(e0, a0)], axis=2)


def _columns(a):
    return tuple(a[:, k] for k in range(a.shape[1]))


def stiffness_of(coef) -> tuple:
    """The per-bond stiffnesses the law takes: (k_A, k_T, k_B)."""
    return coef.k_axial, coef.k_twist, coef.k_bend


def law_args(u, rot, geo, k) -> tuple:
    """The bond law's inputs, struct-of-arrays (M,) columns; k = `stiffness_of(coef)`."""
    du = u[geo.j] - u[geo.i]
    C0 = tuple(_columns(geo.frame[:, :, c]) for c in range(3))
    return (C0, geo.L0, _columns(du), _columns(rot[geo.i]), _columns(rot[geo.j]), *k)


def law(args):
    return bond_law(*args)


def no_law(args):
    z = jnp.zeros_like(args[1])
    return ((z, z, z), (z, z, z), (z, z, z), z, z, z)


def loads(raw) -> Loads:
    fj, mi, mj, N, bending, T = raw
    return Loads(force_j=fj, moment_i=mi, moment_j=mj, axial=N, bending=bending, torsion=T)


def bond_energy(args):
    return bond_energy_law(*args)


def element_loads(q, d0, L0, EA, EI, GJ):
    """Generalised loads on [u_i, φ_i, u_j, φ_j] (12,) of one beam at small end DOFs q
    (the static solver's element: its Jacobian at q = 0 is minus the element stiffness);
    rotations by the exponential map from the reference."""
    one = jnp.zeros(4, q.dtype).at[0].set(1.0)
    return end_loads(d0, q[6:9] - q[0:3], quat_mul(quat_exp(q[3:6]), one),
                     quat_mul(quat_exp(q[9:12]), one), EA / L0, GJ / L0, 2.0 * EI / L0)


def element_stiffness(d0, L0, EA, EI, GJ):
    """(M, 12, 12) element stiffness matrices at the reference (numpy, float64): the
    Hessian of U with respect to [u_i, φ_i, u_j, φ_j], i.e. minus the Jacobian of
    `element_loads` at 0 (the tests check that to round-off). At the reference the
    linearised end rotations are those of the classical 3D Euler–Bernoulli element
    (θ_k = C0ᵀ(φ_k − ψ), ψ the chord's rotation), so K is that element in the bond frame
    C0, turned to the world frame: written out, not differentiated (jacfwd of the exact
    law took ≈ 10 s to compile, and again for every bond count)."""
    C0 = bond_frames(np.asarray(d0, np.float64))
    L = np.asarray(L0, np.float64)
    m = L.shape[0]
    ka, kt = EA / L, GJ / L
    b12, b6, b4, b2 = 12 * EI / L**3, 6 * EI / L**2, 4 * EI / L, 2 * EI / L
    K = np.zeros((m, 12, 12))

    def put(entries):
        for (r, c), v in entries:
            K[:, r, c] = v
            K[:, c, r] = v
    # local DOFs per end: 0–2 translation (e, a, b), 3–5 rotation (about e, a, b)
    put([((0, 0), ka), ((6, 6), ka), ((0, 6), -ka), ((3, 3), kt), ((9, 9), kt), ((3, 9), -kt)])
    # bending in the e–a plane: translation along a (1, 7) with rotation about b (5, 11)
    put([((1, 1), b12), ((7, 7), b12), ((1, 7), -b12), ((1, 5), b6), ((1, 11), b6),
         ((7, 5), -b6), ((7, 11), -b6), ((5, 5), b4), ((11, 11), b4), ((5, 11), b2)])
    # bending in the e–b plane: translation along b (2, 8) with rotation about a (4, 10)
    put([((2, 2), b12), ((8, 8), b12), ((2, 8), -b12), ((2, 4), -b6), ((2, 10), -b6),
         ((8, 4), b6), ((8, 10), b6), ((4, 4), b4), ((10, 10), b4), ((4, 10), b2)])
    T = np.zeros((m, 12, 12))
    for k in range(4):
        T[:, 3 * k:3 * k + 3, 3 * k:3 * k + 3] = np.swapaxes(C0, 1, 2)  # q_local = C0ᵀ q
    return np.einsum("mra,mrs,msb->mab", T, K, T)


def dof_scales(length: float):
    """(load scale, DOF scale) per element DOF for E = 1 and lengths in `length`."""
    L = length
    return np.array([L**2] * 3 + [L**3] * 3 + [L**2] * 3 + [L**3] * 3), np.array(([L] * 3 + [1.0] * 3) * 2)


def dof_mass(mass, inertia):
    """Mass of every DOF in the static solver's order (6p + c)."""
    return np.stack([mass] * 3 + [inertia] * 3, axis=1).ravel()


def linear_failure_loads(loads, e0):
    """(largest bending moment magnitude, torsion moment) of linear element loads (M, 12)
    on [u_i, φ_i, u_j, φ_j] with reference chords e0 (M, 3): at small rotations the end
    moments' components in the bond frame are the generalised moments ∂U/∂θ (the twist
    parts of the two ends cancel in the frame's own rotation), so bending is the part
    across e0 and torsion the part along it."""
    m_i, m_j = loads[:, 3:6], loads[:, 9:12]
    t = jnp.sum(m_j * e0, axis=1)
    b_i = jnp.sum(jnp.cross(m_i, e0) ** 2, axis=1)
    b_j = jnp.sum(jnp.cross(m_j, e0) ** 2, axis=1)
    return jnp.sqrt(jnp.maximum(b_i, b_j)), t


def rigid_dofs(axis: int) -> tuple:
    """Per-DE DOFs of the rigid modes that prescribing the `axis` translation of the two
    faces leaves free: the two transverse translations and the rotation about `axis`."""
    return tuple(a for a in range(DIM) if a != axis) + (DIM + axis,)
