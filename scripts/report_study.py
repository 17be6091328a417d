"""Numbers and figures of docs/reproduction.md from the study-resolution sweep files.

Reads OUT/{vh,vl,v0,samples,rho,young,length}.h5 (scripts/paper_study.py), prints one
JSON object with every number the reproduction table quotes, and draws the figures
(docs/figures/repro_*.png unless --fig-dir says otherwise).

    python scripts/report_study.py [--out-dir out/study] [--fig-dir docs/figures]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from jaxdem.tensile import analysis
from jaxdem.tensile.kimberley import fit_kimberley
from jaxdem.tensile.sweeps import read_sweep
from jaxdem.viz import run as plot_run


def _rows(data):
    out = []
    for r in data["runs"]:
        a = r["attrs"]
        h = r["history"]
        k = int(np.argmax(h["stress"]))
        out.append(dict(label=a.get("label"), rate=float(a["strain_rate"]), uts=float(a["uts"]),
                        rate_at_uts=float(a["strain_rate_at_uts"]),
                        modulus=analysis.window_modulus(h),
                        static_young=float(a["static_young"]),
                        density=float(a.get("density_material", np.nan)),
                        void_fraction=float(a.get("void_fraction", np.nan)),
                        broken_at_uts=float(a["broken_at_uts"]),
                        broken_at_null=float(a["broken_at_null"]),
                        fragments=int(a["fragments"]),
                        balance_dev=float(a["balance_max_deviation"]),
                        balance_at_uts=float(h["stress_min"][k] / h["stress_max"][k]),
                        n_particles=int(a["n_particles"]), n_steps=int(a["n_steps"]),
                        wall_time_s=float(a["wall_time_s"]), stop=str(a["stop_reason"])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default="out/study")
    ap.add_argument("--fig-dir", default="docs/figures")
    args = ap.parse_args(argv)
    d, figs = Path(args.out_dir), Path(args.fig_dir)
    figs.mkdir(parents=True, exist_ok=True)
    rep, data = {}, {}
    for job in ("vh", "vl", "v0", "samples", "rho", "young", "length"):
        p = d / f"{job}.h5"
        if p.exists():
            data[job] = read_sweep(p)
            rep[job] = _rows(data[job])
    if "vh" in rep:
        vh = rep["vh"]
        f = fit_kimberley([r["rate"] for r in vh], [r["uts"] for r in vh])
        rep["vh_fit"] = f.as_dict()
        runs = data["vh"]["runs"]
        plot_run.save(plot_run.stress_strain(runs), figs / "repro_fig7c_vh.png")
        plot_run.save(plot_run.broken_strain(runs), figs / "repro_fig9a_broken.png")
        rows = [dict(strain_rate=r["rate"], uts=r["uts"], protocol="VH") for r in vh]
        for job, name in (("vl", "VL"), ("v0", "V0")):
            rows += [dict(strain_rate=r["rate_at_uts"] if job == "v0" else r["rate"], uts=r["uts"],
                          protocol=name) for r in rep.get(job, [])]
        plot_run.save(plot_run.uts_rate(rows, {"vh": rep["vh_fit"]}), figs / "repro_fig8_uts_rate.png")
        from jaxdem import io
        from jaxdem.io import read_sample
        sample = read_sample(d / "porous_0.h5")
        plt = plot_run.pyplot()
        for k in (0, 2):  # 1e5 and 1e7, as Fig. 10
            snaps = [s for s in runs[k]["snapshots"] if "virial" in s or "virial_xx" in s]
            snaps = [snaps[i] for i in sorted({0, len(snaps) // 3, 2 * len(snaps) // 3, len(snaps) - 1})]
            fig, axes = plt.subplots(1, len(snaps), figsize=(3.4 * len(snaps), 3.4), squeeze=False)
            vmax = max(float(np.nanpercentile(np.abs(io.axial_virial(s, 0)), 98)) for s in snaps)
            for s, a in zip(snaps, axes[0]):
                plot_run.field(sample, s, a, vmax=vmax)
            plot_run.save(fig, figs / f"repro_fig10_{vh[k]['rate']:.0e}.png")
    if "vl" in rep:
        plot_run.save(plot_run.stress_strain(data["vl"]["runs"]), figs / "repro_fig7b_vl.png")
    if "samples" in rep:
        s = rep["samples"]
        fv = np.array([r["void_fraction"] for r in s if r["rate"] == s[0]["rate"]])
        rep["samples_stats"] = {f"{rate:.0e}": dict(mean=float(np.mean(u)), std=float(np.std(u, ddof=1)), n=len(u))
                                for rate in sorted({r["rate"] for r in s})
                                for u in [[r["uts"] for r in s if r["rate"] == rate]]}
        rep["samples_void"] = dict(mean=float(fv.mean()), std=float(fv.std(ddof=1)))
        rows = [dict(strain_rate=r["rate"], uts=r["uts"], protocol="VH, 10 samples") for r in s]
        plot_run.save(plot_run.uts_rate(rows), figs / "repro_fig13_samples.png")
    if "vh" in rep and ("rho" in rep or "young" in rep):
        ref = [r for r in rep["vh"] if r["rate"] >= 1e6]
        allr = ref + rep.get("rho", []) + rep.get("young", [])
        kw = dict(density=[r["density"] for r in allr], young=[r["static_young"] for r in allr],
                  ref_density=ref[0]["density"], ref_young=ref[0]["static_young"])
        f = fit_kimberley([r["rate"] for r in allr], [r["uts"] for r in allr], **kw)
        raw = fit_kimberley([r["rate"] for r in allr], [r["uts"] for r in allr])
        rep["collapse"] = dict(fit=f.as_dict(), rms_raw=raw.rms_rel)
        rows = [dict(strain_rate=r["rate"], uts=r["uts"], density=r["density"],
                     static_young=r["static_young"]) for r in allr]
        plot_run.save(plot_run.collapse(rows, f), figs / "repro_fig15_collapse.png")
    print(json.dumps(rep, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
