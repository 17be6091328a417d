"""Gradients of 3D results with respect to the beam parameters E_B (`young`) and λ
(`radius_ratio`) against central finite differences.

- Through the 3D scan: the kinetic energy (translational and rotational) after 60
  velocity-Verlet steps of a free fcc cell (14 DEs) started from random displacements,
  rotations and velocities (the driver's `chunk`, jitted once for the derivatives and
  once for the value). The derivatives are taken in forward mode (`jax.jacfwd`, both
  parameters at once): JAX's reverse mode is the transpose of the same linearisation,
  and compiling it through the 3D scan costs ≈ 10× the forward pass's compile.
- Through the 3D static tensile solve along z (`calibration.objectives.StaticModel`,
  implicit differentiation of the sparse solve): the macroscopic E and ν of an fcc block.

Central differences with a relative step h are accurate to O(h²) times the function's
curvature on the scale of the parameter, round-off O(1e-16/h). The static responses are
smooth on that scale: h = 1e-4. The kinetic energy after 60 steps oscillates with the
phase ω t ∝ √E_B, which magnifies the third derivative: its difference error was
measured to fall as h² (4e-6 at h = 1e-4, 1.6e-7 at 2e-5, 3e-9 at 3e-6), so h = 3e-6
there. Tolerance rtol 1e-6. E ∝ E_B exactly and ν does not depend on E_B, so ∂E/∂E_B = E/E_B and
∂ν/∂E_B = 0 are checked too.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from calibration.objectives import StaticModel
from jaxdem.dims import three
from jaxdem.engine import boundary as boundaries, driver
from jaxdem.engine.beam import masses
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import fcc_lattice
from jaxdem.statics import stability
from jaxdem.units import Units

YOUNG, LAM, RTOL = 2865e9, 0.3, 1e-6


def _central(f, x, h=1e-4):
    return (f(x * (1 + h)) - f(x * (1 - h))) / (2 * h * x)


def test_scan_gradient_matches_central_differences():
    s = fcc_lattice(1, 1, 1)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    n = s.n_particles
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    st = dataclasses.replace(
        rest_state(geo), u=0.01 * jax.random.normal(k[0], (n, 3)),
        rot=three.quat_exp(0.01 * jax.random.normal(k[1], (n, 3))),
        v=0.01 * jax.random.normal(k[2], (n, 3)), omega=0.01 * jax.random.normal(k[3], (n, 3)))
    dt = 0.15 * stability.critical_dt(s, YOUNG, LAM, s.de_density)
    cfg = driver.Config(units=units, stride=60, records=1, breaking=False, backend="jax",
                        energies=False)
    free = boundaries.free(n)
    n0 = jnp.asarray(float(geo.n_bonds))

    def energy_after(young, lam):
        params = Params(beam=BeamParams(young=young, radius_ratio=lam), de_density=s.de_density, dt=dt)
        st0 = driver.initial_state(st, geo, params, cfg)
        end, _ = driver.chunk(st0, geo, params, free, n0, cfg)
        m, J = masses(geo.radius, s.de_density / units.density)
        return 0.5 * (jnp.sum(m[:, None] * end.v**2) + jnp.sum(J[:, None] * end.omega**2))

    value = jax.jit(energy_after)
    grad = jax.jit(jax.jacfwd(energy_after, argnums=(0, 1)))
    g_young, g_lam = (float(g) for g in grad(YOUNG, LAM))
    assert float(value(YOUNG, LAM)) > 0
    fd_young = _central(lambda y: float(value(y, LAM)), YOUNG, 3e-6)
    fd_lam = _central(lambda lam: float(value(YOUNG, lam)), LAM, 3e-6)
    assert abs(fd_young) > 0 and abs(fd_lam) > 0
    np.testing.assert_allclose(g_young, fd_young, rtol=RTOL)
    np.testing.assert_allclose(g_lam, fd_lam, rtol=RTOL)


def test_static_solve_gradient_matches_central_differences():
    model = StaticModel(fcc_lattice(2, 2, 3), axis=2)
    resp = jax.jit(lambda y, lam: model.response(y, lam))
    jac = jax.jit(jax.jacrev(lambda y, lam: {k: model.response(y, lam)[k] for k in ("young", "poisson")},
                             argnums=(0, 1)))
    y, lam = jnp.asarray(YOUNG), jnp.asarray(LAM)
    r0, J = resp(y, lam), jac(y, lam)
    assert 0 < float(r0["young"]) < YOUNG and 0 < float(r0["poisson"]) < 0.5
    for key in ("young", "poisson"):
        fd_young = _central(lambda v: float(resp(v, lam)[key]), YOUNG)
        fd_lam = _central(lambda v: float(resp(y, v)[key]), LAM)
        scale_y = float(r0[key]) / YOUNG  # E ∝ E_B: ∂E/∂E_B = E/E_B; ν: 0
        np.testing.assert_allclose(float(J[key][0]), fd_young, rtol=RTOL, atol=RTOL * abs(scale_y) * 1e-3)
        np.testing.assert_allclose(float(J[key][1]), fd_lam, rtol=RTOL)
    np.testing.assert_allclose(float(J["young"][0]), float(r0["young"]) / YOUNG, rtol=1e-12)
    assert abs(float(J["poisson"][0])) < 1e-12 * float(r0["poisson"]) / YOUNG
