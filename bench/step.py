"""Time per Verlet step and ns per bond-step of the engine's chunk runner.

    python bench/step.py                      # 162×162 lattice (26 244 DE, 78 k bonds)
    python bench/step.py --sample dense       # the study-size random packing (≈ 25 k DE)
    python bench/step.py --sample FILE.h5 --steps 400 --repeat 5

Variants: float64 / float32 (displacement form), reduction by `segment_sum` (scatter) or
by the padded per-particle table (gather), breaking on / off. Each variant is compiled
once, warmed up, then timed over `--repeat` chunks of `--steps` steps; the best chunk is
reported, with cpu_util = CPU time / wall time (XLA on CPU often uses one core).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import sys
import time

import jax
import jax.numpy as jnp

import jaxdem  # noqa: F401  (float64)
from jaxdem import integrate, io, stability
from jaxdem.sample import dense, triangular_lattice
from jaxdem.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.units import Units


def load(kind: str):
    if kind == "lattice":
        return triangular_lattice(162, 162)
    if kind == "dense":
        return dense(1e-6, 3.3e-9, seed=0)
    return io.read_sample(kind)


def time_variant(sample, precision, reduction, breaking, steps, repeat):
    units = Units.for_sample(sample.mean_radius, sample.de_density)
    cfg = integrate.Config(units=units, stride=steps, records=1, breaking=breaking,
                           reduction=reduction, precision=precision, energies=False)
    geo = make_geometry(sample, units, cfg.dtype)
    beam = BeamParams()
    dt, _ = stability.time_step(sample, beam.young, beam.radius_ratio, sample.de_density)
    params = integrate.as_params(Params(beam=beam, de_density=sample.de_density, dt=dt,
                                        v_max=1e5 * sample.extent()[0], ramp_time=0.0))
    st = integrate.initial_state(rest_state(geo, cfg.dtype), geo, params, cfg)
    n0 = jnp.asarray(geo.n_bonds, cfg.dtype)
    exe, compile_s = integrate.compiled_chunk(st, geo, params, n0, cfg)
    st, h = exe(st, geo, params, n0)  # warm-up
    jax.block_until_ready(h)
    best, cpu_best = float("inf"), 0.0
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        st, h = exe(st, geo, params, n0)
        jax.block_until_ready(h)
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if w < best:
            best, cpu_best = w, c
    assert bool(integrate._finite(st)), "benchmark run went non-finite"
    return dict(us_step=1e6 * best / steps, ns_bond_step=1e9 * best / (steps * sample.n_bonds),
                cpu_util=cpu_best / best, compile_s=compile_s)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sample", default="lattice", help="lattice | dense | FILE.h5")
    p.add_argument("--steps", type=int, default=200, help="steps per timed chunk")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--precision", nargs="+", default=["float64", "float32"])
    p.add_argument("--reduction", nargs="+", default=["segment_sum", "table"])
    p.add_argument("--breaking", nargs="+", default=["on"], choices=["on", "off"])
    a = p.parse_args(argv)
    sample = load(a.sample)
    print(f"sample {a.sample}: {sample.n_particles} DE, {sample.n_bonds} bonds; "
          f"jax {jax.__version__} on {jax.devices()[0].device_kind} "
          f"({os.cpu_count()} cores); XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    print(f"{'precision':9} {'reduction':12} {'breaking':8} {'µs/step':>9} {'ns/bond-step':>13} "
          f"{'cpu_util':>8} {'compile s':>9}")
    for prec, red, brk in itertools.product(a.precision, a.reduction, a.breaking):
        r = time_variant(sample, prec, red, brk == "on", a.steps, a.repeat)
        print(f"{prec:9} {red:12} {brk:8} {r['us_step']:9.1f} {r['ns_bond_step']:13.2f} "
              f"{r['cpu_util']:8.2f} {r['compile_s']:9.2f}", flush=True)
    print("reproduce: python bench/step.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
