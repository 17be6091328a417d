"""Paper-resolution runs of the strain-rate study (≈ 22 600 DE porous samples, 1 µm).

Each job is one `jaxdem.sweep` written to OUT/<job>.h5 (+ .csv); a JSON line per job
(wall time, per-run UTS) goes to stdout. Needs the samples of scripts/samples_study.py.

    python scripts/samples_study.py --out-dir out/study
    python scripts/paper_study.py [JOB ...] [--out-dir out/study]

Jobs: vh (VH 1e5–1e8, snapshots: Figs. 7c, 8, 9, 10), vl (VL 1e6–1e8: Figs. 7b, 8),
v0 (static 1e6, 1e7: Fig. 7a), samples (ten porous samples at 1e7, 1e8: Fig. 13),
rho / young (density ×0.5, ×2 and modulus ×0.5, ×2 at 1e6–1e8: Figs. 14–15),
length (periodic L_x = 1–4 µm at 1e7, 1e8, quasistatic field: Fig. 17).
"""

import argparse
import json
import time
from pathlib import Path

from jaxdem.engine.state import BeamParams
from jaxdem.tensile.sweeps import sweep

B = BeamParams()


def jobs(d: Path) -> dict:
    p0 = d / "porous_0.h5"
    return {
        "vh": dict(samples=p0, rates=[1e5, 1e6, 1e7, 1e8], protocol="heterogeneous",
                   snapshots=8, records=10),
        "vl": dict(samples=p0, rates=[1e6, 1e7, 1e8], protocol="linear"),
        "v0": dict(samples=p0, rates=[1e6, 1e7], protocol="static"),
        "samples": dict(samples=[d / f"porous_{k}.h5" for k in range(10)], rates=[1e7, 1e8],
                        protocol="heterogeneous"),
        "rho": dict(samples=p0, rates=[1e6, 1e7, 1e8], protocol="heterogeneous",
                    densities=[3030.0, 12120.0]),
        "young": dict(samples=p0, rates=[1e6, 1e7, 1e8], protocol="heterogeneous",
                      beams=[BeamParams(young=0.5 * B.young), BeamParams(young=2.0 * B.young)]),
        "length": dict(samples=[d / f"periodic_{n}.h5" for n in (1, 2, 3, 4)], rates=[1e7, 1e8],
                       protocol="quasistatic", group_ratio=1.0),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("jobs", nargs="*", default=["vh", "vl", "v0", "samples", "rho", "young", "length"])
    ap.add_argument("--out-dir", default="out/study")
    args = ap.parse_args(argv)
    d = Path(args.out_dir)
    table = jobs(d)
    for name in args.jobs:
        kw = dict(table[name])
        t0 = time.perf_counter()
        r = sweep(out=d / f"{name}.h5", **kw)
        print(json.dumps(dict(job=name, wall_time_s=time.perf_counter() - t0,
                              runs=[{k: row[k] for k in ("label", "strain_rate", "uts", "apparent_modulus",
                                                        "broken_at_uts", "broken_at_null", "fragments",
                                                        "n_steps", "wall_time_s", "stop_reason")}
                                    for row in r.table],
                              fits={k: v.as_dict() for k, v in r.fits.items()})), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
