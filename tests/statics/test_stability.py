"""Numerical stability: unstable steps refused before they blow up, extreme inputs give
finite results or clear errors, gradients through a scan stay finite and match FD.
(Long versions: bench/stability.py; findings: docs/stability.md.)"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import defaults
from jaxdem.engine import boundary as boundaries, driver, forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.engine.step import refresh_forces, step
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import stability
from jaxdem.tensile.run import tensile_test
from jaxdem.units import Units

LATTICE = triangular_lattice(10, 9)


def test_fraction_beyond_the_exact_limit_is_refused_by_name():
    lim = stability.stability_limit(LATTICE, 2865e9, 0.3, LATTICE.de_density)
    dtc = stability.critical_dt(LATTICE, 2865e9, 0.3, LATTICE.de_density)
    # refused from 0.95 × 2/ω_max on: finite amplitude blows up ≈ 2 % below the limit
    for f in (1.02, 0.96):
        with pytest.raises(stability.TimeStepError, match="Δt_c"):
            stability.time_step(LATTICE, 2865e9, 0.3, LATTICE.de_density, f * lim / dtc)
    dt, _ = stability.time_step(LATTICE, 2865e9, 0.3, LATTICE.de_density, 0.94 * lim / dtc)
    assert dt < stability.LIMIT_MARGIN * lim
    assert stability.LIMIT_MARGIN == defaults.LIMIT_MARGIN


def test_fraction_checks_and_the_default_fraction():
    for bad in (0.0, -0.1, float("nan"), 1.0, 1.5):
        with pytest.raises(stability.TimeStepError, match="fraction"):
            stability.check_fraction(bad)
    dt, dtc = stability.time_step(LATTICE, 2865e9, 0.3, LATTICE.de_density)
    assert dt == pytest.approx(defaults.DT_FRACTION * dtc, rel=1e-15)


def _free(amp=0.01):
    units = Units.for_sample(LATTICE.mean_radius, LATTICE.de_density)
    geo = make_geometry(LATTICE, units)
    k = jax.random.split(jax.random.PRNGKey(0), 2)
    st = dataclasses.replace(rest_state(geo), u=amp * jax.random.normal(k[0], (LATTICE.n_particles, 2)),
                             omega=0.01 * jax.random.normal(k[1], (LATTICE.n_particles,)))
    return units, geo, st, boundaries.free(LATTICE.n_particles)


def test_just_below_the_limit_stays_bounded_just_above_blows_up_loudly(backend):
    units, geo, st, free = _free()
    lim = stability.stability_limit(LATTICE, 2865e9, 0.3, LATTICE.de_density)
    cfg = driver.Config(units=units, stride=50, records=40, breaking=False, backend=backend)
    ok = Params(beam=BeamParams(), de_density=LATTICE.de_density, dt=0.95 * lim)
    tr = driver.simulate(driver.initial_state(st, geo, ok, cfg), geo, ok, free, cfg, 2000)
    e = tr.history["kinetic_energy"] + tr.history["strain_energy"]
    assert np.all(np.isfinite(e)) and np.ptp(e) / e.mean() < 0.5
    bad = Params(beam=BeamParams(), de_density=LATTICE.de_density, dt=1.3 * lim)
    with pytest.raises(driver.NonFiniteError, match="step"):
        driver.simulate(driver.initial_state(st, geo, bad, cfg), geo, bad, free, cfg, 20000)


@pytest.mark.parametrize("rate", [1e9, 1e10])
def test_extreme_rates_give_finite_results(rate, backend):
    r = tensile_test(LATTICE, strain_rate=rate, protocol="linear", max_strain=2e-3, backend=backend)
    assert r.config["backend"] == backend
    assert all(np.all(np.isfinite(v)) for v in r.history.values())
    assert np.isfinite(r.scalars["uts"]) and r.scalars["uts"] >= 0  # 1e10: ≈ 2 steps to 2e-3


def test_stiff_beams_and_tiny_des_give_finite_results(backend):
    tiny = Sample(position=LATTICE.position * 1e-3, radius=LATTICE.radius * 1e-3,
                  pairs=LATTICE.pairs, length=LATTICE.length * 1e-3,
                  thickness=LATTICE.thickness * 1e-3, de_density=LATTICE.de_density)
    for sample, young in ((LATTICE, 2865e12), (tiny, 2865e9)):
        r = tensile_test(sample, strain_rate=1e8, protocol="linear", beam=BeamParams(young=young),
                         max_strain=1e-3, backend=backend)
        assert all(np.all(np.isfinite(v)) for v in r.history.values())


def test_gradient_through_a_scan_is_finite_and_matches_finite_differences():
    units, geo, st, free = _free(amp=0.003)
    cfg = driver.Config(units=units, breaking=False, backend="jax")
    dt = 0.15 * stability.critical_dt(LATTICE, 2865e9, 0.3, LATTICE.de_density)

    def energy(young):  # strain energy after 1000 steps [internal units]
        p = Params(beam=BeamParams(young=young), de_density=LATTICE.de_density, dt=dt)
        coef = coefficients(p, geo, units, jnp.float64)
        s = refresh_forces(st, geo, coef, cfg)
        s, _ = jax.lax.scan(lambda c, _: (step(c, geo, coef, free, cfg), None), s, None,
                            length=1000)
        return forces.strain_energy(s.u, s.rot, s.intact, geo, coef)

    y = 2865e9
    _, g = jax.jvp(energy, (jnp.float64(y),), (jnp.float64(1.0),))  # forward mode: no tape
    h = 1e-6 * y  # central FD: truncation ~h², round-off ~eps/h
    fd = (energy(y + h) - energy(y - h)) / (2 * h)
    assert np.isfinite(float(g))
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-4)
