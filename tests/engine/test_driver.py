"""Velocity Verlet: conservation laws, second-order energy error, compile once, NaN guard."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import integrate, stability
from jaxdem.sample import triangular_lattice
from jaxdem.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.units import Units

BEAM = BeamParams()


def _free_system(nx=8, ny=7, seed=0, amp=0.02, precision="float64"):
    """Free lattice (no boundary DEs) with random small displacements and velocities."""
    s = triangular_lattice(nx, ny)
    units = Units.for_sample(s.mean_radius, s.de_density)
    dtype = integrate.DTYPES[precision]
    geo = make_geometry(s, units, dtype, constrain=False)
    k = jax.random.split(jax.random.PRNGKey(seed), 3)
    n = s.n_particles
    st = rest_state(geo, dtype)
    st = dataclasses.replace(
        st, u=amp * jax.random.normal(k[0], (n, 2), dtype),
        v=0.01 * jax.random.normal(k[1], (n, 2), dtype),  # internal units
        omega=0.01 * jax.random.normal(k[2], (n,), dtype))
    dtc = stability.critical_dt(s, BEAM.young, BEAM.radius_ratio, s.de_density)
    return s, units, geo, st, dtc


def _run(geo, st, params, units, n_records, stride, breaking=False):
    cfg = integrate.Config(units=units, stride=stride, records=n_records, breaking=breaking)
    st = integrate.initial_state(st, geo, params, cfg)
    tr = integrate.simulate(st, geo, params, cfg, max_steps=n_records * stride)
    return tr, cfg


def test_momentum_conserved_with_free_boundaries():
    s, units, geo, st, dtc = _free_system()
    params = Params(beam=BEAM, de_density=s.de_density, dt=0.15 * dtc)
    coef = integrate.coefficients(params, geo, units, jnp.float64)
    p0 = jnp.sum(coef.mass[:, None] * st.v, axis=0)
    x = geo.x0 + st.u
    l0 = jnp.sum(coef.mass * (x[:, 0] * st.v[:, 1] - x[:, 1] * st.v[:, 0]) + coef.inertia * st.omega)
    tr, _ = _run(geo, st, params, units, 20, 50)
    e = tr.state
    p1 = jnp.sum(coef.mass[:, None] * e.v, axis=0)
    x = geo.x0 + e.u
    l1 = jnp.sum(coef.mass * (x[:, 0] * e.v[:, 1] - x[:, 1] * e.v[:, 0]) + coef.inertia * e.omega)
    scale = jnp.sum(coef.mass[:, None] * jnp.abs(st.v))
    # beam forces are equal and opposite and balance moments exactly: round-off only
    assert float(jnp.abs(p1 - p0).max()) < 1e-13 * float(scale)
    assert abs(float(l1 - l0)) < 1e-12 * float(scale * jnp.abs(geo.x0).max())


def _energy_error(dt_fraction, t_end_steps_at_01=4000):
    s, units, geo, st, dtc = _free_system(amp=0.01)
    n_steps = int(round(t_end_steps_at_01 * 0.1 / dt_fraction))
    stride = max(1, n_steps // 200)
    params = Params(beam=BEAM, de_density=s.de_density, dt=dt_fraction * dtc)
    tr, _ = _run(geo, st, params, units, n_steps // stride, stride)
    h = tr.history
    e = h["kinetic_energy"] + h["strain_energy"]
    e0 = e[0]
    return np.abs(e - e0).max() / e0, e / e0 - 1.0


def test_energy_error_is_second_order_without_drift():
    fractions = np.array([0.025, 0.05, 0.1, 0.2])
    errs = np.array([_energy_error(c)[0] for c in fractions])
    slope = np.polyfit(np.log(fractions), np.log(errs), 1)[0]
    assert 1.8 < slope < 2.2, (slope, errs)
    # no drift: the error fluctuates about a constant; the late half is no worse than the early half
    _, rel = _energy_error(0.1, t_end_steps_at_01=16000)
    half = rel.size // 2
    assert np.abs(rel[half:]).max() < 1.5 * np.abs(rel[:half]).max()
    assert abs(rel[half:].mean() - rel[:half].mean()) < 0.2 * np.abs(rel).max()


def test_new_parameter_values_do_not_recompile():
    s, units, geo, st, dtc = _free_system()
    cfg = integrate.Config(units=units, stride=5, records=4, breaking=True)
    p1 = Params(beam=BEAM, de_density=s.de_density, dt=0.1 * dtc, v_max=1.0, ramp_time=1e-12)
    integrate.simulate(integrate.initial_state(st, geo, p1, cfg), geo, p1, cfg, 20)
    before = integrate.TRACE_COUNT["chunk"]
    p2 = Params(beam=BeamParams(young=1e12, poisson=0.25, radius_ratio=0.25, strength=1e9),
                de_density=2 * s.de_density, dt=0.12 * dtc, v_max=2.0, ramp_time=0.0)
    tr = integrate.simulate(integrate.initial_state(st, geo, p2, cfg), geo, p2, cfg, 20)
    assert integrate.TRACE_COUNT["chunk"] == before
    assert tr.compile_time_s == 0.0


def test_non_finite_run_raises_naming_the_step():
    s, units, geo, st, dtc = _free_system()
    params = Params(beam=BEAM, de_density=s.de_density, dt=3.0 * dtc)  # far beyond stability
    cfg = integrate.Config(units=units, stride=10, records=50, breaking=False)
    with pytest.raises(integrate.NonFiniteError, match=r"step \d+"):
        integrate.simulate(integrate.initial_state(st, geo, params, cfg), geo, params, cfg, 5000)


def test_reductions_agree():
    s, units, geo, st, dtc = _free_system()
    params = Params(beam=BEAM, de_density=s.de_density, dt=0.15 * dtc)
    out = {}
    for red in ("segment_sum", "table"):
        cfg = integrate.Config(units=units, stride=10, records=5, reduction=red)
        out[red] = integrate.simulate(integrate.initial_state(st, geo, params, cfg), geo, params,
                                      cfg, 50).state
    np.testing.assert_allclose(out["table"].u, out["segment_sum"].u, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out["table"].f, out["segment_sum"].f, rtol=1e-9, atol=1e-14)
