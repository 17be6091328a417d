"""Calibration cost: gradient method vs derivative-free baseline, side by side.

    python bench/calibrate.py                       # embedded dense sample (≈ 2300 DE)
    python bench/calibrate.py --poisson 0.30        # also fit ν through λ
    python bench/calibrate.py --study --methods gradient   # ≈ 26 000 DE (1 µm, r̄ 3.3 nm)

Prints one row per method (iterations, forward-run equivalents per stage, wall time,
achieved E/σ_f/ν) and `--out FILE` stores every iterate as JSON. Also prints
cpu_util (CPU time / wall time) of the whole run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jaxdem  # noqa: E402,F401
from calibration.driver import Targets, calibrate  # noqa: E402
from jaxdem import defaults, io  # noqa: E402
from jaxdem import sample as samples  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", action="store_true", help="the study-size 1 µm sample (generated)")
    ap.add_argument("--poisson", type=float, default=None)
    ap.add_argument("--methods", default="gradient,derivative-free")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    if a.study:
        s = samples.dense(1e-6, 3.3e-9, seed=0)
        print(f"generated {s.n_particles} DE in {time.perf_counter() - t0:.1f} s", flush=True)
    else:
        s = io.read_sample(defaults.sample_path("dense"))
    rows, dump = [], {}
    for m in a.methods.split(","):
        c0, w0 = os.times(), time.perf_counter()
        r = calibrate(s, Targets(poisson=a.poisson), method=m, verbose=True)
        c1, w1 = os.times(), time.perf_counter()
        cpu = (c1.user + c1.system - c0.user - c0.system) / (w1 - w0)
        su, co = r.summary(), r.cost
        rows.append((m, co["elastic"]["iterations"], co["elastic"]["forward_equivalents"],
                     co["strength"]["iterations"], co["strength"]["forward_equivalents"],
                     su["wall_time_s"], su["young"] / 1e9, su["strength"] / 1e6, su["poisson"], cpu))
        dump[m] = r.to_file_dict()
        print(json.dumps(su), flush=True)
    print(f"\n{s.n_particles} DE, {s.n_bonds} bonds; targets E 220 GPa, σ_f 200 MPa"
          + (f", ν {a.poisson}" if a.poisson else ""))
    print("| method | elastic it | elastic FE | strength it | strength FE | wall [s] | E [GPa] | σ_f [MPa] | ν | cpu_util |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.2f} | {r[3]} | {r[4]:.2f} | {r[5]:.1f} | {r[6]:.3f} | "
              f"{r[7]:.2f} | {r[8]:.4f} | {r[9]:.2f} |")
    if a.out:
        Path(a.out).write_text(json.dumps(dump, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
