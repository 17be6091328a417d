"""Linear statics: the beam lattice linearised about its reference configuration.

Each bond's 6×6 stiffness is the Jacobian (JAX, `jacfwd`) of its closed-form end loads
with respect to [u_i, θ_i, u_j, θ_j] at zero displacement; the global K (3N × 3N, DOF
3p + c) is assembled sparse (scipy) and solved with the tensile test's boundary
conditions (DESIGN §3): u_x = 0 on X_min, u_x = δ on X_max, everything else free. The
result gives the macroscopic E and ν, and the quasistatic displacement field. It is the
yardstick for the dynamic code and the fast path for elastic questions.

K is linear in E_B, so it is assembled once for E_B = 1 and scaled.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from jaxdem import beam
from jaxdem.sample.base import Sample, fingerprint
from jaxdem.state import boundary_groups


def _end_loads(q, d0, L0, EA, EI):
    """Generalised loads on [u_ix, u_iy, θ_i, u_jx, u_jy, θ_j] of one beam."""
    Fj, Mi, Mj, _ = beam.forces(d0, q[3:5] - q[0:2], L0, q[2], q[5], EA, EI)
    return jnp.concatenate([-Fj, -Mi[None], Fj, -Mj[None]])


@jax.jit
def _local_stiffness(d0, L0, EA, EI):
    k = jax.jacfwd(_end_loads)
    return -jax.vmap(k, in_axes=(None, 0, 0, None, None))(jnp.zeros(6, d0.dtype), d0, L0, EA, EI)


def stiffness(sample: Sample, young: float = 1.0, radius_ratio: float = 0.3) -> sp.csr_matrix:
    """Global stiffness K [SI: N/m, N, N·m per unit DOF] of the intact bond network."""
    x0, pairs = sample.position, sample.pairs
    # lengths in units of r̄ keep the Jacobian well scaled; K is rescaled to SI below
    L = sample.mean_radius
    d0 = (x0[pairs[:, 1]] - x0[pairs[:, 0]]) / L
    rb, A, I = (float(v) for v in beam.section(radius_ratio, 1.0))
    kl = np.asarray(_local_stiffness(jnp.asarray(d0), jnp.linalg.norm(jnp.asarray(d0), axis=1),
                                     A, I))  # E = 1, lengths in r̄
    # back to SI: loads scale as [E L², E L², E L³], DOFs as [L, L, 1]
    gs = np.array([L**2, L**2, L**3] * 2)
    qs = np.array([L, L, 1.0] * 2)
    kl = kl * young * np.outer(gs, 1.0 / qs)
    n = sample.n_particles
    dofs = np.concatenate([3 * pairs[:, :1] + np.arange(3), 3 * pairs[:, 1:] + np.arange(3)], axis=1)
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    return sp.coo_matrix((kl.ravel(), (rows, cols)), shape=(3 * n, 3 * n)).tocsr()


@dataclasses.dataclass
class StaticResult:
    young: float  # macroscopic E [Pa]
    poisson: float  # ν [-]
    stress_xmin: float  # [Pa] at the imposed strain
    stress_xmax: float
    strain: float
    displacement: np.ndarray  # (N, 2) [m] for the imposed strain
    rotation: np.ndarray  # (N,) [rad]


def _pins(sample: Sample, fix_x: np.ndarray) -> np.ndarray:
    """DOFs to hold at zero besides u_x on X_min/X_max: one u_y per loaded connected
    component (its y translation), and every DOF of a component touching no boundary."""
    n = sample.n_particles
    adj = sp.coo_matrix((np.ones(sample.n_bonds), (sample.pairs[:, 0], sample.pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(adj, directed=False)
    pins = []
    for c in np.unique(label):
        members = np.flatnonzero(label == c)
        held = members[fix_x[members]]
        if held.size:
            pins.append(3 * held[0] + 1)
        else:
            pins.extend((3 * members[:, None] + np.arange(3)).ravel())
    return np.asarray(pins, dtype=np.int64)


def solve(K: sp.spmatrix, fixed: np.ndarray, u: np.ndarray, load: np.ndarray | None = None) -> np.ndarray:
    """Solve K u = load for the free DOFs, the DOFs where `fixed` holds keeping their
    values in `u` (DOF order 3p + c)."""
    u = np.array(u, dtype=np.float64)
    free = np.flatnonzero(~fixed)
    Kc = K.tocsc()
    rhs = -(Kc[free][:, np.flatnonzero(fixed)] @ u[fixed])
    if load is not None:
        rhs = rhs + load[free]
    u[free] = spla.spsolve(Kc[free][:, free].tocsc(), rhs)
    return u


_CACHE: dict = {}


def tensile(sample: Sample, young: float = 2865e9, radius_ratio: float = 0.3,
            strain: float = 1e-4, K: sp.spmatrix | None = None) -> StaticResult:
    """Static uniaxial tension of `sample` under the tensile test's boundary conditions.

    The solve is linear in E_B (the displacement field does not depend on it), so the
    E_B = 1 solution is cached per (geometry, λ, strain) and rescaled; pass `K` (the
    E_B = 1 stiffness) to bypass the cache.
    """
    if not (np.isfinite(young) and young > 0):
        raise ValueError(f"beam Young's modulus must be positive, got {young!r}")
    if not (np.isfinite(radius_ratio) and radius_ratio > 0):
        raise ValueError(f"beam radius ratio must be positive, got {radius_ratio!r}")
    if K is not None:
        return _scaled(_tensile_unit(sample, radius_ratio, strain, K), young)
    key = (fingerprint(sample), float(radius_ratio), float(strain))
    if key not in _CACHE:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _tensile_unit(sample, radius_ratio, strain, None)
    return _scaled(_CACHE[key], young)


def _scaled(r: StaticResult, young: float) -> StaticResult:
    return dataclasses.replace(r, young=r.young * young, stress_xmin=r.stress_xmin * young,
                               stress_xmax=r.stress_xmax * young,
                               displacement=r.displacement.copy(), rotation=r.rotation.copy())


def _tensile_unit(sample: Sample, radius_ratio: float, strain: float, K) -> StaticResult:
    """The tensile solve for E_B = 1."""
    g = boundary_groups(sample)
    n = sample.n_particles
    lx, ly = sample.extent()
    K = stiffness(sample, 1.0, radius_ratio) if K is None else K
    fix_x = g["xmin"] | g["xmax"]
    u = np.zeros(3 * n)
    u[3 * np.flatnonzero(g["xmax"])] = strain * lx
    fixed = np.zeros(3 * n, bool)
    fixed[3 * np.flatnonzero(fix_x)] = True
    fixed[_pins(sample, fix_x)] = True
    u = solve(K, fixed, u)
    f = -(K @ u)  # beam loads on the DEs
    s0 = sample.thickness * ly
    s_min = f[3 * np.flatnonzero(g["xmin"])].sum() / s0
    s_max = -f[3 * np.flatnonzero(g["xmax"])].sum() / s0
    disp = u.reshape(n, 3)
    ey = (disp[g["ymax"], 1].mean() - disp[g["ymin"], 1].mean()) / ly
    return StaticResult(young=0.5 * (s_min + s_max) / strain, poisson=-ey / strain,
                        stress_xmin=s_min, stress_xmax=s_max, strain=strain,
                        displacement=disp[:, :2].copy(), rotation=disp[:, 2].copy())


def moduli(sample: Sample, young: float = 2865e9, radius_ratio: float = 0.3) -> StaticResult:
    """Macroscopic E [Pa] and ν of `sample` for beams of modulus `young` and ratio λ."""
    return tensile(sample, young, radius_ratio)


def max_frequency(sample: Sample, young: float, radius_ratio: float, de_density: float) -> float:
    """Largest angular frequency ω_max [rad/s] of the free lattice: the exact explicit
    stability limit is Δt < 2/ω_max."""
    K = stiffness(sample, young, radius_ratio)
    m = de_density * sample.de_volume
    mass = np.stack([m, m, 0.4 * m * sample.radius**2], axis=1).ravel()
    s = 1.0 / np.sqrt(mass)
    A = sp.diags(s) @ K @ sp.diags(s)
    lam = spla.eigsh(A, k=1, which="LA", tol=1e-4, return_eigenvectors=False,
                     v0=np.ones(A.shape[0]))[0]
    return float(np.sqrt(max(lam, 0.0)))
