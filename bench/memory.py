"""Peak memory of a forward run and of a gradient through the Verlet scan vs steps.

    python bench/memory.py                     # embedded dense sample (≈ 2.3 k DE)
    python bench/memory.py --sample 26k --steps 100 300 1000

For n steps of `jaxdem.engine.step.step` in a `lax.scan`, XLA's own buffer assignment
(`compiled.memory_analysis()`: arguments + outputs + temporaries, exact for the compiled
program, no sampling) is reported for: the forward run; d(final strain energy)/dE_B by
reverse mode (`jax.grad`, stores every step's residuals); the same with the scan body
under `jax.checkpoint` (stores the carry only, recomputes the step); forward mode
(`jax.jvp`, no storage over time). Compiling only, nothing is run except one check
that the gradients agree.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import jax
import jax.numpy as jnp

import jaxdem  # noqa: F401
from jaxdem import io
from jaxdem.engine import driver, forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.boundary import free
from jaxdem.engine.step import refresh_forces, step as jax_step
from jaxdem.statics import stability
from jaxdem.defaults import sample_path
from jaxdem.sample import triangular_lattice
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.units import Units


def setup(kind):
    s = (io.read_sample(sample_path("dense")) if kind == "dense"
         else triangular_lattice(162, 162) if kind == "26k" else io.read_sample(kind))
    units = Units.for_sample(s.mean_radius, s.de_density)
    cfg = driver.Config(units=units, breaking=False)
    geo = make_geometry(s, units)
    b = BeamParams()
    dt, _ = stability.time_step(s, b.young, b.radius_ratio, s.de_density)
    st = rest_state(geo)
    lx = float(s.extent()[0] / units.length)
    st = dataclasses.replace(st, v=st.v.at[:, 0].set(1e-3 * geo.x0[:, 0] / lx))
    return s, units, cfg, geo, dt, st


def make_loss(geo, cfg, st0, n, s, dt, checkpoint):
    def loss(young):
        p = Params(beam=BeamParams(young=young), de_density=s.de_density, dt=dt)
        coef = coefficients(p, geo, cfg.units, cfg.dtype)
        st = refresh_forces(st0, geo, coef, cfg)
        body = lambda c, _: (jax_step(c, geo, coef, free(geo.n_particles), cfg), None)  # noqa: E731
        if checkpoint:
            body = jax.checkpoint(body)
        st, _ = jax.lax.scan(body, st, None, length=n)
        return forces.strain_energy(st.u, st.rot, st.intact, geo, coef)
    return loss


def peak_bytes(fn, *args):
    m = jax.jit(fn).lower(*args).compile().memory_analysis()
    return (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
            - m.alias_size_in_bytes)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", default="dense", help="dense (embedded) | 26k | FILE.h5")
    ap.add_argument("--steps", nargs="+", type=int, default=[100, 300, 1000, 3000])
    a = ap.parse_args(argv)
    s, units, cfg, geo, dt, st = setup(a.sample)
    y = jnp.asarray(2865e9)
    print(f"sample {a.sample}: {s.n_particles} DE, {s.n_bonds} bonds, float64; state "
          f"{sum(x.nbytes for x in jax.tree_util.tree_leaves(st)) / 1e6:.2f} MB")
    print(f"{'steps':>6} {'forward MB':>10} {'grad MB':>9} {'grad+ckpt MB':>12} {'jvp MB':>7} "
          f"{'grad MB/step':>12}")
    prev = None
    for n in a.steps:
        f = make_loss(geo, cfg, st, n, s, dt, False)
        fc = make_loss(geo, cfg, st, n, s, dt, True)
        fwd = peak_bytes(f, y)
        grd = peak_bytes(jax.grad(f), y)
        ckp = peak_bytes(jax.grad(fc), y)
        jvp = peak_bytes(lambda v: jax.jvp(f, (v,), (jnp.ones_like(v),)), y)
        per = "" if prev is None else f"{(grd - prev[1]) / (n - prev[0]) / 1e6:12.3f}"
        prev = (n, grd)
        print(f"{n:6d} {fwd / 1e6:10.2f} {grd / 1e6:9.2f} {ckp / 1e6:12.2f} {jvp / 1e6:7.2f} {per}",
              flush=True)
    n = a.steps[0]
    g1 = float(jax.grad(make_loss(geo, cfg, st, n, s, dt, False))(y))
    g2 = float(jax.grad(make_loss(geo, cfg, st, n, s, dt, True))(y))
    g3 = float(jax.jvp(make_loss(geo, cfg, st, n, s, dt, False), (y,), (jnp.ones_like(y),))[1])
    print(f"dU/dE_B at {n} steps: grad {g1:.10e}, checkpointed {g2:.10e}, jvp {g3:.10e}")
    print("reproduce: python bench/memory.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
