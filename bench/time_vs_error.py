"""Run time against error: time-step fraction, precision, resolution and record stride.

    python bench/time_vs_error.py                       # embedded porous sample, 1e5/1e7/1e8 1/s
    python bench/time_vs_error.py --rates 1e7 1e8 --out docs/figures/tve
    python bench/time_vs_error.py --sample study        # the 22.6 k-DE study sample (≈ 20 min at 1e5)
    python bench/time_vs_error.py --rates 1e5 --fractions 0.05 0.15 0.35 --float32 0.15 \
        --strides --radii --out docs/figures/time_vs_error_1e5
    python bench/time_vs_error.py --sample study --rates 1e7 1e8 \
        --fractions 0.05 0.1 0.15 0.25 0.35 0.5 --float32 0.05 0.15 0.35 --strides 4 16 \
        --radii 2.75e-9 2.2e-9 --out docs/figures/time_vs_error_study
    python bench/time_vs_error.py --sample study --rates 1e5 \
        --fractions 0.05 0.1 0.15 0.25 0.35 0.5 --float32 0.15 0.35 --strides 4 16 \
        --radii 2.75e-9 2.2e-9 --resolution-rates 1e5 --out docs/figures/time_vs_error_study_1e5

For each strain rate, one factor at a time is varied about the defaults (Δt = 0.15 Δt_c,
float64, the automatic record stride, the sample as given): Δt fraction 0.05–0.5,
float32 (displacement form), record stride ×4 and ×16, and the resolution (mean DE
radius r̄ at fixed box and pore sizes: dense + carve_pores with the embedded sample's
populations). Each run is a quasistatic-protocol tensile test with breaking; its errors
in UTS, apparent modulus and broken-beam ratio (final, and at twice the reference's
time of the UTS — the one the fronts use) are taken against the finest run of its
family (Δt = 0.05 Δt_c, float64, stride as given; for resolution: the finest r̄, whose
result differs by the discretisation itself). Prints a table, writes JSON and one
Pareto plot per rate (run time vs max relative error) under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import jaxdem  # noqa: F401
from jaxdem import io
from jaxdem.defaults import sample_path
from jaxdem.tensile import tensile_test

FRACTIONS = (0.05, 0.1, 0.15, 0.25, 0.35, 0.5)
POPULATIONS = ((0.03e-6, 0.055), (0.0175e-6, 0.10))  # scripts/make_default_samples.py


def porous_at(mean_radius: float, length: float = 0.3e-6, seed: int = 0, populations=POPULATIONS):
    from jaxdem.sample.dense import dense
    from jaxdem.sample.pores import carve_pores
    return carve_pores(dense(length, mean_radius, seed=seed), populations, seed=seed)


def run(sample, rate, fraction=0.15, precision="float64", stride_mult=1, base_stride=None):
    t0 = time.perf_counter()
    r = tensile_test(sample, strain_rate=rate, protocol="quasistatic", dt_fraction=fraction,
                     precision=precision,
                     record_every=None if base_stride is None else base_stride * stride_mult)
    s, h = r.scalars, r.history
    return dict(uts=s["uts"], modulus=s["apparent_modulus"], broken=s["broken_ratio"],
                n_steps=s["n_steps"], stride=r.config["record_every"],
                run_s=s["step_time_s"] * s["n_steps"], compile_s=s["compile_time_s"],
                wall_s=time.perf_counter() - t0, n_de=sample.n_particles,
                t_uts=s["time_at_uts"], _t=h["time"], _b=h["broken_ratio"])


def broken_at(row, t):
    """Broken ratio of a run at time t (NaN if the run stopped before t)."""
    return float(np.interp(t, row["_t"], row["_b"])) if t <= row["_t"][-1] else float("nan")


def errors(row, ref):
    e = {}
    for k in ("uts", "modulus"):
        e[f"err_{k}"] = abs(row[k] / ref[k] - 1) if np.isfinite(row[k]) and ref[k] else float("nan")
    e["err_broken"] = abs(row["broken"] - ref["broken"]) / max(ref["broken"], 1e-12)
    # the final ratio depends on when the broken-sample stop fired (it is checked once per
    # chunk while the ratio creeps): the front compares the ratio at one time instead,
    # twice the reference's time of the UTS
    t2 = 2.0 * ref["t_uts"]
    e["broken_2t"], b_ref = broken_at(row, t2), broken_at(ref, t2)
    e["err_broken_2t"] = abs(e["broken_2t"] - b_ref) / max(b_ref, 1e-12)
    b_err = e["err_broken_2t"] if np.isfinite(e["err_broken_2t"]) else e["err_broken"]
    errs = [e["err_uts"], e["err_modulus"], b_err]
    # a quantity the run could not measure (e.g. too few records in the modulus window)
    # counts as a 100 % error: such a setting is not on the front
    e["err_max"] = 1.0 if np.any(np.isnan(errs)) else float(max(errs))
    return e


def pareto(rows):
    """Rows not dominated in (run_s, err_max)."""
    keep = []
    for r in rows:
        if not any(o["run_s"] <= r["run_s"] and o["err_max"] <= r["err_max"]
                   and (o["run_s"] < r["run_s"] or o["err_max"] < r["err_max"]) for o in rows):
            keep.append(r)
    return sorted(keep, key=lambda r: r["run_s"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", default="porous", help="porous (embedded) | study | FILE.h5")
    ap.add_argument("--rates", nargs="+", type=float, default=[1e5, 1e7, 1e8])
    ap.add_argument("--fractions", nargs="+", type=float, default=list(FRACTIONS))
    ap.add_argument("--radii", nargs="*", type=float, default=[2.75e-9, 2.2e-9],
                    help="finer r̄ [m] for the resolution family (embedded and study samples; "
                         "pores must stay ≥ 5 DE diameters wide, so coarser r̄ cannot keep them)")
    ap.add_argument("--resolution-rates", nargs="+", type=float, default=[1e7, 1e8])
    ap.add_argument("--float32", nargs="*", type=float, default=[0.05, 0.15, 0.35],
                    help="Δt fractions of the float32 family")
    ap.add_argument("--strides", nargs="*", type=int, default=[4, 16],
                    help="record-stride multiples of the stride family")
    ap.add_argument("--out", default="docs/figures/time_vs_error")
    ap.add_argument("--replot", default=None, help="redraw OUT.png from a JSON table (no runs)")
    a = ap.parse_args(argv)
    if a.replot:
        rows = json.loads(Path(a.replot).read_text())
        for r in rows:
            b = r.get("err_broken_2t", float("nan"))
            errs = [r["err_uts"], r["err_modulus"], b if np.isfinite(b) else r["err_broken"]]
            r["err_max"] = 1.0 if np.any(np.isnan(errs)) else float(max(errs))
        plot(rows, Path(a.replot).with_suffix(""))
        Path(a.replot).write_text(json.dumps(rows, indent=1))
        return
    if a.sample == "porous":
        sample = io.read_sample(sample_path("porous"))
        coarse = {r: porous_at(r) for r in a.radii}
    elif a.sample == "study":  # 1 µm box, the study's pore populations, at r̄ 3.3 nm and finer
        from jaxdem.sample.pores import STUDY_POPULATIONS
        sample = porous_at(3.3e-9, length=1e-6, populations=STUDY_POPULATIONS)
        coarse = {r: porous_at(r, length=1e-6, populations=STUDY_POPULATIONS) for r in a.radii}
    else:
        sample = io.read_sample(a.sample)
        coarse = {}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"sample {a.sample}: {sample.n_particles} DE, {sample.n_bonds} bonds; "
          f"{os.cpu_count()} cores, shared machine (wall times are upper bounds)", flush=True)
    hdr = (f"{'rate':>7} {'family':10} {'setting':>12} {'steps':>7} {'run s':>8} {'UTS MPa':>8} "
           f"{'E GPa':>7} {'broken':>7} {'err UTS':>8} {'err E':>8} {'err brk':>8} {'brk@2tU':>8}")
    print(hdr, flush=True)
    for rate in a.rates:
        ref = run(sample, rate, fraction=min(a.fractions))
        base_stride = ref["stride"]
        todo = [("dt", f"{f:g}", dict(fraction=f)) for f in a.fractions]
        todo += [("float32", f"{f:g}", dict(fraction=f, precision="float32"))
                 for f in a.float32]
        todo += [("stride", f"x{m}", dict(stride_mult=m, base_stride=base_stride))
                 for m in a.strides]
        runs = {}  # (family, setting) -> the run itself, before its errors are merged in
        for family, setting, kw in todo:
            r = ref if (family == "dt" and kw["fraction"] == min(a.fractions)) else run(sample, rate, **kw)
            runs[family, setting] = r
            rows.append(dict(rate=rate, family=family, setting=setting, **r, **errors(r, ref)))
        if coarse and rate in a.resolution_rates:  # against the finest r̄, default Δt
            res = {sample.mean_radius: runs["dt", "0.15"]}
            res.update({rad: run(smp, rate) for rad, smp in coarse.items()})
            finest = res[min(res)]
            for rad, r in sorted(res.items(), reverse=True):
                rows.append(dict(rate=rate, family="resolution", setting=f"{rad:.3g}", **r,
                                 **errors(r, finest)))
        for r in rows:
            if r["rate"] == rate:
                print(f"{rate:7.0e} {r['family']:10} {r['setting']:>12} {r['n_steps']:7d} "
                      f"{r['run_s']:8.2f} {r['uts'] / 1e6:8.2f} {r['modulus'] / 1e9:7.1f} "
                      f"{r['broken']:7.4f} {r['err_uts']:8.1e} {r['err_modulus']:8.1e} "
                      f"{r['err_broken']:8.1e} {r['err_broken_2t']:8.1e}", flush=True)
        front = pareto([r for r in rows if r["rate"] == rate and r["family"] != "resolution"])
        print("  Pareto front (run s, max error): " + ", ".join(
            f"{r['family']} {r['setting']} ({r['run_s']:.2f} s, {r['err_max']:.1e})" for r in front),
            flush=True)
    rows = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    Path(f"{out}.json").write_text(json.dumps(rows, indent=1))
    plot(rows, out)
    print("reproduce: python bench/time_vs_error.py " + " ".join(sys.argv[1:] if argv is None else argv))


def plot(rows, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rates = sorted({r["rate"] for r in rows})
    fig, axes = plt.subplots(1, len(rates), figsize=(4.5 * len(rates), 4), squeeze=False)
    marks = {"dt": "o", "float32": "s", "stride": "^", "resolution": "D"}
    for ax, rate in zip(axes[0], rates):
        sel = [r for r in rows if r["rate"] == rate]
        for fam, m in marks.items():
            fr = [r for r in sel if r["family"] == fam]
            if fr:
                ax.scatter([r["run_s"] for r in fr], [max(r["err_max"], 1e-7) for r in fr],
                           marker=m, label=fam)
                for r in fr:
                    ax.annotate(r["setting"], (r["run_s"], max(r["err_max"], 1e-7)), fontsize=7)
        front = pareto([r for r in sel if r["family"] != "resolution"])
        ax.plot([r["run_s"] for r in front], [max(r["err_max"], 1e-7) for r in front], "k--", lw=0.8)
        ax.set(xscale="log", yscale="log", xlabel="run time [s]", ylabel="max rel. error",
               title=f"{rate:.0e} 1/s")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{out}.png", dpi=110)


if __name__ == "__main__":
    main()
