"""The pure velocity-Verlet step (`jaxdem.engine.step`): the update written out, the
boundary's prescribed DOFs, the force refresh."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.engine import boundary as boundaries, driver, forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.engine.step import refresh_forces, step
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import faces
from jaxdem.statics import stability
from jaxdem.tensile.loading import boundary_motion, make_boundary
from jaxdem.units import Units


def _system():
    s = triangular_lattice(6, 5)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    n = s.n_particles
    st = dataclasses.replace(rest_state(geo), u=0.01 * jax.random.normal(k[0], (n, 2)),
                             rot=0.01 * jax.random.normal(k[1], (n,)),
                             v=0.01 * jax.random.normal(k[2], (n, 2)),
                             omega=0.01 * jax.random.normal(k[3], (n,)))
    dt = 0.15 * stability.critical_dt(s, 2865e9, 0.3, s.de_density)
    params = Params(beam=BeamParams(), de_density=s.de_density, dt=dt)
    coef = coefficients(params, geo, units, jnp.float64)
    cfg = driver.Config(units=units, breaking=True, backend="jax")
    return s, units, geo, refresh_forces(st, geo, coef, cfg), coef, cfg


def test_refresh_forces_is_the_force_pass():
    s, units, geo, st, coef, cfg = _system()
    f, tau, intact = forces.particle_forces(st.u, st.rot, st.intact, geo, coef, True)
    np.testing.assert_array_equal(st.f, f)
    np.testing.assert_array_equal(st.tau, tau)
    np.testing.assert_array_equal(st.intact, intact)


def test_free_step_is_velocity_verlet():
    s, units, geo, st, coef, cfg = _system()
    new = step(st, geo, coef, boundaries.free(s.n_particles), cfg)
    dt = coef.dt
    v_half = st.v + 0.5 * dt * st.f * coef.inv_m[:, None]
    w_half = st.omega + 0.5 * dt * st.tau * coef.inv_J
    u, rot = st.u + dt * v_half, st.rot + dt * w_half
    f, tau, intact = forces.particle_forces(u, rot, st.intact, geo, coef, True)
    np.testing.assert_allclose(new.u, u, rtol=1e-15, atol=0)
    np.testing.assert_allclose(new.rot, rot, rtol=1e-15, atol=0)
    np.testing.assert_allclose(new.f, f, rtol=1e-12, atol=1e-14 * float(jnp.abs(f).max()))
    np.testing.assert_allclose(new.v, v_half + 0.5 * dt * f * coef.inv_m[:, None], rtol=1e-12,
                               atol=1e-14)
    np.testing.assert_allclose(new.omega, w_half + 0.5 * dt * tau * coef.inv_J, rtol=1e-12,
                               atol=1e-14)
    assert int(new.step) == int(st.step) + 1


def test_the_boundary_prescribes_its_dofs():
    s, units, geo, st, coef, cfg = _system()
    v_max, ramp = 3.0, 2 * float(coef.dt) * units.time
    b = make_boundary(s, units, v_max=v_max, ramp_time=ramp)
    low, high = faces(s, 0)
    new = st
    for _ in range(3):
        new = step(new, geo, coef, b, cfg)
    t = 3 * coef.dt
    U, V = boundary_motion(t, v_max / units.velocity, ramp / units.time)
    np.testing.assert_allclose(new.u[high, 0], float(U), rtol=1e-14)
    np.testing.assert_allclose(new.v[high, 0], float(V), rtol=1e-14)
    np.testing.assert_array_equal(new.u[low, 0], 0.0)
    np.testing.assert_array_equal(new.v[low, 0], 0.0)
    free = ~(low | high)
    assert float(jnp.abs(new.u[free, 0] - st.u[free, 0]).max()) > 0  # the rest moves freely
    assert float(jnp.abs(new.u[high, 1] - st.u[high, 1]).max()) > 0  # other components free
