"""The dimension seam's contract: every `jaxdem.dims` module provides the same interface,
its loads are the exact negative gradients of its energy, and a dimension that is not
implemented is refused where a run, a solve or a file is prepared, with one message."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import dims
from jaxdem.engine.state import make_geometry
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import Sample
from jaxdem.units import Units

INTERFACE = ("DIM", "ROTATION_DOFS", "DOFS", "Loads", "rest_rotation", "zero_spin", "kick_spin",
             "drift_rotation", "stiffness_of", "law_args", "law", "no_law", "loads", "bond_energy",
             "bond_frames", "element_loads", "dof_scales", "dof_mass", "rigid_dofs")


def test_every_dimension_provides_the_interface(dim):
    d = dims.of(dim)
    missing = [name for name in INTERFACE if not hasattr(d, name)]
    assert not missing, f"{dim}D lacks {missing}"
    assert d.DIM == dim and d.DOFS == d.DIM + d.ROTATION_DOFS


def _cubic_block(n=(3, 3, 2), r=1e-9, seed=0):
    """A jittered simple-cubic block bonded to its nearest neighbours (3D)."""
    rng = np.random.default_rng(seed)
    pos = np.stack(np.meshgrid(*[np.arange(k) * 2 * r for k in n], indexing="ij"), -1).reshape(-1, 3)
    pos += 0.02 * r * rng.normal(size=pos.shape)
    pairs = np.array([(i, j) for i in range(len(pos)) for j in range(i + 1, len(pos))
                      if np.linalg.norm(pos[i] - pos[j]) < 2.3 * r])
    return Sample(position=pos, radius=np.full(len(pos), r), pairs=pairs,
                  length=np.array(n) * 2 * r, thickness=2 * r, de_density=6060.0, mean_radius=r)


LATTICES = {2: lambda: triangular_lattice(5, 4), 3: _cubic_block}  # a small bonded sample per dimension


class _Stiff:  # the per-bond stiffnesses `stiffness_of` reads from a Coef
    def __init__(self, m, L0):
        self.k_axial, self.k_bend, self.k_twist = 0.7 / L0, 0.02 / L0, 0.013 / L0


def _lattice_state(dim, seed=0):
    s = LATTICES[dim]()
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    d = dims.of(dim)
    k = jax.random.split(jax.random.PRNGKey(seed), 2)
    u = 0.05 * jax.random.normal(k[0], (s.n_particles, dim))
    rest = d.rest_rotation(s.n_particles, jnp.float64)
    rot = rest + 0.1 * jax.random.normal(k[1], jnp.shape(rest))
    if rot.ndim == 2:  # quaternions: back to unit norm
        rot = rot / jnp.linalg.norm(rot, axis=1, keepdims=True)
    return d, geo, u, rot, d.stiffness_of(_Stiff(geo.n_bonds, geo.L0))


def test_loads_are_minus_the_gradient_of_the_energy(dim):
    """Σ over bonds of the loads on each DE equals −∂(Σ U)/∂(u, rotation), to round-off."""
    d, geo, u, rot, k = _lattice_state(dim)
    phi = jnp.zeros((geo.n_particles, d.ROTATION_DOFS))

    def total(u, phi):  # rotations perturbed by φ: θ + φ in 2D, exp(φ) ⊗ q in 3D
        r = rot + phi[:, 0] if d.ROTATION_DOFS == 1 else d.quat_mul(d.quat_exp(phi), rot)
        return jnp.sum(d.bond_energy(d.law_args(u, r, geo, k)))

    gu, gr = jax.grad(total, argnums=(0, 1))(u, phi)
    gr = gr[:, 0] if d.ROTATION_DOFS == 1 else gr
    loads = d.loads(d.law(d.law_args(u, rot, geo, k)))
    n = geo.n_particles
    f = jnp.stack([jax.ops.segment_sum(c, geo.j, n) - jax.ops.segment_sum(c, geo.i, n)
                   for c in loads.force_j], axis=1)
    m = [jax.ops.segment_sum(a, geo.i, n) + jax.ops.segment_sum(b, geo.j, n)
         for a, b in zip(loads.moment_i, loads.moment_j)]
    m = m[0] if len(m) == 1 else jnp.stack(m, axis=1)
    scale = float(jnp.abs(gu).max())
    np.testing.assert_allclose(f, -gu, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(m, -gr, rtol=0, atol=1e-12 * float(jnp.abs(gr).max()))


def test_no_law_is_zero_and_shaped_as_the_law(dim):
    d, geo, u, rot, k = _lattice_state(dim)
    args = d.law_args(u, rot, geo, k)
    full, zero = d.law(args), d.no_law(args)
    assert jax.tree_util.tree_structure(full) == jax.tree_util.tree_structure(zero)
    for a, z in zip(jax.tree_util.tree_leaves(full), jax.tree_util.tree_leaves(zero)):
        assert a.shape == z.shape and a.dtype == z.dtype and not np.any(np.asarray(z))


def test_a_dimension_not_implemented_is_refused_with_one_message():
    with pytest.raises(NotImplementedError, match="4D samples are not supported yet"):
        dims.of(4)


def test_a_3d_sample_needs_its_mean_radius():
    s = _cubic_block()
    with pytest.raises(ValueError, match="must give its mean radius"):
        Sample(position=s.position, radius=s.radius, pairs=s.pairs, length=s.length,
               thickness=s.thickness, de_density=s.de_density)
