"""The compiled CPU step (`backend="native"`, jaxdem.engine.native) gives the JAX path's numbers.

The kernel repeats the JAX arithmetic (same polynomial atan2, same masks) except for
floating-point contraction and one shared reciprocal (1/L and 1/(L+L0)), so results agree
to round-off: forces to 1e-13 of their scale, trajectories with breaking to 1e-10, the
same broken bonds. Gradients go through the JAX law (custom_jvp) and must equal the
JAX step's. Results must not depend on the number of kernel threads. The backend refuses,
by name, whatever it does not implement.
"""

import dataclasses
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import io
from jaxdem.defaults import sample_path
from jaxdem.engine import backends, driver, forces, native
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.engine.step import step as jax_step
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import faces
from jaxdem.statics import stability
from jaxdem.tensile.loading import make_boundary
from jaxdem.tensile.run import tensile_test
from jaxdem.units import Units


def _lattice_run(strength=1.5e9, nx=21, ny=17, precision="float64"):
    s = triangular_lattice(nx, ny)
    units = Units.for_sample(s.mean_radius, s.de_density)
    dtype = driver.DTYPES[precision]
    geo = make_geometry(s, units, dtype)
    dt, _ = stability.time_step(s, 2865e9, 0.3, s.de_density)
    p = Params(beam=BeamParams(strength=strength), de_density=s.de_density, dt=dt)
    b = make_boundary(s, units, v_max=5e7 * s.extent()[0], ramp_time=2e-11)
    return s, units, geo, p, b


def _perturbed(geo, scale=2e-3, seed=0):
    k = jax.random.split(jax.random.PRNGKey(seed), 2)
    st = rest_state(geo, geo.d0.dtype)
    return dataclasses.replace(
        st, u=(scale * jax.random.normal(k[0], st.u.shape)).astype(st.u.dtype),
        rot=(scale * jax.random.normal(k[1], st.rot.shape)).astype(st.u.dtype))


@pytest.mark.native
@pytest.mark.parametrize("precision,tol", [("float64", 1e-13), ("float32", 2e-6)])
def test_force_pass_matches_the_jax_law_and_breaks_the_same_bonds(precision, tol):
    s, units, geo, p, _ = _lattice_run(precision=precision)
    dtype = driver.DTYPES[precision]
    st = _perturbed(geo)
    coef = coefficients(p, geo, units, dtype)
    # strength at the 70 % quantile of σ_eq: about 30 % of the bonds break
    loads, _ = forces.bond_loads(st.u, st.rot, st.intact, geo, coef, False)
    sigma = loads.axial / coef.A + loads.bending * coef.rb / coef.I
    coef = dataclasses.replace(coef, strength=jnp.asarray(np.quantile(np.asarray(sigma), 0.7), dtype))
    f_ref, t_ref, i_ref = forces.particle_forces(st.u, st.rot, st.intact, geo, coef, True, "table")
    f, t, i = native.particle_forces(st.u, st.rot, st.intact, geo, coef, True, "table")
    assert 0.05 < 1 - float(np.mean(i_ref)) < 0.6  # the mask is exercised
    np.testing.assert_array_equal(np.asarray(i), np.asarray(i_ref))
    scale = float(jnp.abs(f_ref).max())
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=tol * scale)
    np.testing.assert_allclose(t, t_ref, rtol=0, atol=tol * float(jnp.abs(t_ref).max()))
    assert f.dtype == dtype and i.dtype == jnp.bool_


@pytest.mark.native
def test_step_matches_the_jax_step_through_fracture():
    s, units, geo, p, b = _lattice_run()
    out = {}
    for backend in ("jax", "native"):
        cfg = driver.Config(units=units, stride=20, records=10, breaking=True, backend=backend)
        st = driver.initial_state(rest_state(geo), geo, p, cfg)
        out[backend] = driver.simulate(st, geo, p, b, cfg, 600)
    a, b = out["jax"], out["native"]
    assert a.history["broken_ratio"][-1] > 0.01  # it breaks
    np.testing.assert_array_equal(np.asarray(b.state.intact), np.asarray(a.state.intact))
    for k in ("u", "rot", "v", "omega", "f", "tau"):
        x = np.asarray(getattr(a.state, k))
        np.testing.assert_allclose(getattr(b.state, k), x, rtol=0, atol=1e-10 * np.abs(x).max(),
                                   err_msg=k)
    for k, v in a.history.items():
        np.testing.assert_allclose(b.history[k], v, rtol=1e-10, atol=1e-12 * float(np.abs(v).max()),
                                   err_msg=k)


@pytest.mark.native
def test_tensile_test_on_the_porous_sample_is_the_same_run():
    s = io.read_sample(sample_path("porous"))
    a = tensile_test(s, strain_rate=1e8, protocol="quasistatic", backend="jax")
    b = tensile_test(s, strain_rate=1e8, protocol="quasistatic", backend="native")
    assert b.config["backend"] == "native" and a.config["backend"] == "jax"
    assert b.scalars["n_steps"] == a.scalars["n_steps"]
    assert b.scalars["uts"] == pytest.approx(a.scalars["uts"], rel=1e-10)
    assert b.scalars["broken_ratio"] == a.scalars["broken_ratio"] > 0.1
    np.testing.assert_allclose(b.history["stress"], a.history["stress"], rtol=0,
                               atol=1e-10 * np.abs(a.history["stress"]).max())


@pytest.mark.native
def test_auto_picks_the_kernel_here():
    s, units, *_ = _lattice_run()
    assert driver.Config(units=units, backend="auto").backend == "native"
    assert backends.resolve("auto") == "native" and backends.resolve("jax") == "jax"
    assert forces.check_reduction("segment_sum") == "segment_sum"
    assert backends.step_fn("native") is native.step and backends.step_fn("jax") is jax_step
    assert backends.forces_fn("native") is native.particle_forces
    assert backends.energy_fn("jax") is forces.strain_energy


def _loss_fn(backend, n_steps=60):
    s, units, geo, p, b = _lattice_run(strength=1e12)  # no breaking: a smooth function
    cfg = driver.Config(units=units, stride=n_steps, records=1, breaking=False,
                        energies=False, backend=backend)
    st0 = driver.initial_state(rest_state(geo), geo, p, cfg)
    high = jnp.asarray(faces(s, 0)[1])
    step = backends.step_fn(cfg.backend)

    def loss(young):
        params = dataclasses.replace(p, beam=BeamParams(young=young, strength=1e12))
        coef = coefficients(params, geo, units, jnp.float64)
        s, _ = jax.lax.scan(lambda s, _: (step(s, geo, coef, b, cfg), None), st0, None,
                            length=n_steps)
        return jnp.sum(jnp.where(high, s.f[:, 0], 0.0))
    return loss


@pytest.mark.native
def test_gradients_go_through_the_jax_law():
    y = 2865e9
    ref = jax.grad(_loss_fn("jax"))(y)
    assert abs(float(ref)) > 0
    g = jax.grad(_loss_fn("native"))(y)  # reverse mode through custom_jvp
    _, t = jax.jvp(_loss_fn("native"), (y,), (1.0,))  # forward mode
    assert float(g) == pytest.approx(float(ref), rel=1e-9)
    assert float(t) == pytest.approx(float(ref), rel=1e-9)
    h = 1e-4 * y  # and both match a central difference of the native forward run
    fd = (_loss_fn("native")(y + h) - _loss_fn("native")(y - h)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-5)


@pytest.mark.native
def test_vmap_runs_members_one_after_another_with_their_own_numbers():
    s, units, geo, p, b = _lattice_run()
    cfg = driver.Config(units=units, stride=10, records=3, breaking=True, backend="native")
    coefs = [coefficients(dataclasses.replace(p, beam=BeamParams(young=y, strength=1.5e9)),
                          geo, units, jnp.float64) for y in (2865e9, 3000e9)]
    st = driver.initial_state(_perturbed(geo, 1e-3), geo, p, cfg)
    one = [native.step(st, geo, c, b, cfg) for c in coefs]
    batched = jax.vmap(lambda c: native.step(st, geo, c, b, cfg))(
        jax.tree_util.tree_map(lambda *x: jnp.stack(x), *coefs))
    for k, r in enumerate(one):
        np.testing.assert_array_equal(np.asarray(batched.u[k]), np.asarray(r.u))
        np.testing.assert_array_equal(np.asarray(batched.f[k]), np.asarray(r.f))


THREADS = textwrap.dedent("""
    import sys, numpy as np
    from jaxdem import io
    from jaxdem.defaults import sample_path
    from jaxdem.tensile import tensile_test
    s = io.read_sample(sample_path("porous"))
    r = tensile_test(s, strain_rate=1e8, protocol="quasistatic", backend="native",
                     max_strain=1e-3)
    np.save(sys.argv[1], np.concatenate([r.history["stress"], np.asarray(r.state.u).ravel()]))
""")


@pytest.mark.native
def test_results_do_not_depend_on_the_number_of_threads(tmp_path):
    out = {}
    for n in (1, 3):
        env = dict(os.environ, JAXDEM_NATIVE_THREADS=str(n))
        f = tmp_path / f"t{n}.npy"
        r = subprocess.run([sys.executable, "-c", THREADS, str(f)], env=env,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        out[n] = np.load(f)
    np.testing.assert_array_equal(out[1], out[3])  # chunks change the schedule, not the sums


UNAVAILABLE = textwrap.dedent("""
    import jaxdem
    from jaxdem.engine import backends, driver, native
    from jaxdem.units import Units
    assert not native.available()
    msg = native.build_error()
    assert "/nonexistent/g++" in msg, msg
    assert backends.resolve("auto") == "jax"
    units = Units(length=1.0, mass=1.0, time=1.0)
    assert driver.Config(units=units).backend == "jax"  # the default, "auto", falls back
    import jax.numpy as jnp
    for call in (lambda: native.particle_forces(jnp.zeros((1, 2)), None, None, None, None, True),
                 lambda: backends.resolve("native"),
                 lambda: driver.Config(units=units, backend="native")):
        try:
            call()
        except native.NativeUnavailable as e:
            assert "not available" in str(e) and "/nonexistent/g++" in str(e), e
        else:
            raise AssertionError("no error")
    print("OK")
""")


def test_without_a_compiler_auto_falls_back_and_native_says_why(tmp_path):
    env = dict(os.environ, CXX="/nonexistent/g++", JAXDEM_CACHE=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", UNAVAILABLE], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr[-2000:]
    assert not list(tmp_path.glob("*.so"))  # nothing half-built left behind


@pytest.mark.native
def test_energy_pass_matches_the_jax_strain_energy():
    s, units, geo, p, _ = _lattice_run()
    st = _perturbed(geo)
    coef = coefficients(p, geo, units, jnp.float64)
    intact = jnp.arange(geo.n_bonds) % 3 != 0  # a third broken: the mask is applied
    ref = forces.strain_energy(st.u, st.rot, intact, geo, coef)
    e = native.strain_energy(st.u, st.rot, intact, geo, coef)
    assert float(ref) > 0
    assert float(e) == pytest.approx(float(ref), rel=1e-12)
    g = jax.grad(native.strain_energy)(st.u, st.rot, intact, geo, coef)
    np.testing.assert_allclose(g, jax.grad(forces.strain_energy)(st.u, st.rot, intact, geo, coef),
                               rtol=1e-12, atol=1e-14)


# --- what the kernel does not implement is refused, by name ---------------------------

def _small():
    s, units, geo, p, b = _lattice_run(nx=5, ny=4)
    coef = coefficients(p, geo, units, jnp.float64)
    cfg = driver.Config(units=units, stride=1, records=1, backend="native")
    st = driver.initial_state(rest_state(geo), geo, p, cfg)
    return geo, coef, cfg, b, st


@pytest.mark.native
@pytest.mark.parametrize("table,field,what", [("COEF_FIELDS", "k_bend", "coefficient"),
                                              ("CONFIG_FIELDS", "checkpoint", "configuration"),
                                              ("BOUNDARY_FIELDS", "probe", "boundary")])
def test_a_field_the_kernel_does_not_implement_is_refused_by_name(monkeypatch, table, field, what):
    geo, coef, cfg, b, st = _small()
    native.check(geo, coef, cfg, b, jnp.float64)  # everything known: accepted
    monkeypatch.setattr(native, table, getattr(native, table) - {field})
    match = f"{what} field\\(s\\) {field}"
    with pytest.raises(native.NativeUnavailable, match=match):
        native.check(geo, coef, cfg, b, jnp.float64)
    with pytest.raises(native.NativeUnavailable, match=match):
        native.step(st, geo, coef, b, cfg)
    if table == "COEF_FIELDS":  # the force and energy passes check the coefficients too
        with pytest.raises(native.NativeUnavailable, match=match):
            native.particle_forces(st.u, st.rot, st.intact, geo, coef, True)
        with pytest.raises(native.NativeUnavailable, match=match):
            native.strain_energy(st.u, st.rot, st.intact, geo, coef)


@pytest.mark.native
def test_a_new_coefficient_field_is_refused():
    """A field added to Coef without a kernel implementation is refused (not ignored)."""
    geo, coef, cfg, b, st = _small()

    @dataclasses.dataclass(frozen=True)
    class Extended:
        inv_m: object = None
        damping: object = None

    with pytest.raises(native.NativeUnavailable, match="damping"):
        native.check(geo, Extended())


@pytest.mark.native
def test_other_dimensions_and_other_refusals():
    """3D is implemented (tests/engine/test_native3d.py); 4D, float16 and a prescribed
    axis beyond the dimension are refused."""
    geo, coef, cfg, b, st = _small()
    geo4 = dataclasses.replace(geo, x0=jnp.zeros((geo.n_particles, 4)))
    with pytest.raises(native.NativeUnavailable, match="4D"):
        native.check(geo4, coef, cfg, b)
    st4 = dataclasses.replace(st, u=jnp.zeros((geo.n_particles, 4)))
    with pytest.raises(native.NativeUnavailable, match="4D"):
        native.step(st4, geo4, coef, b, cfg)
    with pytest.raises(native.NativeUnavailable, match="4D"):
        native.particle_forces(st4.u, st.rot, st.intact, geo4, coef, True)
    with pytest.raises(native.NativeUnavailable, match="float16"):
        native.check(geo, coef, dtype=jnp.float16)
    with pytest.raises(native.NativeUnavailable, match="axis of 0 … 1, not 2"):
        native.check(geo, coef, cfg, dataclasses.replace(b, axis=2))


@pytest.mark.native
def test_kernel_stats_count_the_force_passes():
    geo, coef, cfg, b, st = _small()
    native.kernel_stats(reset=True)
    f, _, _ = native.particle_forces(st.u, st.rot, st.intact, geo, coef, True)
    jax.block_until_ready(f)
    sec, calls = native.kernel_stats()
    assert calls >= 1 and sec >= 0.0
