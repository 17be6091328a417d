"""Packing fraction vs mean contact number of our FIRE sphere packings (fit of `_phi_guess`, 3D).

For each packing fraction φ, N spheres (radii r̄(1 ± 0.125 u), antithetic, as `dense`) are
dropped at random in a triply periodic cube and relaxed with `relax` (the soft-contact FIRE
of `jaxdem.sample.dense`); the mean contact number z (all DEs) and z without rattlers are
printed, then the least-squares fit φ = φ_6 + (z − 6)/(dz/dφ) used by `_phi_guess` in 3D.

    python bench/phi_spheres.py [--n 2000] [--seeds 0 1]
"""

import argparse
import time

import numpy as np

from jaxdem.sample.dense import PHI_FIT, contact_stats, relax

PHIS = (0.62, 0.625, 0.63, 0.635, 0.64, 0.645, 0.65, 0.66)


def packing(phi, n, seed, spread=0.125, max_steps=5000):
    rng = np.random.default_rng(seed)
    half = rng.uniform(-1.0, 1.0, n // 2)
    u = np.concatenate([half, -half, np.zeros(n % 2)])[rng.permutation(n)]
    r = 1.0 + spread * u
    side = (4.0 / 3.0 * np.pi * (r**3).sum() / phi) ** (1 / 3)
    box = np.full(3, side)
    x = rng.uniform(0.0, 1.0, (n, 3)) * box
    x, steps, frms = relax(x, r, box, max_steps=max_steps)
    z, z_nr, ratt = contact_stats(x, r, box)
    return z, z_nr, ratt, steps, frms


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = ap.parse_args(argv)
    rows = []
    print(f"{'phi':>6} {'seed':>4} {'z':>6} {'z_nr':>6} {'ratt':>5} {'steps':>6} {'frms':>8} {'t [s]':>6}")
    for phi in PHIS:
        for seed in args.seeds:
            t0 = time.perf_counter()
            z, z_nr, ratt, steps, frms = packing(phi, args.n, seed)
            rows.append((phi, z))
            print(f"{phi:>6.3f} {seed:>4} {z:>6.3f} {z_nr:>6.3f} {ratt:>5} {steps:>6} {frms:>8.1e} "
                  f"{time.perf_counter() - t0:>6.1f}", flush=True)
    phi, z = np.array(rows).T
    # over z = 5.6–7 the relation is linear within the seed scatter (a quadratic term is not
    # resolved): φ = φ_6 + (z − 6) / (dz/dφ)
    k, phi6 = np.polyfit(z - 6.0, phi, 1)
    res = phi - np.polyval([k, phi6], z - 6.0)
    print(f"fit: phi = {phi6:.4f} + (z - 6) / {1 / k:.2f}   (rms {np.sqrt(np.mean(res**2)):.1e}, "
          f"{len(z)} packings); in use: {PHI_FIT[3]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
