"""The planar check (docs/model.md §3, 3D): a one-layer 3D sample moving in its plane is
the 2D run.

The 2D sample is a triangular lattice of disks (`triangular_lattice`); the 3D one has the
same spheres at (x, y, 0), the same bonds, r̄ and ρ_DE (both dimensions use sphere masses
m = ρ_DE 4/3 π r³ and J = 0.4 m r², `jaxdem.engine.beam.masses`). Initial in-plane
displacements and velocities, rotations and spins about z only. For such motion the 3D
law reduces exactly to the 2D one (the end rotation about the normal is φ of the 2D law,
bending about the in-plane axis and torsion stay zero), and the drift about z is an
addition of angles, so after 200 steps u_xy, the quaternion's angle about z,
2 atan2(q_z, q_w), and θ, and the forces and moments agree to round-off:
1e-12 relative to each field's largest value, and u_z, ω_x, ω_y, f_z, τ_x, τ_y vanish.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.dims import three
from jaxdem.engine import boundary as boundaries, driver
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import stability
from jaxdem.units import Units

BEAM = BeamParams()
FLAT = triangular_lattice(7, 6)
LAYER = Sample(position=np.concatenate([FLAT.position, np.zeros((FLAT.n_particles, 1))], axis=1),
               radius=FLAT.radius, pairs=FLAT.pairs,
               length=np.append(FLAT.length, 2 * FLAT.mean_radius), thickness=None,
               de_density=FLAT.de_density, mean_radius=FLAT.mean_radius)
UNITS = Units.for_sample(FLAT.mean_radius, FLAT.de_density)
STEPS = 200


def _run(sample, u, theta, v, omega, backend):
    geo = make_geometry(sample, UNITS)
    st = dataclasses.replace(rest_state(geo), u=u, rot=theta, v=v, omega=omega)
    dt = 0.15 * stability.critical_dt(FLAT, BEAM.young, BEAM.radius_ratio, FLAT.de_density)
    params = Params(beam=BEAM, de_density=FLAT.de_density, dt=dt)
    cfg = driver.Config(units=UNITS, stride=20, records=STEPS // 20, breaking=False, backend=backend,
                        energies=False)  # the states are compared
    st = driver.initial_state(st, geo, params, cfg)
    return driver.simulate(st, geo, params, boundaries.free(geo.n_particles), cfg, STEPS)


def test_both_dimensions_give_a_de_the_mass_and_inertia_of_a_sphere():
    """m = ρ_DE 4/3 π r³, J = 0.4 m r² in 2D and 3D alike (no disk masses in 2D)."""
    params = Params(beam=BEAM, de_density=FLAT.de_density, dt=1.0)
    for s in (FLAT, LAYER):
        c = coefficients(params, make_geometry(s, UNITS), UNITS, jnp.float64)
        m = FLAT.de_density * 4.0 / 3.0 * np.pi * FLAT.radius**3
        np.testing.assert_allclose(np.asarray(c.mass) * UNITS.mass, m, rtol=1e-14)
        np.testing.assert_allclose(np.asarray(c.inertia) * UNITS.mass * UNITS.length**2,
                                   0.4 * m * FLAT.radius**2, rtol=1e-14)


def test_one_layer_3d_run_in_its_plane_is_the_2d_run(backend):
    n = FLAT.n_particles
    k = jax.random.split(jax.random.PRNGKey(3), 4)
    u, v = 0.02 * jax.random.normal(k[0], (n, 2)), 0.01 * jax.random.normal(k[1], (n, 2))
    theta, omega = 0.02 * jax.random.normal(k[2], (n,)), 0.01 * jax.random.normal(k[3], (n,))
    flat = _run(FLAT, u, theta, v, omega, backend)
    pad = lambda a: jnp.concatenate([a, jnp.zeros((n, 1))], axis=1)  # noqa: E731
    z = lambda a: jnp.concatenate([jnp.zeros((n, 2)), a[:, None]], axis=1)  # noqa: E731
    layer = _run(LAYER, pad(u), three.quat_exp(z(theta)), pad(v), z(omega), backend)
    a, b = flat.state, layer.state
    assert int(b.step) == STEPS and float(jnp.abs(a.u - u).max()) > 1e-3  # it moved

    def close(x2, x3):
        scale = float(jnp.abs(x2).max())
        np.testing.assert_allclose(x3, x2, rtol=0, atol=1e-12 * scale)

    close(a.u, b.u[:, :2])
    close(a.v, b.v[:, :2])
    close(a.rot, 2 * jnp.arctan2(b.rot[:, 3], b.rot[:, 0]))
    close(a.omega, b.omega[:, 2])
    close(a.f, b.f[:, :2])
    close(a.tau, b.tau[:, 2])
    for x3, x2 in ((b.u[:, 2], a.u), (b.v[:, 2], a.v), (b.omega[:, :2], a.omega),
                   (b.rot[:, 1:3], a.rot), (b.f[:, 2], a.f), (b.tau[:, :2], a.tau)):
        assert float(jnp.abs(x3).max()) <= 1e-12 * float(jnp.abs(x2).max())
