"""Two or more kernel sources through XLA in one process, alternating chunk by chunk.

    python bench/ab_step.py --sources OLD.cc jaxdem/engine/native/beam_kernel.cc
    python bench/ab_step.py --sources A.cc B.cc --precision float32 --rounds 40
    python bench/ab_step.py --sources A.cc B.cc --dim 2 --sample 26k --steps 40

On this VM the speed of the machine drifts by tens of per cent between minutes, so two
runs of `bench/step.py` a minute apart do not compare. Here every source is built (as the
package builds its kernel, same flags and cache), registered under its own FFI target
names, and its step jitted: a scan of `--steps` steps on the 46³ lattice of `bench/step.py
--dim 3` (breaking on), or with `--dim 2` the driver's chunk on a 2D sample of
`bench/step.py`, all of them on the same input buffers. Then one chunk of each runs in
turn, `--rounds` times, each from the same state. Prints per source the best and the
median ns per bond-step, the median over the rounds of its time over the first source's
(the ratio of neighbouring chunks, which the drift moves least), and the largest
difference of its first chunk's outputs from the first source's: 0 for the same
arithmetic, and a check that each source's own kernel ran. Needs a C++ compiler.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))
import step as bench_step  # noqa: E402  (bench/step.py: the 3D lattice)

from jaxdem.engine import native  # noqa: E402


def register(source: Path, tag: str):
    """Build `source`, register its targets with the suffix `tag`; a stand-in for
    `native._targets` that names them."""
    lib = ctypes.cdll.LoadLibrary(str(native._compile(source.resolve())))
    by_dim = {}
    for dim in (2, 3):
        tables = []
        for table in native._targets(dim):
            out = {}
            for dtype, name in table.items():
                jax.ffi.register_ffi_target(name + tag, jax.ffi.pycapsule(getattr(lib, name)),
                                            platform="cpu")
                out[dtype] = name + tag
            tables.append(out)
        by_dim[dim] = tuple(tables)
    return lambda dim: by_dim[dim]


def chunk_exe(targets, fn, args):
    """`fn` jitted for `args` with the kernel named by `targets`. Everything is an argument,
    so that every source reads the same buffers (a closure would give each its own copy of
    the constants, at other addresses: on this VM that alone moved the time by 10–25 %)."""
    real = native._targets
    native._targets = targets  # read while tracing only

    def fresh(*a):  # a new function each time: jit would reuse the first source's trace
        return fn(*a)
    try:
        return jax.jit(fresh).lower(*args).compile()
    finally:
        native._targets = real


def problem(dim, side, sample, precision, steps):
    """(fn, args, bonds): a chunk of `steps` native steps, breaking on: the 3D lattice of
    `bench/step.py --dim 3` or a 2D sample of `bench/step.py` (the driver's chunk)."""
    if dim == 3:
        geo, coef, bnd, st, cfg = bench_step.prepare_3d(side, precision, True)

        def fn(s, g, c, b):
            return jax.lax.scan(lambda s, _: (native.step(s, g, c, b, cfg), None), s, None,
                                length=steps)[0]
        return fn, (st, geo, coef, bnd), geo.n_bonds
    cfg, geo, params, bnd, st, n0 = bench_step.prepare(bench_step.load(sample), precision,
                                                       "native", True, steps)
    full = bench_step.jnp.asarray(bench_step.driver.step_counts(cfg, cfg.stride * cfg.records))
    fn = lambda *a: bench_step.driver.run_chunk(*a, cfg=cfg)  # noqa: E731
    return fn, (st, geo, params, bnd, n0, full), geo.n_bonds


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sources", nargs="+", type=Path, required=True)
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--side", type=int, default=46, help="3D: lattice side (side³ spheres)")
    p.add_argument("--sample", default="26k", help="2D: a sample of bench/step.py (26k, dense, …)")
    p.add_argument("--precision", default="float64", choices=("float64", "float32"))
    p.add_argument("--steps", type=int, default=10, help="steps per chunk")
    p.add_argument("--rounds", type=int, default=20)
    a = p.parse_args(argv)
    missing = [str(x) for x in a.sources if not x.is_file()]
    if missing:
        sys.exit(f"ab_step: no such kernel source: {', '.join(missing)}")
    if not native.available():
        sys.exit(f"ab_step: the native kernel cannot be built here: {native.build_error()}")
    fn, args, m = problem(a.dim, a.side, a.sample, a.precision, a.steps)
    args = jax.tree_util.tree_map(jax.device_put, args)
    exes = [chunk_exe(register(src, f"_ab{k}"), fn, args) for k, src in enumerate(a.sources)]
    first = [jax.tree_util.tree_leaves(exe(*args)) for exe in exes]  # warm up
    diffs = [max(float(abs(x.astype(float) - y.astype(float)).max()) for x, y in zip(o, first[0]))
             for o in first]
    times = [[] for _ in exes]
    for _ in range(a.rounds):  # every chunk starts from the same state
        for exe, t in zip(exes, times):
            t0 = time.perf_counter()
            jax.block_until_ready(exe(*args))
            t.append(1e9 * (time.perf_counter() - t0) / (a.steps * m))
    what = f"{a.side}³ lattice" if a.dim == 3 else f"2D sample {a.sample}"
    print(f"{what}, {m} bonds, {a.precision}, breaking on, {a.rounds} rounds of {a.steps} "
          f"steps; ns per bond-step")
    print(f"{'source':44} {'best':>7} {'median':>7} {'ratio to the first (median)':>28} "
          f"{'max |Δ| vs the first':>20}")
    for src, t, d in zip(a.sources, times, diffs):
        ratio = statistics.median(x / y for x, y in zip(t, times[0]))
        print(f"{str(src)[-44:]:44} {min(t):7.2f} {statistics.median(t):7.2f} {ratio:28.3f} {d:20.3g}")
    print("reproduce: python bench/ab_step.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
