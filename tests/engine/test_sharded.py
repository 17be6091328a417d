"""Bond-sharded runs (`jaxdem.engine.sharded`) on two host devices give the single-device numbers.

Runs in a subprocess: the device count is fixed when JAX starts
(XLA_FLAGS=--xla_force_host_platform_device_count=2)."""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import sys
    import jax, jax.numpy as jnp, numpy as np
    import jaxdem
    from jaxdem.engine import driver, sharded
    from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
    from jaxdem.sample import triangular_lattice
    from jaxdem.statics import stability
    from jaxdem.tensile.loading import make_boundary
    from jaxdem.units import Units
    jax.config.update("jax_numpy_dtype_promotion", "strict")  # as the suite's conftest
    jax.config.update("jax_numpy_rank_promotion", "raise")
    assert jax.device_count() == 2, jax.devices()
    backend = sys.argv[1]
    s = triangular_lattice(21, 17)  # 357 DE, 996 bonds
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    dt, _ = stability.time_step(s, 2865e9, 0.3, s.de_density)
    p = Params(beam=BeamParams(strength=1.5e9), de_density=s.de_density, dt=dt)
    b = make_boundary(s, units, v_max=5e7 * s.extent()[0], ramp_time=2e-11)
    cp = lambda t: jax.tree_util.tree_map(jnp.array, t)
    reductions = ("table", "segment_sum") if backend == "jax" else ("table",)
    for red in reductions:
        cfg = driver.Config(units=units, stride=20, records=10, breaking=True, backend=backend,
                            reduction=red)
        assert cfg.backend == backend
        st = driver.initial_state(rest_state(geo), geo, p, cfg)
        a = driver.simulate(cp(st), geo, p, b, cfg, 600)
        c = sharded.simulate(cp(st), geo, p, b, cfg, 600)
        assert a.n_steps == c.n_steps == 600
        assert a.history["broken_ratio"][-1] > 0.01, a.history["broken_ratio"][-1]  # it breaks
        assert c.state.intact.shape == (geo.n_bonds,)  # the padding bonds are cut off again
        np.testing.assert_array_equal(np.asarray(c.state.intact), np.asarray(a.state.intact))
        np.testing.assert_allclose(c.state.u, a.state.u, rtol=0,
                                   atol=1e-12 * float(jnp.abs(a.state.u).max()))
        for k, v in a.history.items():
            np.testing.assert_allclose(c.history[k], v, rtol=1e-10,
                                       atol=1e-12 * float(np.abs(v).max()), err_msg=k)
    sg = sharded.shard_geometry(geo, 5)  # 996 bonds: 5 shards of 200, 4 inert padding bonds
    assert sg.n_bonds == 1000 and sg.table.shape[:2] == (5, geo.n_particles)
    assert np.all(np.asarray(sg.i[996:]) == 0) and np.all(np.asarray(sg.j[996:]) == 0)
    print("OK")
""")


def test_two_device_bond_sharding_matches_single_device(backend):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", SCRIPT, backend], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout[-2000:] + r.stderr[-4000:]
