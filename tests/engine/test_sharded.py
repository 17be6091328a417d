"""Bond-sharded runs (`jaxdem.sharded`) on two host devices give the single-device numbers.

Runs in a subprocess: the device count is fixed when JAX starts
(XLA_FLAGS=--xla_force_host_platform_device_count=2)."""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import jax, jax.numpy as jnp, numpy as np
    import jaxdem
    from jaxdem import integrate, sharded, stability
    from jaxdem.sample import triangular_lattice
    from jaxdem.state import BeamParams, Params, make_geometry, rest_state
    from jaxdem.units import Units
    assert jax.device_count() == 2, jax.devices()
    s = triangular_lattice(21, 17)  # 357 DE, 1 010 bonds: odd, so the last shard is padded
    units = Units.for_sample(s.mean_radius, s.de_density)
    geo = make_geometry(s, units)
    dt, _ = stability.time_step(s, 2865e9, 0.3, s.de_density)
    p = Params(beam=BeamParams(strength=1.5e9), de_density=s.de_density, dt=dt,
               v_max=5e7 * s.extent()[0], ramp_time=2e-11)
    cp = lambda t: jax.tree_util.tree_map(jnp.array, t)
    from jaxdem import native
    for red in ("table", "segment_sum") + (("native",) if native.available() else ()):
        cfg = integrate.Config(units=units, stride=20, records=10, breaking=True, reduction=red)
        st = integrate.initial_state(rest_state(geo), geo, p, cfg)
        a = integrate.simulate(cp(st), geo, p, cfg, 600)
        b = sharded.simulate(cp(st), geo, p, cfg, 600)
        assert a.n_steps == b.n_steps == 600
        assert a.history["broken_ratio"][-1] > 0.01, a.history["broken_ratio"][-1]  # it breaks
        np.testing.assert_array_equal(np.asarray(b.state.intact), np.asarray(a.state.intact))
        np.testing.assert_allclose(b.state.u, a.state.u, rtol=0,
                                   atol=1e-12 * float(jnp.abs(a.state.u).max()))
        for k, v in a.history.items():
            np.testing.assert_allclose(b.history[k], v, rtol=1e-10,
                                       atol=1e-12 * float(np.abs(v).max()), err_msg=k)
    print("OK")
""")


def test_two_device_bond_sharding_matches_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout[-2000:] + r.stderr[-4000:]
