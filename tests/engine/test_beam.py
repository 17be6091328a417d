"""The beam section, the per-run coefficients and the one failure criterion
(`jaxdem.engine.beam`)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import defaults
from jaxdem.engine import beam
from jaxdem.engine.state import BeamParams, Params, make_geometry
from jaxdem.sample import triangular_lattice
from jaxdem.units import Units

LAM, RBAR = 0.3, 1.0
RB, A, I = (float(x) for x in beam.section(LAM, RBAR))


def test_section():
    np.testing.assert_allclose(RB, LAM * RBAR, rtol=1e-15)
    np.testing.assert_allclose(A, np.pi * RB**2, rtol=1e-15)
    np.testing.assert_allclose(I, np.pi * RB**4 / 4, rtol=1e-15)


def test_equivalent_stress():
    N, M = 3.0, 0.5
    np.testing.assert_allclose(beam.equivalent_stress(N, 0.0, A, I, RB), N / A)
    # M is the largest bending moment magnitude (of the end moments M and −2M: 2M)
    np.testing.assert_allclose(beam.equivalent_stress(0.0, 2 * M, A, I, RB), 2 * M * RB / I)
    assert beam.equivalent_stress(-N, 0.0, A, I, RB) == 0.0  # compression: τ = 0
    # the general Rankine form reduces to the 2D one at τ = 0
    np.testing.assert_allclose(beam.equivalent_stress(N, M, A, I, RB, T=0.0, J_t=2 * I),
                               beam.equivalent_stress(N, M, A, I, RB), rtol=1e-14)


def test_equivalent_stress_with_torsion_is_rankine():
    T, J_t = 0.2, 2 * I
    tau = T * RB / J_t
    # pure torsion: σ_eq = τ (either sign of T)
    for t in (T, -T):
        np.testing.assert_allclose(beam.equivalent_stress(0.0, 0.0, A, I, RB, T=t, J_t=J_t), tau,
                                   rtol=1e-14)
    N = 3.0
    s = N / A
    np.testing.assert_allclose(beam.equivalent_stress(N, 0.0, A, I, RB, T=T, J_t=J_t),
                               0.5 * (s + np.sqrt(s**2 + 4 * tau**2)), rtol=1e-14)
    assert float(beam.equivalent_stress(-N, 0.0, A, I, RB, T=T, J_t=J_t)) > 0  # τ ≠ 0


def test_coefficients_in_internal_units():
    s = triangular_lattice(4, 3)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    p = Params(beam=BeamParams(), de_density=s.de_density, dt=1e-12)
    c = beam.coefficients(p, geo, units, jnp.float64)
    E = defaults.BEAM_YOUNG / units.pressure
    rb, a, i = beam.section(defaults.BEAM_RADIUS_RATIO, s.mean_radius / units.length)
    np.testing.assert_allclose(c.EA, E * a, rtol=1e-14)
    np.testing.assert_allclose(c.EI, E * i, rtol=1e-14)
    np.testing.assert_allclose(c.k_axial, E * a / geo.L0, rtol=1e-14)
    np.testing.assert_allclose(c.k_bend, 2 * E * i / geo.L0, rtol=1e-14)
    np.testing.assert_allclose(c.dt, 1e-12 / units.time, rtol=1e-14)
    np.testing.assert_allclose(c.strength, defaults.BEAM_STRENGTH / units.pressure, rtol=1e-14)
    m, J = beam.masses(s.radius, s.de_density)
    np.testing.assert_allclose(c.mass * units.mass, m, rtol=1e-13)
    np.testing.assert_allclose(c.inertia, defaults.INERTIA_FACTOR * c.mass * geo.radius**2,
                               rtol=1e-13)
    np.testing.assert_allclose(c.inv_m * c.mass, 1.0, rtol=1e-15)
    assert c.k_axial.shape == (s.n_bonds,)
    with pytest.raises(AttributeError):
        c.v_max  # the experiment's parameters travel in its Boundary
