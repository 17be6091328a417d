"""A rigid motion of a whole 3D sample loads nothing: the engine's force pass
(`jaxdem.engine.forces.particle_forces`) on the embedded random sample `dense3d`, every
DE displaced by u = R (x0 − c) + c + t − x0 and turned by the same rotation R (its
quaternion relative to the reference), R about a generic axis by any angle, also past π.

Analytic value: zero force and zero moment on every DE (and zero strain energy). The
tolerance is round-off: |f| ≤ 1e-12 k_A L0 and |τ| ≤ 1e-12 k_A L0², with k_A L0 = E_B A
the axial force of a beam at unit strain (internal units), i.e. the loads of a strain of
1e-12; U ≤ 1e-24 k_A L0² per bond.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import defaults, io
from jaxdem.dims import three
from jaxdem.engine import backends
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry
from jaxdem.units import Units

SAMPLE = io.read_sample(defaults.sample_path("dense3d"))
UNITS = Units.for_sample(SAMPLE.mean_radius, SAMPLE.de_density)
GEO = make_geometry(SAMPLE, UNITS)
COEF = coefficients(Params(beam=BeamParams(), de_density=SAMPLE.de_density, dt=1e-15),
                    GEO, UNITS, jnp.float64)
INTACT = jnp.ones((GEO.n_bonds,), bool)


@functools.partial(jax.jit, static_argnames="backend")
def _loads(u, q, backend):
    f, tau, _ = backends.forces_fn(backend)(u, q, INTACT, GEO, COEF, False)
    return f, tau, backends.energy_fn(backend)(u, q, INTACT, GEO, COEF)


@pytest.mark.parametrize("angle", [0.4, 2.5, np.pi, 4.0, 2 * np.pi + 1.0])
def test_rigid_rotation_of_the_whole_sample_gives_no_load(angle, backend):
    rng = np.random.default_rng(int(angle * 100))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q = three.quat_exp(jnp.asarray(angle * axis))
    R = np.asarray(three.quat_matrix(q))
    x0 = np.asarray(GEO.x0)
    c = x0.mean(0) + rng.normal(size=3)  # any centre
    shift = rng.normal(size=3) * 3.0  # and any translation (internal units: r̄)
    u = (x0 - c) @ R.T + c + shift - x0
    f, tau, U = _loads(jnp.asarray(u), jnp.broadcast_to(q, (GEO.n_particles, 4)), backend)
    scale = float(COEF.EA)  # k_A L0: a beam's axial force at unit strain
    L0 = float(np.max(np.asarray(GEO.L0)))
    assert float(jnp.abs(f).max()) < 1e-12 * scale
    assert float(jnp.abs(tau).max()) < 1e-12 * scale * L0
    assert float(U) < 1e-24 * scale * L0 * GEO.n_bonds
