"""The dimension seam's contract: every `jaxdem.dims` module provides the same interface,
its loads are the exact negative gradients of its energy, and a dimension that is not
implemented is refused where a run, a solve or a file is prepared, with one message."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import dims, io
from jaxdem.engine.state import make_geometry
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import linear
from jaxdem.tensile import run, static
from jaxdem.units import Units

INTERFACE = ("DIM", "ROTATION_DOFS", "DOFS", "Loads", "rest_rotation", "zero_spin", "kick_spin",
             "drift_rotation", "law_args", "law", "no_law", "loads", "bond_energy", "end_loads",
             "dof_scales", "dof_mass")


def test_every_dimension_provides_the_interface(dim):
    d = dims.of(dim)
    missing = [name for name in INTERFACE if not hasattr(d, name)]
    assert not missing, f"{dim}D lacks {missing}"
    assert d.DIM == dim and d.DOFS == d.DIM + d.ROTATION_DOFS


LATTICES = {2: lambda: triangular_lattice(5, 4)}  # a small bonded sample per dimension


def _lattice_state(dim, seed=0):
    s = LATTICES[dim]()
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    d = dims.of(dim)
    k = jax.random.split(jax.random.PRNGKey(seed), 2)
    u = 0.05 * jax.random.normal(k[0], (s.n_particles, dim))
    rot = d.rest_rotation(s.n_particles, jnp.float64) + 0.1 * jax.random.normal(
        k[1], jnp.shape(d.rest_rotation(s.n_particles, jnp.float64)))
    ka = 0.7 * jnp.ones(geo.n_bonds) / geo.L0
    kb = 0.02 * jnp.ones(geo.n_bonds) / geo.L0
    return d, geo, u, rot, ka, kb


def test_loads_are_minus_the_gradient_of_the_energy(dim):
    """Σ over bonds of the loads on each DE equals −∂(Σ U)/∂(u, rotation), to round-off."""
    d, geo, u, rot, ka, kb = _lattice_state(dim)

    def total(u, rot):
        return jnp.sum(d.bond_energy(d.law_args(u, rot, geo, ka, kb)))

    gu, gr = jax.grad(total, argnums=(0, 1))(u, rot)
    loads = d.loads(d.law(d.law_args(u, rot, geo, ka, kb)))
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
    d, geo, u, rot, ka, kb = _lattice_state(dim)
    args = d.law_args(u, rot, geo, ka, kb)
    full, zero = d.law(args), d.no_law(args)
    assert jax.tree_util.tree_structure(full) == jax.tree_util.tree_structure(zero)
    for a, z in zip(jax.tree_util.tree_leaves(full), jax.tree_util.tree_leaves(zero)):
        assert a.shape == z.shape and a.dtype == z.dtype and not np.any(np.asarray(z))


def _sample_3d():
    rng = np.random.default_rng(0)
    pos = np.stack(np.meshgrid(*[np.arange(3) * 2.0e-9] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos += 1e-11 * rng.normal(size=pos.shape)
    pairs = np.array([(i, j) for i in range(27) for j in range(i + 1, 27)
                      if np.linalg.norm(pos[i] - pos[j]) < 2.1e-9])
    return Sample(position=pos, radius=np.full(27, 1e-9), pairs=pairs, length=[6e-9] * 3,
                  thickness=2e-9, de_density=6060.0, mean_radius=1e-9)


def test_a_3d_sample_is_refused_where_it_is_prepared(tmp_path):
    s = _sample_3d()
    msg = "3D samples are not supported yet"
    for fn in (lambda: run.tensile_test(s, strain_rate=1e7), lambda: static.moduli(s),
               lambda: linear.stiffness(s), lambda: make_geometry(s, Units.for_sample(1e-9, 6060.0)),
               lambda: dims.of(3)):
        with pytest.raises(NotImplementedError, match=msg):
            fn()
    path = io.write_sample(s, tmp_path / "s3.h5")
    out = subprocess.run([sys.executable, "-m", "jaxdem.cli", "static", str(path)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [f"jaxdem: error: {msg} (this version implements 2D)"]


def test_a_3d_sample_needs_its_mean_radius():
    s = _sample_3d()
    with pytest.raises(ValueError, match="must give its mean radius"):
        Sample(position=s.position, radius=s.radius, pairs=s.pairs, length=s.length,
               thickness=s.thickness, de_density=s.de_density)
