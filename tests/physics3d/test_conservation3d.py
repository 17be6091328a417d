"""Conservation laws of the 3D velocity-Verlet run with free boundaries, on a small
face-centred cubic block (2 × 2 × 2 cells, 63 DEs, 372 beams) given random small
displacements, rotations, velocities and spins (internal units), breaking off.

- Linear momentum P = Σ m v and angular momentum L = Σ m x × v + J ω (x = x0 + u, ω in
  the world frame, about the origin) are exact invariants of the discrete scheme: the kick
  changes L by ½Δt Σ (x × F + τ), zero because every beam's loads balance (its energy is
  invariant under rigid rotations); the drift changes Σ m x × v½ by Δt Σ m v½ × v½ = 0 and
  leaves J ω alone. Measured over 300 steps, tolerance round-off: |ΔP| ≤ 1e-13 Σ m|v|,
  |ΔL| ≤ 1e-12 Σ m|v| max|x0|.
- Total energy E = ½ Σ m v² + ½ Σ J ω² + Σ U: velocity Verlet's error oscillates with an
  amplitude ∝ Δt² and does not drift. The slope of log max_t |E(t) − E(0)|/E(0) against
  log Δt over Δt = (0.05, 0.1, 0.2) Δt_c, the same physical time, is 2 ± 0.2; over a
  run four times as long the late half is no worse than 1.5× the early half and its mean
  moves by less than 0.2× the error's amplitude.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.dims import three
from jaxdem.engine import boundary as boundaries, driver, native
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import fcc_lattice
from jaxdem.statics import stability
from jaxdem.units import Units

NATIVE = native.available()
BEAM = BeamParams()
SAMPLE = fcc_lattice(2, 2, 2)
UNITS = Units.for_sample(SAMPLE.mean_radius, SAMPLE.de_density)
GEO = make_geometry(SAMPLE, UNITS)
DTC = stability.critical_dt(SAMPLE, BEAM.young, BEAM.radius_ratio, SAMPLE.de_density)
STRIDE, RECORDS = 4, 50  # one compiled chunk of 200 steps for every run here
CFGS = {b: driver.Config(units=UNITS, stride=STRIDE, records=RECORDS, breaking=False, backend=b)
        for b in ("jax", "native")} if NATIVE else {
    "jax": driver.Config(units=UNITS, stride=STRIDE, records=RECORDS, breaking=False, backend="jax")}
FREE = boundaries.free(GEO.n_particles)


def _initial(seed=0, amp=0.01):
    n = GEO.n_particles
    k = jax.random.split(jax.random.PRNGKey(seed), 4)
    st = rest_state(GEO)
    return dataclasses.replace(
        st, u=amp * jax.random.normal(k[0], (n, 3)),
        rot=three.quat_exp(amp * jax.random.normal(k[1], (n, 3))),
        v=0.01 * jax.random.normal(k[2], (n, 3)), omega=0.01 * jax.random.normal(k[3], (n, 3)))


def _run(fraction, n_chunks, backend, seed=0):
    params = Params(beam=BEAM, de_density=SAMPLE.de_density, dt=fraction * DTC)
    cfg = CFGS[backend]
    st = driver.initial_state(_initial(seed), GEO, params, cfg)
    run = jax.tree_util.tree_map(jnp.copy, st)  # the chunk donates its input state
    tr = driver.simulate(run, GEO, params, FREE, cfg, max_steps=n_chunks * STRIDE * RECORDS)
    assert tr.n_steps == n_chunks * STRIDE * RECORDS
    return st, tr, params


def _momenta(st, coef):
    x = GEO.x0 + st.u
    p = jnp.sum(coef.mass[:, None] * st.v, axis=0)
    ell = jnp.sum(coef.mass[:, None] * jnp.cross(x, st.v) + coef.inertia[:, None] * st.omega, axis=0)
    return p, ell


def test_linear_and_angular_momentum_are_conserved(backend):
    st0, tr, params = _run(0.15, 2, backend)  # 400 steps
    assert tr.n_steps >= 300
    coef = coefficients(params, GEO, UNITS, jnp.float64)
    p0, l0 = _momenta(st0, coef)
    p1, l1 = _momenta(tr.state, coef)
    scale = float(jnp.sum(coef.mass[:, None] * jnp.abs(st0.v)))
    assert float(jnp.abs(p0).max()) > 1e-3 * scale and float(jnp.abs(l0).max()) > 1e-3 * scale
    assert float(jnp.abs(p1 - p0).max()) < 1e-13 * scale
    assert float(jnp.abs(l1 - l0).max()) < 1e-12 * scale * float(jnp.abs(GEO.x0).max())


def _energy_error(fraction, n_chunks, backend):
    st0, tr, params = _run(fraction, n_chunks, backend)
    coef = coefficients(params, GEO, UNITS, jnp.float64)
    m0 = driver.measure(st0, GEO, coef, FREE, CFGS[backend], jnp.asarray(float(GEO.n_bonds)))
    e0 = float(m0["kinetic_energy"] + m0["strain_energy"])
    h = tr.history
    rel = (h["kinetic_energy"] + h["strain_energy"]) / e0 - 1.0
    assert float(m0["strain_energy"]) > 0.1 * e0  # both kinds of energy take part
    return np.abs(rel).max(), rel


def test_energy_error_is_second_order_in_dt_without_drift(backend):
    fractions = np.array([0.2, 0.1, 0.05])  # same physical time: 200, 400, 800 steps
    errs = np.array([_energy_error(c, n, backend)[0] for c, n in zip(fractions, (1, 2, 4))])
    slope = np.polyfit(np.log(fractions), np.log(errs), 1)[0]
    assert 1.8 < slope < 2.2, (slope, errs)
    _, rel = _energy_error(0.1, 8, backend)  # 1600 steps
    half = rel.size // 2
    assert np.abs(rel[half:]).max() < 1.5 * np.abs(rel[:half]).max()
    assert abs(rel[half:].mean() - rel[:half].mean()) < 0.2 * np.abs(rel).max()
