"""Gradients of 3D results with respect to the beam parameters E_B (`young`) and λ
(`radius_ratio`) against central finite differences.

- Through the 3D scan: the kinetic energy (translational and rotational) after 60
  velocity-Verlet steps of a free fcc cell (14 DEs) started at the reference
  configuration with random velocities and spins (the driver's `chunk`). The derivatives are taken in forward
  mode (`jax.jvp`): JAX's reverse mode is the transpose of the same linearisation,
  and compiling it through the 3D scan costs ≈ 4× the forward pass's compile (≈ 60 s on
  a 2-core machine). One compiled `jax.jvp` gives the values for the differences too.
- Through the 3D static tensile solve along z (`calibration.objectives.StaticModel`,
  implicit differentiation of the sparse solve): the macroscopic E and ν of an fcc block
  (2 × 2 × 3 cells), also in forward mode.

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
import pytest

from calibration.objectives import StaticModel
from jaxdem.engine import boundary as boundaries, driver
from jaxdem.dims import three
from jaxdem.engine.beam import equivalent_stress, masses, section
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import fcc_lattice
from jaxdem.statics import stability
from jaxdem.tensile import static
from jaxdem.units import Units

YOUNG, LAM, NU_B, RTOL = 2865e9, 0.3, 0.3, 1e-6


def _central(f, x, h=1e-4):
    return (f(x * (1 + h)) - f(x * (1 - h))) / (2 * h * x)


def test_scan_gradient_matches_central_differences():
    s = fcc_lattice(1, 1, 1)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    n = s.n_particles
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    # from the reference configuration: the initial loads are zero whatever E_B and λ,
    # so the state needs no force pass outside the scan (one law less to compile)
    st = dataclasses.replace(rest_state(geo), v=0.01 * jax.random.normal(k[2], (n, 3)),
                             omega=0.01 * jax.random.normal(k[3], (n, 3)))
    dt = 0.15 * stability.critical_dt(s, YOUNG, LAM, s.de_density)
    cfg = driver.Config(units=units, stride=60, records=1, breaking=False, backend="jax",
                        energies=False)
    free = boundaries.free(n)
    n0 = jnp.asarray(float(geo.n_bonds))

    def energy_after(young, lam):
        params = Params(beam=BeamParams(young=young, radius_ratio=lam), de_density=s.de_density, dt=dt)
        end, _ = driver.chunk(st, geo, params, free, n0, cfg)
        m, J = masses(geo.radius, s.de_density / units.density)
        return 0.5 * (jnp.sum(m[:, None] * end.v**2) + jnp.sum(J[:, None] * end.omega**2))

    # one compiled forward-mode pass gives the value and the derivative along a tangent
    jvp = jax.jit(lambda y, lam, ty, tl: jax.jvp(energy_after, (y, lam), (ty, tl)))
    value = lambda y, lam: float(jvp(y, lam, 0.0, 0.0)[0])  # noqa: E731
    g_young = float(jvp(YOUNG, LAM, 1.0, 0.0)[1])
    g_lam = float(jvp(YOUNG, LAM, 0.0, 1.0)[1])
    assert value(YOUNG, LAM) > 0
    fd_young = _central(lambda y: value(y, LAM), YOUNG, 3e-6)
    fd_lam = _central(lambda lam: value(YOUNG, lam), LAM, 3e-6)
    assert abs(fd_young) > 0 and abs(fd_lam) > 0
    np.testing.assert_allclose(g_young, fd_young, rtol=RTOL)
    np.testing.assert_allclose(g_lam, fd_lam, rtol=RTOL)


BLOCK = fcc_lattice(2, 2, 3)


@pytest.fixture(scope="module")
def model():
    return StaticModel(BLOCK, axis=2, poisson=NU_B)


def test_static_solve_gradient_matches_central_differences(model):

    def response(y, lam):
        r = model.response(y, lam)
        return r["young"], r["poisson"]

    jvp = jax.jit(lambda y, lam, ty, tl: jax.jvp(response, (y, lam), (ty, tl)))
    value = lambda y, lam: [float(x) for x in jvp(y, lam, 0.0, 0.0)[0]]  # noqa: E731
    d_young = [float(x) for x in jvp(YOUNG, LAM, 1.0, 0.0)[1]]  # ∂(E, ν)/∂E_B
    d_lam = [float(x) for x in jvp(YOUNG, LAM, 0.0, 1.0)[1]]  # ∂(E, ν)/∂λ
    E, nu = value(YOUNG, LAM)
    assert 0 < E < YOUNG and 0 < nu < 0.5
    fd_young = [_central(lambda v: value(v, LAM)[k], YOUNG) for k in range(2)]
    fd_lam = [_central(lambda v: value(YOUNG, v)[k], LAM) for k in range(2)]
    np.testing.assert_allclose(d_lam, fd_lam, rtol=RTOL)
    np.testing.assert_allclose(d_young[0], fd_young[0], rtol=RTOL)
    np.testing.assert_allclose(d_young[0], E / YOUNG, rtol=1e-12)  # E ∝ E_B
    assert abs(d_young[1]) < 1e-12 * nu / YOUNG and abs(fd_young[1]) < 1e-9 * nu / YOUNG  # ν(λ) only


def test_static_first_failure_surrogate_is_the_3d_failure_criterion(model):
    """σ_1/σ_B^f = σ̄/max_b σ_eq,b of the static model equals the engine's criterion (the
    3D generalised loads N, T, M_k of `jaxdem.dims.three`, bending magnitude and torsion
    in σ_eq) evaluated on the static solution at ε = 1e-8 (linear to 1e-8), rtol 1e-6."""
    eps = 1e-8
    res = static.tensile(BLOCK, YOUNG, LAM, strain=eps, axis="z", poisson=NU_B)
    rb, A, I = (float(x) for x in section(LAM, BLOCK.mean_radius))
    p = BLOCK.pairs
    d0 = BLOCK.position[p[:, 1]] - BLOCK.position[p[:, 0]]
    L0 = np.linalg.norm(d0, axis=1)
    du = res.displacement[p[:, 1]] - res.displacement[p[:, 0]]
    q = three.quat_exp(jnp.asarray(res.rotation))
    N, T, Mi, Mj = jax.jit(jax.vmap(three.generalised_loads))(
        jnp.asarray(d0), jnp.asarray(du), q[p[:, 0]], q[p[:, 1]], YOUNG * A / L0,
        YOUNG * I / ((1 + NU_B) * L0), 2 * YOUNG * I / L0)
    M = jnp.maximum(jnp.linalg.norm(Mi, axis=1), jnp.linalg.norm(Mj, axis=1))
    s_eq = equivalent_stress(N, M, A, I, rb, T, 2 * I)
    assert float(jnp.abs(T).max()) > 0 and float(M.max()) > 0  # torsion and bending act
    expect = res.young * eps / float(s_eq.max())
    np.testing.assert_allclose(model.evaluate(YOUNG, LAM)["strength_ratio"], expect, rtol=1e-6)
