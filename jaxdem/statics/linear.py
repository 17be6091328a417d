"""Linear statics of the beam lattice, linearised about its reference configuration.

Each bond's element stiffness (the dimension's `element_stiffness`) is minus the Jacobian
of its end loads (`element_loads`) with respect to the end DOFs at zero displacement: in
2D by `jacfwd`, in 3D the classical Euler–Bernoulli element in the bond frame, which the
tests check against that Jacobian. The global K (DOF `DOFS·p + c`: [u_x, u_y, θ] per DE in
2D, [u, φ] in 3D) is assembled sparse (scipy). `solve` imposes prescribed DOFs; `rigid_pins` removes the rigid modes
left free by them; `max_frequency` is the lattice's largest angular frequency (the
exact explicit stability limit is 2/ω_max). The static tensile test built on these is
`jaxdem.tensile.static`. K is linear in E_B, so it is assembled for E_B = 1 and scaled.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from jaxdem import defaults, dims
from jaxdem.engine.beam import section
from jaxdem.sample.base import Sample


def local_stiffness(d0, L0, EA, EI, GJ=0.0):
    """(M, 2·DOFS, 2·DOFS) element stiffness matrices of bonds d0 (M, dim), L0 (M,);
    GJ = G_B J_t, the torsion stiffness (3D). The dimension's `element_stiffness`."""
    return dims.of(int(d0.shape[-1])).element_stiffness(d0, L0, EA, EI, GJ)


def element_dofs(sample: Sample) -> np.ndarray:
    """(M, 2·DOFS) global DOF indices of every bond's element (i's DOFs, then j's)."""
    k, pairs = dims.of(sample.dim).DOFS, sample.pairs
    return np.concatenate([k * pairs[:, :1] + np.arange(k), k * pairs[:, 1:] + np.arange(k)], axis=1)


def stiffness(sample: Sample, young: float = 1.0, radius_ratio: float = 0.3,
              poisson: float = defaults.BEAM_POISSON) -> sp.csr_matrix:
    """Global stiffness K [SI: N/m, N, N·m per unit DOF] of the intact bond network
    (ν_B sets the torsion stiffness G_B J_t = E_B I/(1 + ν_B) of the 3D law)."""
    d = dims.of(sample.dim)
    x0, pairs = sample.position, sample.pairs
    # lengths in units of r̄ keep the Jacobian well scaled; K is rescaled to SI below
    L = sample.mean_radius
    d0 = (x0[pairs[:, 1]] - x0[pairs[:, 0]]) / L
    _, A, I = (float(v) for v in section(radius_ratio, 1.0))
    kl = np.asarray(local_stiffness(jnp.asarray(d0), jnp.linalg.norm(jnp.asarray(d0), axis=1),
                                    A, I, I / (1.0 + poisson)))  # E = 1, lengths in r̄
    gs, qs = d.dof_scales(L)
    kl = kl * young * np.outer(gs, 1.0 / qs)
    n = sample.n_particles * d.DOFS
    dofs = element_dofs(sample)
    width = dofs.shape[1]
    rows = np.repeat(dofs, width, axis=1).ravel()
    cols = np.tile(dofs, (1, width)).ravel()
    return sp.coo_matrix((kl.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def rigid_pins(sample: Sample, held: np.ndarray, axis: int) -> np.ndarray:
    """DOFs to hold at zero so that K restricted to the rest is regular, given the DEs
    `held` whose translation along the loading `axis` is prescribed: in each connected
    component that holds a prescribed DE, one DE's DOFs of the rigid modes left free (the
    dimension's `rigid_dofs`: the transverse translation in 2D; both transverse
    translations and the rotation about the axis in 3D), and every DOF of a component
    that holds none."""
    d = dims.of(sample.dim)
    k = d.DOFS
    n = sample.n_particles
    adj = sp.coo_matrix((np.ones(sample.n_bonds), (sample.pairs[:, 0], sample.pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(adj, directed=False)
    free = np.asarray(d.rigid_dofs(axis))
    pins = []
    for c in np.unique(label):
        members = np.flatnonzero(label == c)
        anchored = members[held[members]]
        if anchored.size:
            pins.extend(k * anchored[0] + free)
        else:
            pins.extend((k * members[:, None] + np.arange(k)).ravel())
    return np.asarray(pins, dtype=np.int64)


def solve(K: sp.spmatrix, fixed: np.ndarray, u: np.ndarray, load: np.ndarray | None = None) -> np.ndarray:
    """Solve K u = load for the free DOFs, the DOFs where `fixed` holds keeping their
    values in `u`."""
    u = np.array(u, dtype=np.float64)
    free = np.flatnonzero(~fixed)
    Kc = K.tocsc()
    rhs = -(Kc[free][:, np.flatnonzero(fixed)] @ u[fixed])
    if load is not None:
        rhs = rhs + load[free]
    u[free] = spla.spsolve(Kc[free][:, free].tocsc(), rhs)
    return u


def max_frequency(sample: Sample, young: float, radius_ratio: float, de_density: float,
                  poisson: float = defaults.BEAM_POISSON) -> float:
    """Largest angular frequency ω_max [rad/s] of the free lattice: the exact explicit
    stability limit is Δt < 2/ω_max."""
    K = stiffness(sample, young, radius_ratio, poisson)
    m = de_density * sample.de_volume
    J = defaults.INERTIA_FACTOR * m * sample.radius**2
    s = 1.0 / np.sqrt(dims.of(sample.dim).dof_mass(m, J))
    A = sp.diags(s) @ K @ sp.diags(s)
    lam = spla.eigsh(A, k=1, which="LA", tol=1e-4, return_eigenvectors=False,
                     v0=np.ones(A.shape[0]))[0]
    return float(np.sqrt(max(lam, 0.0)))
