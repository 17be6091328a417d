"""The compiled CPU kernel in 3D (jaxdem.engine.native) against the 3D law's autodiff.

The oracle is `jaxdem.dims.three`: `end_loads` (−∇U by autodiff of the energy of
docs/model.md §3, "3D"), `generalised_loads` (what the failure criterion reads),
`drift_rotation` and `kick_spin`, summed onto the DEs with `segment_sum`. Per-bond loads
are compared on samples of disjoint bonds (every DE carries one bond end), so each DE's
load is one bond end's. The step is compared with a reference step written here from
those functions and with `jaxdem.engine.step.step` (last test). Geometry in internal
units (r̄ = 1).
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import dims
from jaxdem.dims import three
from jaxdem.engine import native
from jaxdem.engine.beam import Coef, equivalent_stress
from jaxdem.engine.boundary import Boundary
from jaxdem.engine.state import Geometry, State, bond_table
from jaxdem.sample import cubic_lattice

pytestmark = pytest.mark.native
RNG = np.random.default_rng(3)
DRIVE = 5e-4  # velocity of the pulled face (internal units)
_END_LOADS = jax.vmap(three.end_loads)  # −∇U of each bond by autodiff (the oracle)
E_B, NU_B, RB, RHO = 0.02865, 0.3, 0.3, 1.0  # internal units


def _geometry(x0, pairs, dtype=jnp.float64, strength_scale=None):
    x0 = np.asarray(x0, float)
    d0 = x0[pairs[:, 1]] - x0[pairs[:, 0]]
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    geo = Geometry(x0=f(x0), radius=f(np.ones(len(x0))), i=jnp.asarray(pairs[:, 0], jnp.int32),
                   j=jnp.asarray(pairs[:, 1], jnp.int32), d0=f(d0),
                   L0=f(np.linalg.norm(d0, axis=1)),
                   table=jnp.asarray(bond_table(pairs, len(x0))), mean_radius=f(1.0),
                   volume_ratio=f(1.0))
    extra = dict(frame=f(jax.vmap(three.reference_frame)(jnp.asarray(d0))))
    if strength_scale is not None:
        extra["strength_scale"] = f(strength_scale)
    return dataclasses.replace(geo, **extra)


def _coef(geo, dtype=jnp.float64, strength=1.0, dt=1.0):
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    A, I = np.pi * RB**2, 0.25 * np.pi * RB**4
    m = RHO * 4.0 / 3.0 * np.pi * np.asarray(geo.radius, float) ** 3
    J = 0.4 * m * np.asarray(geo.radius, float) ** 2
    L0 = np.asarray(geo.L0, float)
    G = E_B / (2.0 * (1.0 + NU_B))
    kw = dict(inv_m=c(1 / m), inv_J=c(1 / J), mass=c(m), inertia=c(J), EA=c(E_B * A), EI=c(E_B * I),
              A=c(A), I=c(I), rb=c(RB), strength=c(strength), dt=c(dt), k_axial=c(E_B * A / L0),
              k_bend=c(2 * E_B * I / L0), k_twist=c(G * 2 * I / L0))
    return Coef(**kw)


def _unit_quats(n, max_angle):
    axis = RNG.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    return np.asarray(three.quat_exp(jnp.asarray(axis * RNG.uniform(0, max_angle, (n, 1)))))


def _disjoint(m, du_scale, max_angle, dtype=jnp.float64):
    """m bonds (2k, 2k+1) with random chords (length 1.6 … 2.4), displacements and
    rotations up to max_angle."""
    d0 = RNG.normal(size=(m, 3))
    d0 *= RNG.uniform(1.6, 2.4, (m, 1)) / np.linalg.norm(d0, axis=1)[:, None]
    x0 = np.zeros((2 * m, 3))
    x0[0::2] = RNG.uniform(-50, 50, (m, 3))
    x0[1::2] = x0[0::2] + d0
    pairs = np.arange(2 * m).reshape(m, 2)
    geo = _geometry(x0, pairs, dtype)
    u = du_scale * RNG.normal(size=(2 * m, 3))
    q = _unit_quats(2 * m, max_angle)
    return geo, u, q


@functools.partial(jax.jit, static_argnames=("n",))
def _reference_forces(u, q, geo, coef, n, intact=None):
    """Autodiff loads of every (intact) bond, summed onto the DEs."""
    du = u[geo.j] - u[geo.i]
    L = _END_LOADS(geo.d0, du, q[geo.i], q[geo.j], coef.k_axial, coef.k_twist, coef.k_bend)
    if intact is not None:
        L = jnp.where(intact[:, None], L, 0.0)
    ids = jnp.concatenate([geo.i, geo.j])
    f = jax.ops.segment_sum(jnp.concatenate([L[:, 0:3], L[:, 6:9]]), ids, num_segments=n)
    tau = jax.ops.segment_sum(jnp.concatenate([L[:, 3:6], L[:, 9:12]]), ids, num_segments=n)
    return f, tau, L


@jax.jit
def _reference_sigma(u, q, geo, coef):
    du = u[geo.j] - u[geo.i]
    N, T, Mi, Mj = jax.vmap(three.generalised_loads)(geo.d0, du, q[geo.i], q[geo.j],
                                                      coef.k_axial, coef.k_twist, coef.k_bend)
    M = jnp.maximum(jnp.linalg.norm(Mi, axis=1), jnp.linalg.norm(Mj, axis=1))
    return equivalent_stress(N, M, coef.A, coef.I, coef.rb, T, 2.0 * coef.I)


def _per_bond_error(u, q, geo, coef):
    """max over bonds of |native − autodiff| / max |autodiff| of that bond (12 loads)."""
    intact = jnp.ones(geo.n_bonds, bool)
    f, tau, _ = native.particle_forces(jnp.asarray(u, geo.d0.dtype), jnp.asarray(q, geo.d0.dtype),
                                       intact, geo, coef, False)
    g64 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float64)
                                 if jnp.issubdtype(x.dtype, jnp.floating) else x, geo)
    c64 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), coef)
    _, _, L = _reference_forces(jnp.asarray(u, jnp.float64), jnp.asarray(q, jnp.float64), g64, c64,
                                n=geo.n_particles)
    mine = np.concatenate([np.asarray(f[0::2]), np.asarray(tau[0::2]), np.asarray(f[1::2]),
                           np.asarray(tau[1::2])], axis=1).astype(float)
    ref = np.asarray(L)
    return np.abs(mine - ref).max(axis=1) / np.abs(ref).max(axis=1), ref


def _conditioning(u, q, geo):
    """Per bond, how round-off in the loads (ours and autodiff's alike) is amplified:
    the log map's derivatives grow like 1/(π − φ)² as an end rotation φ nears π, and the
    corotated frame's like 1/|a_raw|² as the mean a-axis ā nears e (a_raw = ā − (ā·e)e)."""
    u, q = np.asarray(u), np.asarray(q)
    du = u[geo.j] - u[geo.i]
    kin = jax.vmap(three.kinematics)(geo.d0, jnp.asarray(du), jnp.asarray(q[geo.i]), jnp.asarray(q[geo.j]))
    phi = np.maximum(np.linalg.norm(np.asarray(kin[3]), axis=1), np.linalg.norm(np.asarray(kin[4]), axis=1))
    C0 = np.asarray(geo.frame)
    R = np.asarray(jax.vmap(three.quat_matrix)(jnp.asarray(q)))
    abar = 0.5 * (np.einsum("mab,mb->ma", R[geo.i], C0[:, :, 1]) + np.einsum("mab,mb->ma", R[geo.j], C0[:, :, 1]))
    e = np.asarray(kin[2])
    a_raw = np.linalg.norm(abar - np.sum(abar * e, axis=1)[:, None] * e, axis=1)
    return 1.0 / (np.pi - phi) ** 2 + 1.0 / a_raw**2


@pytest.mark.parametrize("du_scale,max_angle,tol", [(1e-3, 1e-3, 1e-12), (0.05, 0.3, 1e-12),
                                                    (0.3, 1.5, 1e-12), (0.5, 2.5, 1e-12),
                                                    (0.5, 3.0, 2e-11)])
def test_bond_loads_are_the_autodiff_gradient(du_scale, max_angle, tol):
    geo, u, q = _disjoint(400, du_scale, max_angle)
    coef = _coef(geo)
    err, ref = _per_bond_error(u, q, geo, coef)
    assert np.isfinite(ref).all()
    # near φ = π or ā = e the bound grows with the conditioning (a draw with an end
    # rotation 1e-4 from π measured 2.8e-9 against eps/(π − φ)² = 1.9e-8)
    bound = tol + 10 * np.finfo(float).eps * _conditioning(u, q, geo)
    worst = int(np.argmax(err / bound))
    assert (err < bound).all(), (err[worst], bound[worst], np.median(err))


def test_series_and_exact_log_maps_in_one_sample():
    """A group of bonds whose end rotations are all below ≈ 0.1 rad takes the series log
    map (asin(s)/s, β(φ), 1 − 1/|a_raw|, no root or division), any other group the exact
    one: runs of small bonds, groups mixing both, and rotations either side of the switch
    (sin² φ = 1e-2) against autodiff."""
    geo, u, q = _disjoint(600, 0.02, 0.15)
    du = u[np.asarray(geo.j)] - u[np.asarray(geo.i)]
    kin = jax.vmap(three.kinematics)(geo.d0, jnp.asarray(du), jnp.asarray(q[np.asarray(geo.i)]),
                                     jnp.asarray(q[np.asarray(geo.j)]))
    phi = np.maximum(np.linalg.norm(np.asarray(kin[3]), axis=1), np.linalg.norm(np.asarray(kin[4]), axis=1))
    small, large = np.flatnonzero(np.sin(phi) ** 2 < 1e-2), np.flatnonzero(np.sin(phi) ** 2 >= 1e-2)
    near = np.abs(np.sin(phi) ** 2 - 1e-2) < 2e-3
    assert len(small) > 120 and len(large) > 120 and near[small].sum() > 10 and near[large].sum() > 10
    # 32 small bonds (whole groups at any width up to 16), then groups of 3 small, 1 large
    mixed = np.stack([small[32:62], small[62:92], small[92:122], large[:30]], axis=1).ravel()
    order = np.concatenate([small[:32], mixed, np.setdiff1d(np.arange(geo.n_bonds),
                                                            np.concatenate([small[:32], mixed]))])
    idx = np.stack([2 * order, 2 * order + 1], axis=1).ravel()
    geo2 = _geometry(np.asarray(geo.x0)[idx], np.arange(2 * len(order)).reshape(-1, 2))
    err, ref = _per_bond_error(u[idx], q[idx], geo2, _coef(geo2))
    assert np.isfinite(ref).all()
    assert err.max() < 1e-12, (err.max(), np.median(err))


def test_rigid_rotations_past_pi_load_nothing():
    m = 64
    geo, _, _ = _disjoint(m, 0.0, 0.0)
    coef = _coef(geo)
    for angle in (0.7, np.pi, 4.0, 2 * np.pi + 0.4):
        axis = RNG.normal(size=(m, 3))
        axis /= np.linalg.norm(axis, axis=1)[:, None]
        qb = three.quat_exp(jnp.asarray(axis * angle))  # one rotation per bond
        R = three.quat_matrix(qb)
        shift = RNG.normal(size=(m, 3))
        u = np.zeros((2 * m, 3))
        u[0::2] = shift
        u[1::2] = shift + np.einsum("mab,mb->ma", R, geo.d0) - np.asarray(geo.d0)
        q = np.repeat(np.asarray(qb), 2, axis=0)
        f, tau, _ = native.particle_forces(jnp.asarray(u), jnp.asarray(q), jnp.ones(m, bool), geo,
                                           coef, True)
        scale = float(coef.k_axial.max())  # load scale of a unit extension
        assert np.abs(np.asarray(f)).max() < 1e-13 * scale and np.abs(np.asarray(tau)).max() < 1e-13 * scale
        assert float(native.strain_energy(jnp.asarray(u), jnp.asarray(q), jnp.ones(m, bool), geo,
                                          coef)) < 1e-26


@pytest.mark.parametrize("du_scale,max_angle", [(1e-4, 1e-4), (1e-2, 1e-2), (0.2, 1.0)])
def test_float32_keeps_the_signal_of_small_motions(du_scale, max_angle):
    """float32 loads against the float64 gradient: the delta form keeps ≈ 1e-6 relative
    per bond even for 1e-4 motions (a naive R(q) C0 − C0 would lose 1e-3 of it)."""
    geo64, u, q = _disjoint(400, du_scale, max_angle)
    q = q.astype(np.float32).astype(float)
    q /= np.linalg.norm(q, axis=1)[:, None]  # the same (rounded, unit) input for both
    u = u.astype(np.float32).astype(float)
    geo32 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32)
                                   if jnp.issubdtype(x.dtype, jnp.floating) else x, geo64)
    err64, _ = _per_bond_error(u, q, geo64, _coef(geo64))
    err32, _ = _per_bond_error(u, q, geo32, _coef(geo32, jnp.float32))
    # float32's own rounding of d0, C0 bounds it; measured ≤ 7e-7 (median 1e-7)
    assert err32.max() < 3e-6, (err32.max(), np.median(err32))
    assert err64.max() < 1e-9


def _lattice(n=5, jitter=0.05, seed=0):
    """A jittered simple cubic lattice n³ (spacing 2), bonded to its 6 neighbours."""
    s = cubic_lattice(n, n, n, radius=1.0)
    rng = np.random.default_rng(seed)
    return s.position + jitter * rng.normal(size=s.position.shape), s.pairs


def test_breaking_and_strength_scale_break_the_same_bonds():
    x0, pairs = _lattice()
    m = len(pairs)
    s_b = RNG.uniform(0.5, 1.5, m)
    s_b[::17] = 0.0  # pre-existing cracks
    geo = _geometry(x0, pairs, strength_scale=np.ones(m))  # one pytree shape: one compile
    geo_s = _geometry(x0, pairs, strength_scale=s_b)
    u = 0.02 * RNG.normal(size=(len(x0), 3))
    q = _unit_quats(len(x0), 0.05)
    coef = _coef(geo)
    sigma = np.asarray(_reference_sigma(jnp.asarray(u), jnp.asarray(q), geo, coef))
    strength = float(np.quantile(sigma, 0.6))
    coef = dataclasses.replace(coef, strength=jnp.asarray(strength))
    intact = jnp.ones(m, bool).at[3].set(False)
    for g, scale in ((geo, np.ones(m)), (geo_s, s_b)):
        f, tau, new = native.particle_forces(jnp.asarray(u), jnp.asarray(q), intact, g, coef, True)
        expect = np.asarray(intact) & (sigma <= strength * scale)
        np.testing.assert_array_equal(np.asarray(new), expect)
        assert 0.2 < 1 - expect.mean() < 0.8
        f_ref, t_ref, _ = _reference_forces(jnp.asarray(u), jnp.asarray(q), g, coef, n=len(x0),
                                            intact=jnp.asarray(expect))
        np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * float(jnp.abs(f_ref).max()))
        np.testing.assert_allclose(tau, t_ref, rtol=0, atol=1e-12 * float(jnp.abs(t_ref).max()))


def test_strength_scale_in_2d():
    from tests.engine.test_native import _lattice_run, _perturbed  # noqa: PLC0415
    from jaxdem.engine import forces
    from jaxdem.engine.beam import coefficients
    s, units, geo, p, _ = _lattice_run()
    st = _perturbed(geo)
    coef = coefficients(p, geo, units, jnp.float64)
    loads, _ = forces.bond_loads(st.u, st.rot, st.intact, geo, coef, False)
    sigma = np.asarray(jnp.maximum(loads.axial / coef.A + loads.bending * coef.rb / coef.I, 0.0))
    s_b = RNG.uniform(0.5, 1.5, geo.n_bonds)
    s_b[::11] = 0.0
    strength = float(np.quantile(sigma, 0.5))
    coef = dataclasses.replace(coef, strength=jnp.asarray(strength))
    geo_s = dataclasses.replace(geo, strength_scale=jnp.asarray(s_b))
    _, _, new = native.particle_forces(st.u, st.rot, st.intact, geo_s, coef, True)
    np.testing.assert_array_equal(np.asarray(new), sigma <= strength * s_b)


def test_energy_pass_is_the_law_energy():
    x0, pairs = _lattice()
    geo = _geometry(x0, pairs)
    coef = _coef(geo)
    u = jnp.asarray(0.05 * RNG.normal(size=(len(x0), 3)))
    q = jnp.asarray(_unit_quats(len(x0), 0.5))
    intact = jnp.asarray(RNG.uniform(size=len(pairs)) > 0.2)
    U = jax.vmap(three.energy)(geo.d0, u[geo.j] - u[geo.i], q[geo.i], q[geo.j], coef.k_axial,
                          coef.k_twist, coef.k_bend)
    ref = float(jnp.sum(jnp.where(intact, U, 0.0)))
    assert float(native.strain_energy(u, q, intact, geo, coef)) == pytest.approx(ref, rel=1e-12)


def _ramp(t, drive, units):
    del units
    return drive * t, drive * jnp.ones_like(t)


@dataclasses.dataclass(frozen=True)
class _Cfg:  # the Config fields the steps read (a subset of native.CONFIG_FIELDS)
    units: object = None
    breaking: bool = True
    reduction: str = "table"


def _reference_step(state, geo, coef, boundary, cfg):
    """jaxdem.engine.step.step for 3D, from jaxdem.dims.three (segment_sum reduction)."""
    dt = coef.dt
    v_half = state.v + 0.5 * dt * state.f * coef.inv_m[:, None]
    w_half = three.kick_spin(state.omega, state.tau, coef.inv_J, dt)
    t = (state.step + 1).astype(dt.dtype) * dt
    U, V = boundary.motion(t, cfg.units)
    u = boundary.impose(state.u + dt * v_half, U)
    rot = three.drift_rotation(state.rot, w_half, dt)
    intact = state.intact
    if cfg.breaking:
        intact = intact & (_reference_sigma(u, rot, geo, coef) <= coef.strength)
    f, tau, _ = _reference_forces(u, rot, geo, coef, n=geo.n_particles, intact=intact)
    v = boundary.impose(v_half + 0.5 * dt * f * coef.inv_m[:, None], V)
    omega = three.kick_spin(w_half, tau, coef.inv_J, dt)
    return State(u=u, rot=rot, v=v, omega=omega, f=f, tau=tau, intact=intact, step=state.step + 1)


def _pulled_lattice(n=5):
    x0, pairs = _lattice(n)
    geo = _geometry(x0, pairs)
    z = x0[:, 2]
    fixed = jnp.asarray((z < 1.0) | (z > z.max() - 1.0))
    moving = jnp.asarray(z > z.max() - 1.0)
    b = Boundary(fixed=fixed, moving=moving, drive=jnp.asarray(DRIVE), axis=2, program=_ramp)
    nd = len(x0)
    st = State(u=jnp.asarray(1e-3 * RNG.normal(size=(nd, 3))), rot=jnp.asarray(_unit_quats(nd, 0.01)),
               v=jnp.asarray(1e-3 * RNG.normal(size=(nd, 3))),
               omega=jnp.asarray(1e-3 * RNG.normal(size=(nd, 3))), f=jnp.zeros((nd, 3)),
               tau=jnp.zeros((nd, 3)), intact=jnp.ones(len(pairs), bool), step=jnp.zeros((), jnp.int32))
    return geo, b, st


def _run(step, st, geo, coef, b, cfg, n):
    return jax.jit(lambda s: jax.lax.fori_loop(0, n, lambda _, s: step(s, geo, coef, b, cfg), s))(st)


def test_step_matches_the_reference_step_through_fracture():
    geo, b, st = _pulled_lattice()
    coef = _coef(geo, dt=2.0, strength=1e9)
    cfg = _Cfg(breaking=True)
    st = dataclasses.replace(st, f=_reference_forces(st.u, st.rot, geo, coef, n=geo.n_particles)[0],
                             tau=_reference_forces(st.u, st.rot, geo, coef, n=geo.n_particles)[1])
    end = _run(native.step, st, geo, coef, b, cfg, 300)  # unbroken: σ_eq at the end
    sig = np.asarray(_reference_sigma(end.u, end.rot, geo, coef))
    coef = dataclasses.replace(coef, strength=jnp.asarray(float(np.quantile(sig, 0.9))))
    a = _run(_reference_step, st, geo, coef, b, cfg, 300)
    n = _run(native.step, st, geo, coef, b, cfg, 300)
    assert 0 < 1 - float(jnp.mean(a.intact)) < 0.5  # it breaks
    np.testing.assert_array_equal(np.asarray(n.intact), np.asarray(a.intact))
    for k in ("u", "rot", "v", "omega", "f", "tau"):
        x = np.asarray(getattr(a, k))
        np.testing.assert_allclose(getattr(n, k), x, rtol=0, atol=1e-10 * np.abs(x).max(), err_msg=k)
    zmax = np.asarray(b.moving)
    np.testing.assert_allclose(np.asarray(n.u)[zmax, 2], DRIVE * 300 * 2.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(n.rot), axis=1), 1.0, atol=1e-14)
    assert int(n.step) == 300


@pytest.mark.parametrize("axis", [0, 1])
def test_one_step_with_every_drift_branch(axis):
    """The drift takes DEs four at a time in lanes (AVX2) and falls back to one at a time
    where a rotation step |Δt ω½|² ≥ 1e-2 needs libm's sin and cos: spins in the series'
    tiny range, its Taylor range and past it, mixed within groups of four, and a pull along
    x or y (the prescribed component of the fixed DEs), one step against the reference."""
    geo, b, st = _pulled_lattice()
    x = np.asarray(geo.x0)[:, axis]
    b = dataclasses.replace(b, fixed=jnp.asarray((x < 1.0) | (x > x.max() - 1.0)),
                            moving=jnp.asarray(x > x.max() - 1.0), axis=axis)
    nd = geo.n_particles
    scale = np.array([1e-8, 1e-3, 0.3])[RNG.integers(0, 3, nd)]  # |Δt ω| ≈ 2e-8, 2e-3, 0.6
    scale[:8] = [1e-3, 1e-3, 1e-3, 1e-3, 1e-8, 1e-3, 0.3, 1e-3]
    st = dataclasses.replace(st, omega=jnp.asarray(scale[:, None] * RNG.normal(size=(nd, 3))),
                             f=jnp.asarray(1e-3 * RNG.normal(size=(nd, 3))),
                             tau=jnp.asarray(1e-3 * RNG.normal(size=(nd, 3))))
    coef = _coef(geo, dt=2.0, strength=1e9)
    a = _reference_step(st, geo, coef, b, _Cfg())
    n = jax.jit(lambda s: native.step(s, geo, coef, b, _Cfg()))(st)
    for k in ("u", "rot", "v", "omega", "f", "tau"):
        ref = np.asarray(getattr(a, k))
        np.testing.assert_allclose(getattr(n, k), ref, rtol=0, atol=1e-13 * np.abs(ref).max(), err_msg=k)
    moving = np.asarray(b.moving)
    np.testing.assert_allclose(np.asarray(n.u)[moving, axis], float(b.motion(2.0, None)[0]), rtol=1e-15)


def test_step_under_vmap_runs_each_member():
    geo, b, st = _pulled_lattice(4)
    coef = _coef(geo, dt=2.0, strength=1e9)
    cfg = _Cfg(breaking=True)
    sts = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), st)
    sts = dataclasses.replace(sts, v=sts.v.at[1].multiply(2.0))
    out = jax.vmap(lambda s: native.step(native.step(s, geo, coef, b, cfg), geo, coef, b, cfg))(sts)
    for k in (0, 1):
        one = jax.tree_util.tree_map(lambda x: x[k], sts)
        ref = native.step(native.step(one, geo, coef, b, cfg), geo, coef, b, cfg)
        for name in ("u", "rot", "v", "omega", "f", "tau"):
            np.testing.assert_array_equal(getattr(out, name)[k], getattr(ref, name), err_msg=name)


def test_refusals_in_3d():
    geo, b, st = _pulled_lattice(3)
    coef = _coef(geo)
    native.check(geo, coef, _Cfg(), b, jnp.float64)  # implemented: nothing refused
    with pytest.raises(native.NativeUnavailable, match="k_twist"):
        native.check(geo, dataclasses.replace(coef, k_twist=None))
    with pytest.raises(native.NativeUnavailable, match="axis of 0 … 2, not 3"):
        native.check(geo, coef, _Cfg(), dataclasses.replace(b, axis=3))


@pytest.mark.skipif(3 not in dims.DIMS, reason="the JAX engine has not registered 3D yet")
def test_step_matches_the_jax_step_in_3d():
    from jaxdem.engine.step import step as jax_step  # noqa: PLC0415
    geo, b, st = _pulled_lattice()
    coef = _coef(geo, dt=2.0, strength=1e9)
    cfg = _Cfg(breaking=True)
    a = _run(jax_step, st, geo, coef, b, cfg, 100)
    n = _run(native.step, st, geo, coef, b, cfg, 100)
    np.testing.assert_array_equal(np.asarray(n.intact), np.asarray(a.intact))
    for k in ("u", "rot", "v", "omega", "f", "tau"):
        x = np.asarray(getattr(a, k))
        np.testing.assert_allclose(getattr(n, k), x, rtol=0, atol=1e-10 * np.abs(x).max(), err_msg=k)
