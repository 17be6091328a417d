"""Cycles of the compiled 3D law per group of bonds, by llvm-mca: a figure the VM's noise
does not move.

    python bench/law_mca.py                      # the package's kernel, this CPU
    python bench/law_mca.py --mcpu znver3 --source path/to/beam_kernel.cc

Compiles the kernel to assembly with its own flags and -DJAXDEM_MCA_SERIES=1 (every group
takes the series path of small end rotations) or =0 (the exact law), which also marks the
float64 law of one bond group (kinematics, loads, failure criterion; not the loads of the
DE data or the stores of the records) as llvm-mca's region. Prints per path the
instructions and the simulated cycles per group (W bonds: 4 with AVX2), and llvm-mca's
throughput bound (the busiest port's cycles, no latency). On this VM's AMD EPYC (Zen 3),
the simulated cycles with those of the loads and stores added came within ≈ 15 % of the
measured in-cache bond pass: use it to compare versions of the law, and
`bench/kernel_phases.py` for time. Needs g++ (or $CXX) and llvm-mca.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import jax

from jaxdem.engine import native


def simulate(source: Path, series: bool, mcpu: str, iterations: int) -> dict:
    cxx = native.compiler()
    mca = shutil.which("llvm-mca")
    if not cxx or not mca:
        sys.exit("law_mca: needs a C++ compiler ($CXX or g++) and llvm-mca")
    flags = [f for f in native.FLAGS if f not in ("-shared", "-fPIC")]
    with tempfile.TemporaryDirectory() as tmp:
        asm = Path(tmp) / "law.s"
        subprocess.run([cxx, *flags, "-w", "-S", f"-DJAXDEM_MCA_SERIES={int(series)}", "-I",
                        jax.ffi.include_dir(), str(source), "-o", str(asm)], check=True)
        out = subprocess.run([mca, f"-mcpu={mcpu}", f"-iterations={iterations}", str(asm)],
                             check=True, capture_output=True, text=True).stdout
    num = lambda key: float(re.search(rf"{key}:\s+([0-9.]+)", out).group(1))  # noqa: E731
    return dict(instructions=num("Instructions") / iterations, cycles=num("Total Cycles") / iterations,
                bound=num("Block RThroughput"))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--source", type=Path, default=native.SOURCE)
    p.add_argument("--mcpu", default="native", help="llvm-mca's CPU model (native: this one)")
    p.add_argument("--iterations", type=int, default=200)
    a = p.parse_args(argv)
    missing = [str(x) for x in [a.source] if not x.is_file()]
    if missing:
        sys.exit(f"law_mca: no such kernel source: {', '.join(missing)}")
    print(f"{'path':8} {'instructions':>12} {'cycles/group':>12} {'throughput bound':>16}")
    for name, series in (("series", True), ("exact", False)):
        r = simulate(a.source, series, a.mcpu, a.iterations)
        print(f"{name:8} {r['instructions']:12.0f} {r['cycles']:12.1f} {r['bound']:16.1f}")
    print("reproduce: python bench/law_mca.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
