"""Phases of the compiled 3D step timed outside XLA, and A/B runs of kernel sources.

    python bench/kernel_phases.py                       # the package's kernel, 46³ lattice
    python bench/kernel_phases.py --sources old.cc jaxdem/engine/native/beam_kernel.cc --pairs 6
    python bench/kernel_phases.py --strength 3e-4       # ≈ 42 % of the bonds break in the pass

Writes the arrays of `bench/step.py --dim 3`'s jittered cubic lattice (its perturbed state,
internal units) to a temporary folder, builds `bench/kernel_phases.cc` once per kernel
source with the kernel's own flags, then runs the builds in alternation (`--pairs` rounds;
this VM's speed drifts by tens of per cent between minutes, so only alternating runs
compare). Per build: ns per bond of the drift, the bond pass and the DE reduction + kick
on one thread, of the bond pass on 8192 bonds in cache, and of the whole pass on the
kernel's thread pool (`pool`, what `bench/step.py` measures through XLA); min and median
over the rounds. Builds are checked against the first: the largest difference of forces
and moments relative to their largest value, and whether the broken bonds agree.
Needs a C++ compiler (`$CXX`, else g++), like the kernel.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import step as bench_step  # noqa: E402  (bench/step.py: the 3D lattice)

from jaxdem.engine import native  # noqa: E402

HERE = Path(__file__).parent
KEYS = ("drift", "bonds", "reduce", "one_thread", "in_cache_bonds", "pool")


def write_sample(folder: Path, side: int, strength: float) -> tuple[int, int]:
    geo, coef, bnd, st, _ = bench_step.prepare_3d(side, "float64", True)
    n, m, k = geo.x0.shape[0], geo.L0.shape[0], geo.table.shape[1]

    def w(name, a, dt):
        np.ascontiguousarray(np.asarray(a), dt).tofile(folder / f"{name}.bin")

    for name, a in (("u", st.u), ("q", st.rot), ("v", st.v), ("w", st.omega), ("d0", geo.d0),
                    ("L0", geo.L0), ("ka", coef.k_axial), ("kt", coef.k_twist), ("kb", coef.k_bend),
                    ("frame", geo.frame), ("inv_m", coef.inv_m), ("inv_J", coef.inv_J)):
        w(name, a, np.float64)
    for name, a in (("bi", geo.i), ("bj", geo.j), ("table", geo.table)):
        w(name, a, np.int32)
    for name, a in (("fixed", bnd.fixed), ("moving", bnd.moving), ("intact", st.intact)):
        w(name, a, np.uint8)
    A, I, rb = float(coef.A), float(coef.I), float(coef.rb)
    U, V = (float(x) for x in bnd.motion(float(coef.dt), None))
    (folder / "sizes.txt").write_text(
        f"{n} {m} {k} {1 / A!r} {rb / I!r} {rb / (2 * I)!r} {strength!r} {float(coef.dt)!r} "
        f"{U!r} {V!r} {int(bnd.axis)}\n")
    return n, m


def build(source: Path, out: Path) -> None:
    cxx = native.compiler()
    if not cxx:
        sys.exit("kernel_phases: no C++ compiler (set $CXX or install g++)")
    flags = [f for f in native.FLAGS if f not in ("-shared", "-fPIC")]
    cmd = [cxx, *flags, "-w", "-I", jax.ffi.include_dir(), f'-DKERNEL="{source.resolve()}"',
           str(HERE / "kernel_phases.cc"), "-o", str(out), "-pthread"]
    subprocess.run(cmd, check=True)


def run(exe: Path, folder: Path, reps: int, dump: Path) -> dict:
    line = subprocess.run([str(exe), str(folder), str(reps), str(dump)], check=True,
                          capture_output=True, text=True).stdout.split()
    vals = dict(zip(line[0::2], line[1::2]))
    return {k: float(vals[k]) for k in KEYS} | {"broken": int(vals["broken"])}


def outputs(path: Path, n: int, m: int) -> dict:
    raw, o, out = path.read_bytes(), 0, {}
    for name, count, dt in (("f", 3 * n, np.float64), ("tau", 3 * n, np.float64), ("intact", m, np.uint8)):
        size = count * np.dtype(dt).itemsize
        out[name] = np.frombuffer(raw[o:o + size], dt)
        o += size
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sources", nargs="+", type=Path, default=[native.SOURCE])
    p.add_argument("--side", type=int, default=46, help="lattice side (side³ spheres)")
    p.add_argument("--strength", type=float, default=1e9,
                   help="σ_B^f in internal units (default: no bond breaks; 3e-4: ≈ 42 %%)")
    p.add_argument("--pairs", type=int, default=3, help="rounds of alternating runs")
    p.add_argument("--reps", type=int, default=5, help="passes per run (best is kept)")
    a = p.parse_args(argv)
    missing = [str(x) for x in a.sources if not x.is_file()]
    if missing:
        sys.exit(f"kernel_phases: no such kernel source: {', '.join(missing)}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        n, m = write_sample(tmp, a.side, a.strength)
        exes, built = [], {}
        for i, src in enumerate(a.sources):  # one build per distinct source
            key = src.resolve()
            if key not in built:
                built[key] = tmp / f"kernel_phases_{len(built)}"
                build(src, built[key])
            exes.append(built[key])
        rows = [[] for _ in exes]
        for _ in range(a.pairs):
            for i, exe in enumerate(exes):
                rows[i].append(run(exe, tmp, a.reps, tmp / f"out_{i}.bin"))
        print(f"{a.side}³ lattice: {n} DE, {m} bonds; ns per bond, min / median of {a.pairs} runs")
        print(f"{'source':40} " + " ".join(f"{k:>16}" for k in KEYS) + "   broken  max |Δ| / max")
        ref = outputs(tmp / "out_0.bin", n, m)
        for src, r, i in zip(a.sources, rows, range(len(exes))):
            cells = [f"{min(x[k] for x in r):7.2f} / {statistics.median(x[k] for x in r):6.2f}"
                     for k in KEYS]
            mine = outputs(tmp / f"out_{i}.bin", n, m)
            diff = max(np.abs(mine[k] - ref[k]).max() / max(np.abs(ref[k]).max(), 1e-300)
                       for k in ("f", "tau"))
            same_mask = bool((mine["intact"] == ref["intact"]).all())
            print(f"{str(src)[-40:]:40} " + " ".join(f"{c:>16}" for c in cells) +
                  f"   {r[-1]['broken']:6d}  {diff:.1e}{'' if same_mask else ' (masks differ)'}")
        print("reproduce: python bench/kernel_phases.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
