"""The native kernel and the JAX path agree over the whole circle of rotations.

The chord rotation β = atan2(d0 × d, d0 · d) is an octant-reduced polynomial in both
backends and the end rotations φ = θ − β are wrapped to [−π, π]: a sample turned rigidly
through every octant of the circle (and just past ±π, where β jumps by 2π and θ does
not), with relative DE rotations spanning (−π, π], must give the same forces, moments
and broken bonds on both. A whole short tensile run with breaking, whose DEs start a
whole turn apart, must be the same run.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.engine import driver, forces, native
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.sample import triangular_lattice
from jaxdem.statics import stability
from jaxdem.tensile.loading import make_boundary
from jaxdem.units import Units

pytestmark = pytest.mark.native

PI = math.pi
EPS = (1e-12, 1e-9, 1e-6, 1e-3, 0.1)
# rigid rotations: dense in (−π, π], every octant boundary (and its neighbours), ±π and
# just past ±π (β wraps to the other side, the DEs' θ does not), and whole turns
_OCTANTS = np.array([k * PI / 8 for k in range(-7, 9)])
ALPHA = np.unique(np.concatenate([
    np.linspace(-PI, PI, 721)[1:],
    _OCTANTS, _OCTANTS + 1e-9, _OCTANTS - 1e-9,
    [PI + e for e in EPS], [-PI - e for e in EPS], [PI - e for e in EPS], [-PI + e for e in EPS],
    [2 * PI + 0.3, -2 * PI - 0.3, 3 * PI - 1e-3, -3 * PI + 1e-3]]))


def _sample():
    s = triangular_lattice(5, 4)  # 20 DEs, bonds at 0°, 60°, 120°
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    dt, _ = stability.time_step(s, 2865e9, 0.3, s.de_density)
    p = Params(beam=BeamParams(), de_density=s.de_density, dt=dt)
    return s, units, geo, coefficients(p, geo, units, jnp.float64), p


def _configurations(geo, seed=0):
    """(u, rot) (K, N, 2), (K, N): the sample turned rigidly by α about its centre,
    stretched and perturbed (1e-12 to 1e-3), every DE turned further by a relative rotation ψ
    (one per configuration, dense in (−π, π], plus a per-DE spread)."""
    rng = np.random.default_rng(seed)
    x0 = np.asarray(geo.x0)
    c = x0.mean(axis=0)
    k, n = ALPHA.size, x0.shape[0]
    ca, sa = np.cos(ALPHA)[:, None], np.sin(ALPHA)[:, None]
    amp = rng.choice([1e-12, 1e-6, 1e-3], size=(k, 1, 1))  # so that some β lie within 1e-6 of ±π
    r = (x0 - c)[None] * (1.0 + amp * rng.standard_normal((k, 1, 1)))
    r = r + amp * rng.standard_normal((k, n, 2))
    x = np.stack([ca * r[..., 0] - sa * r[..., 1], sa * r[..., 0] + ca * r[..., 1]], axis=-1)
    u = x + c - x0[None]
    psi = rng.permutation(np.linspace(-PI, PI, k + 1)[1:])[:, None]  # relative rotation
    spread = rng.choice([1e-3, 0.1, 1.0], size=(k, 1)) * rng.standard_normal((k, n))
    rot = ALPHA[:, None] + psi + spread
    return jnp.asarray(u), jnp.asarray(rot)


def _atan2_arguments(geo, u):
    """(d0 × d, d0 · d) of every bond of every configuration."""
    d0 = np.asarray(geo.d0)
    i, j = np.asarray(geo.i), np.asarray(geo.j)
    u = np.asarray(u)
    d = d0[None] + u[:, j] - u[:, i]
    return d0[:, 0] * d[..., 1] - d0[:, 1] * d[..., 0], d0[:, 0] * d[..., 0] + d0[:, 1] * d[..., 1]


def _both(u, rot, geo, coef, breaking):
    intact = jnp.ones((u.shape[0], geo.n_bonds), bool)
    out = []
    for fn in (forces.particle_forces, native.particle_forces):
        run = jax.jit(jax.vmap(lambda a, b, c: fn(a, b, c, geo, coef, breaking, "table")))
        out.append(jax.tree_util.tree_map(np.asarray, run(u, rot, intact)))
    return out


def test_the_configurations_cover_every_octant_and_the_wrap():
    s, units, geo, coef, _ = _sample()
    u, rot = _configurations(geo)
    y, x = _atan2_arguments(geo, u)
    octant = (y < 0) * 4 + (x < 0) * 2 + (np.abs(y) > np.abs(x))
    assert set(np.unique(octant)) == set(range(8))
    beta = np.arctan2(y, x)
    # both reductions of the polynomial (|t| ≤ tan π/8 and beyond) in every octant
    t = np.minimum(np.abs(y), np.abs(x)) / np.maximum(np.abs(y), np.abs(x))
    for o in range(8):
        assert np.any((octant == o) & (t < math.tan(PI / 8))) and np.any((octant == o) & (t > 0.5))
    assert np.any(beta > PI - 1e-6) and np.any(beta < -PI + 1e-6)  # β on both sides of ±π
    phi = np.asarray(rot)[:, np.asarray(geo.i)] - beta
    assert np.any(np.abs(phi) > PI) and np.any(np.abs(phi) > 3 * PI)  # the wrap is needed
    wrapped = phi - 2 * PI * np.round(phi / (2 * PI))
    assert np.any(wrapped > PI - 1e-2) and np.any(wrapped < -PI + 1e-2)  # φ near ±π


@pytest.mark.parametrize("breaking", [False, True])
def test_forces_and_moments_agree_over_the_circle(breaking):
    s, units, geo, coef, _ = _sample()
    u, rot = _configurations(geo)
    if breaking:  # σ_B^f at the median σ_eq: about half the bonds break
        loads, _ = jax.vmap(lambda a, b: forces.bond_loads(a, b, jnp.ones(geo.n_bonds, bool),
                                                           geo, coef, False))(u, rot)
        sigma = loads.axial / coef.A + loads.bending * coef.rb / coef.I
        coef = dataclasses.replace(coef, strength=jnp.asarray(np.median(np.asarray(sigma))))
    (f_ref, t_ref, i_ref), (f, t, i) = _both(u, rot, geo, coef, breaking)
    np.testing.assert_array_equal(i, i_ref)
    if breaking:
        assert 0.3 < 1 - i_ref.mean() < 0.7
    else:
        assert i_ref.all()
    f_scale = np.abs(f_ref).max(axis=(1, 2))  # per configuration
    t_scale = np.abs(t_ref).max(axis=1)
    ok = f_scale > 0  # (with breaking a configuration may have lost all its bonds)
    assert ok.all() or breaking
    f_err = np.abs(f - f_ref).max(axis=(1, 2))[ok] / f_scale[ok]
    t_err = np.abs(t - t_ref).max(axis=1)[ok] / t_scale[ok]
    assert f_err.max() < 1e-12, (f_err.max(), ALPHA[ok][f_err.argmax()])
    assert t_err.max() < 1e-12, (t_err.max(), ALPHA[ok][t_err.argmax()])
    assert np.all(f[~ok] == 0) and np.all(t[~ok] == 0)
    # rigid rotation alone carries no load, on either side of ±π
    for a in (PI - 1e-9, PI + 1e-9, -PI - 1e-9, 0.7, 2 * PI + 0.3):
        x0 = np.asarray(geo.x0)
        c = x0.mean(axis=0)
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        ur = jnp.asarray((x0 - c) @ R.T + c - x0)[None]
        rr = jnp.full((1, geo.n_particles), a)
        (fr, tr, _), (fn_, tn, _) = _both(ur, rr, geo, coef, breaking)
        scale = float(coef.EA.max() if coef.EA.ndim else coef.EA)  # a unit strain's force
        for arr in (fr, tr, fn_, tn):
            assert np.abs(arr).max() < 1e-12 * scale


def test_a_tensile_run_with_dofs_a_whole_turn_apart_is_the_same_on_both_backends():
    s = triangular_lattice(17, 13)
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    dt, _ = stability.time_step(s, 2865e9, 0.3, s.de_density)
    p = Params(beam=BeamParams(strength=1.5e9), de_density=s.de_density, dt=dt)
    b = make_boundary(s, units, v_max=5e7 * s.extent()[0], ramp_time=2e-11)
    rng = np.random.default_rng(1)
    turns = rng.choice([-1.0, 0.0, 1.0], size=s.n_particles)  # θ = 2πk + small: same physics
    rot = 2 * PI * turns + 1e-4 * rng.standard_normal(s.n_particles)
    st0 = dataclasses.replace(rest_state(geo), rot=jnp.asarray(rot),
                              omega=jnp.asarray(1e-3 * rng.standard_normal(s.n_particles)))
    out = {}
    for backend in ("jax", "native"):
        cfg = driver.Config(units=units, stride=20, records=10, breaking=True, backend=backend)
        st = driver.initial_state(jax.tree_util.tree_map(jnp.array, st0), geo, p, cfg)
        out[backend] = driver.simulate(st, geo, p, b, cfg, 600)
    a, n = out["jax"], out["native"]
    assert a.history["broken_ratio"][-1] > 0.01  # it breaks
    assert a.history["broken_ratio"][0] < 0.5 * a.history["broken_ratio"][-1]  # not at once
    np.testing.assert_array_equal(np.asarray(n.state.intact), np.asarray(a.state.intact))
    for k in ("u", "rot", "v", "omega", "f", "tau"):
        x = np.asarray(getattr(a.state, k))
        np.testing.assert_allclose(getattr(n.state, k), x, rtol=0, atol=1e-10 * np.abs(x).max(),
                                   err_msg=k)
    for k, v in a.history.items():
        np.testing.assert_allclose(n.history[k], v, rtol=1e-10, atol=1e-12 * float(np.abs(v).max()),
                                   err_msg=k)
