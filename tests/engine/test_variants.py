"""Fast-path variants give the reference physics: polynomial atan2, struct-of-arrays law,
both reductions, particle order, float32."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.dims import two
from jaxdem.engine import boundary as boundaries, driver, forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import stability
from jaxdem.units import Units


def test_atan2_matches_arctan2_over_the_whole_circle():
    rng = np.random.default_rng(0)
    n = 200_000
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
    a = np.asarray(two.atan2(jnp.asarray(y), jnp.asarray(x)))
    ref = np.arctan2(y, x)
    assert np.abs(a - ref).max() <= 4.5e-16  # stated accuracy (≤ 1e-12 required)
    assert (np.abs(a - ref) / np.abs(ref)).max() <= 5e-16  # small angles keep relative accuracy
    for yy, xx in [(0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.0),
                   (1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (1e-300, 1.0)]:
        assert float(two.atan2(jnp.float64(yy), jnp.float64(xx))) == pytest.approx(
            np.arctan2(yy, xx), abs=4.5e-16)


def test_atan2_derivative_is_exact_at_zero_angle():
    g = jax.grad(two.atan2, argnums=(0, 1))
    for yy, xx in [(0.0, 2.0), (0.3, 1.0), (2.0, 0.1), (-1.0, -1.0), (0.5, -1.0)]:
        np.testing.assert_allclose(g(yy, xx), jax.grad(jnp.arctan2, argnums=(0, 1))(yy, xx),
                                   rtol=1e-14, atol=1e-16)


def _reference_forces(d0, du, L0, ti, tj, EA, EI):
    """The previous vmapped formulation (jnp.arctan2 of d0×d, d0·d) as an oracle, with
    the end rotations wrapped to [−π, π] as in the law."""
    d = d0 + du
    L = jnp.linalg.norm(d)
    ext = (2.0 * jnp.dot(d0, du) + jnp.dot(du, du)) / (L + L0)
    b = jnp.arctan2(d0[0] * d[1] - d0[1] * d[0], jnp.dot(d0, d))
    pi, pj = (jnp.mod(a + jnp.pi, 2 * jnp.pi) - jnp.pi for a in (ti - b, tj - b))
    N = EA / L0 * ext
    Mi, Mj = 2 * EI / L0 * (2 * pi + pj), 2 * EI / L0 * (pi + 2 * pj)
    e = d / L
    return -N * e + (Mi + Mj) / L * jnp.stack([-e[1], e[0]]), Mi, Mj, N


@pytest.mark.parametrize("scale", [1e-6, 1e-2, 0.5])
def test_struct_of_arrays_law_matches_the_reference(scale):
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    m = 500
    d0 = jax.random.normal(k[0], (m, 2)) + jnp.array([[2.0, 0.0]])
    du = scale * jax.random.normal(k[1], (m, 2))
    th = jax.random.uniform(k[2], (m, 2), minval=-3.0, maxval=3.0) * scale
    L0 = jnp.linalg.norm(d0, axis=1)
    EA, EI = 0.56, 0.0127
    ref = jax.vmap(_reference_forces, in_axes=(0, 0, 0, 0, 0, None, None))(
        d0, du, L0, th[:, 0], th[:, 1], EA, EI)
    new = two.bond_forces(d0, du, L0, th[:, 0], th[:, 1], EA, EI)
    for a, b in zip(new, ref):
        # d0 × du replaces d0 × d: the reference itself carries 1e-16/strain of cancellation
        np.testing.assert_allclose(a, b, rtol=1e-9 if scale < 1e-3 else 1e-12,
                                   atol=1e-12 * float(jnp.abs(b).max()))


def _system(nx=9, ny=8, seed=0):
    s = triangular_lattice(nx, ny)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    k = jax.random.split(jax.random.PRNGKey(seed), 2)
    st = dataclasses.replace(rest_state(geo), u=0.02 * jax.random.normal(k[0], (s.n_particles, 2)),
                             rot=0.05 * jax.random.normal(k[1], (s.n_particles,)))
    dt = 0.15 * stability.critical_dt(s, 2865e9, 0.3, s.de_density)
    params = Params(beam=BeamParams(), de_density=s.de_density, dt=dt)
    coef = coefficients(params, geo, units, jnp.float64)
    return s, units, geo, st, params, coef


def _scatter_end_loads(loads, geo):
    """The masked bond loads summed onto the DEs by a plain host scatter (the oracle)."""
    i, j = np.asarray(geo.i), np.asarray(geo.j)
    out = np.zeros((geo.n_particles, 3))
    fj = np.stack([np.asarray(c) for c in loads.force_j], axis=1)
    np.add.at(out[:, :2], i, -fj)
    np.add.at(out[:, :2], j, fj)
    np.add.at(out[:, 2], i, np.asarray(loads.moment_i[0]))
    np.add.at(out[:, 2], j, np.asarray(loads.moment_j[0]))
    return out


def test_reductions_agree_and_match_the_end_loads():
    s, units, geo, st, params, coef = _system()
    out = {r: forces.particle_forces(st.u, st.rot, st.intact, geo, coef, True, r)
           for r in forces.REDUCTIONS}
    loads, intact = forces.bond_loads(st.u, st.rot, st.intact, geo, coef, True)
    assert 0 < int(jnp.sum(~intact))  # some bonds break: the mask is exercised
    for f, tau, i in out.values():
        np.testing.assert_array_equal(i, intact)
    f_red, tau_red = forces.reduce_loads(loads, geo, "segment_sum")
    np.testing.assert_array_equal(f_red, out["segment_sum"][0])
    via_loads = _scatter_end_loads(loads, geo)
    scale = float(np.abs(via_loads).max())
    for f, tau, _ in out.values():
        np.testing.assert_allclose(f, via_loads[:, :2], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(tau, via_loads[:, 2], rtol=0, atol=1e-13 * scale)


def test_results_do_not_depend_on_particle_or_bond_order(backend):
    s, units, geo, st, params, coef = _system()
    rng = np.random.default_rng(3)
    perm = rng.permutation(s.n_particles)  # new index k holds old particle perm[k]
    inv = np.argsort(perm)
    pairs = np.sort(inv[s.pairs], axis=1)[rng.permutation(s.n_bonds)]
    s2 = Sample(position=s.position[perm], radius=s.radius[perm], pairs=pairs,
                length=s.length, thickness=s.thickness, de_density=s.de_density)
    geo2 = make_geometry(s2, units)
    coef2 = coefficients(params, geo2, units, jnp.float64)
    cfg = driver.Config(units=units, stride=20, records=5, breaking=True, backend=backend)
    st2 = dataclasses.replace(rest_state(geo2), u=st.u[perm], rot=st.rot[perm])
    free = boundaries.free(s.n_particles)
    a = driver.simulate(driver.initial_state(st, geo, params, cfg), geo, params, free, cfg, 100)
    b = driver.simulate(driver.initial_state(st2, geo2, params, cfg), geo2, params, free, cfg, 100)
    np.testing.assert_allclose(b.state.u, a.state.u[perm], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(b.history["strain_energy"], a.history["strain_energy"], rtol=1e-9)
    assert coef2.k_axial.shape == (s.n_bonds,)


def test_float32_forces_match_float64():
    s, units, geo, st, params, coef = _system()
    g32 = make_geometry(s, units, jnp.float32)
    c32 = coefficients(params, g32, units, jnp.float32)
    small = 1e-5  # bond strains ~1e-5: the displacement form keeps them in float32
    f64, t64, _ = forces.particle_forces(small * st.u, small * st.rot, st.intact, geo, coef, False)
    f32, t32, _ = forces.particle_forces((small * st.u).astype(jnp.float32),
                                         (small * st.rot).astype(jnp.float32), st.intact,
                                         g32, c32, False)
    assert f32.dtype == jnp.float32
    np.testing.assert_allclose(f32, f64, rtol=0, atol=2e-4 * float(jnp.abs(f64).max()))
    np.testing.assert_allclose(t32, t64, rtol=0, atol=2e-4 * float(jnp.abs(t64).max()))


def test_law_behind_the_cond_gives_the_same_loads_and_none_when_all_bonds_broke():
    s, units, geo, st, params, coef = _system()
    loads, _ = forces.bond_loads(st.u, st.rot, st.intact, geo, coef, False)
    cols = (*loads.force_j, -loads.moment_i[0], -loads.moment_j[0], loads.axial)
    ref = two.bond_law(geo.d0[:, 0], geo.d0[:, 1], geo.L0, *two.chord_change(st.u, geo.i, geo.j),
                       st.rot[geo.i], st.rot[geo.j], coef.k_axial, coef.k_bend)
    for a, b in zip(cols, ref):
        # every bond intact: the law itself (compiled vs op by op: FMA contraction only)
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15 * float(jnp.abs(b).max()))
    np.testing.assert_allclose(loads.bending, jnp.maximum(jnp.abs(ref[2]), jnp.abs(ref[3])),
                               rtol=1e-13, atol=1e-15 * float(jnp.abs(ref[2]).max()))
    broken = jnp.zeros_like(st.intact)
    for red in forces.REDUCTIONS:
        f, tau, intact = forces.particle_forces(st.u, st.rot, broken, geo, coef, True, red)
        assert not bool(intact.any())
        assert float(jnp.abs(f).max()) == 0.0 and float(jnp.abs(tau).max()) == 0.0
