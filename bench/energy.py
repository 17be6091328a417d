"""Energy error of free vibration against the time-step fraction (velocity Verlet: slope 2).

    python bench/energy.py [--nx 8 --ny 7 --periods 4000]

A free triangular lattice (no boundary DEs) starts from random small displacements and
velocities; for each Δt/Δt_c the run covers the same simulated time and the table gives
max |E(t) − E(0)|/E(0), the mean error over the first and last halves (drift), and the
fitted slope of log error against log Δt.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

sys.path.insert(0, "tests/engine")
from test_driver import _energy_error  # noqa: E402  (one definition of the experiment)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fractions", type=float, nargs="+", default=[0.025, 0.05, 0.1, 0.2, 0.4])
    p.add_argument("--steps-at-0.1", type=int, default=8000, dest="steps",
                   help="steps of the 0.1 Δt_c run (sets the simulated time)")
    a = p.parse_args(argv)
    print(f"{'dt/dt_c':>8} {'max rel err':>12} {'mean 1st half':>14} {'mean 2nd half':>14}")
    errs = []
    for c in a.fractions:
        e, rel = _energy_error(c, a.steps)
        h = rel.size // 2
        errs.append(e)
        print(f"{c:8.3f} {e:12.3e} {rel[:h].mean():14.3e} {rel[h:].mean():14.3e}", flush=True)
    slope = np.polyfit(np.log(a.fractions), np.log(errs), 1)[0]
    print(f"slope of log(max error) vs log(dt): {slope:.3f}")
    print("reproduce: python bench/energy.py " + " ".join(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
