"""Regenerate the embedded default samples jaxdem/data/dense.h5 and jaxdem/data/porous.h5.

A small dense random sample (box 0.3 µm, r̄ = 3.3 nm as in the study, about 2 300 DE) and
a porous one carved from it. The study's pores (0.075 µm then 0.025 µm in a 1 µm box) are
scaled to the smaller box but kept at least 5 DE diameters wide (0.033 µm): 0.03 µm until
f = 5.5 %, then 0.0175 µm until f ≥ 10 %. Open (non-periodic) cells, bonded to 6.1 bonds
per DE as they stand; the packing itself is periodic, so `replicate` still tiles them
seamlessly. Deterministic: rerunning rewrites identical files.

    python scripts/make_default_samples.py [--out-dir jaxdem/data]
"""

import argparse
import json
from pathlib import Path

from jaxdem.io import write_sample
from jaxdem.sample.dense import dense_with_report
from jaxdem.sample.pores import carve_pores_with_report

LENGTH = 0.3e-6  # box side [m]
MEAN_RADIUS = 3.3e-9  # [m], the study's
POPULATIONS = ((0.03e-6, 0.055), (0.0175e-6, 0.10))  # (pore radius [m], void fraction target)
SEED = 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=str(Path(__file__).resolve().parents[1] / "jaxdem" / "data"))
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    d, rep = dense_with_report(LENGTH, MEAN_RADIUS, seed=SEED)
    p, prep = carve_pores_with_report(d, POPULATIONS, seed=SEED)
    write_sample(d, out / "dense.h5")
    write_sample(p, out / "porous.h5")
    print(f"dense: {d.n_particles} DE, {d.n_bonds} bonds ({d.bonds_per_de():.3f}/DE), contacts "
          f"{rep['contacts']:.3f}, packing fraction {rep['packing_fraction']:.4f} -> {out / 'dense.h5'}")
    print(f"porous: {p.n_particles} DE, {p.n_bonds} bonds, f = {100 * p.void_fraction():.2f} %, "
          f"pores {prep['n_pores']} -> {out / 'porous.h5'}")
    print(json.dumps({"dense": rep, "porous": prep}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
