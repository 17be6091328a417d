"""The picture of docs/paraview.md: a tensile run of the embedded dense sample written as a
VTKHDF time series, read back with VTK and drawn off-screen with pyvista.

    python scripts/paraview_figure.py [--out docs/figures/paraview_dense.png] [--keep DIR]

Runs `jaxdem tensile --snapshots 8 --vtk` (linear protocol, 1e7 1/s, ≈ 2 300 DE, a few
seconds), then draws three steps of the .vtkhdf file: the one nearest the UTS, one during
the fracture and the final state, intact beams coloured by σ_eq/σ_B^f, DEs by fragment id
(the nine largest; the rest grey), displacements ×10.
Needs `pip install pyvista` (not a jaxdem dependency; it brings the vtk wheel, which
renders off-screen without a display through EGL/OSMesa).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyvista as pv
import vtk
from PIL import Image

from jaxdem import defaults

MAGNIFY = 10.0


def steps_of(path):
    r = vtk.vtkHDFReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    out = []
    for k in range(r.GetNumberOfSteps()):
        r.SetStep(k)
        r.Update()
        g = pv.wrap(r.GetOutput()).copy()
        out.append(g)
    return out


def draw(path, png, strength):
    steps = steps_of(path)
    stress = np.array([float(g.field_data["stress"][0]) for g in steps])
    k_uts = int(np.argmax(stress))
    last = len(steps) - 1
    picks = sorted({k_uts, (k_uts + 2 * last) // 3, last})
    pv.OFF_SCREEN = True
    pl = pv.Plotter(shape=(2, len(picks)), off_screen=True,
                    window_size=(440 * len(picks), 880), border=False)
    colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
               "#e377c2", "#17becf", "#bcbd22", "#b0b0b0"]
    for col, k in enumerate(picks):
        g = steps[k]
        x0 = g.points - g.point_data["displacement"]
        g.points = x0 + MAGNIFY * g.point_data["displacement"]
        g.cell_data["sigma_ratio"] = g.cell_data["sigma_eq"] / strength
        t = float(g.field_data["time"][0])
        eps = float(g.field_data["strain"][0])
        broken = 100 * (1 - g.cell_data["alive"].mean())
        nfrag = int(g.point_data["fragment_id"].max()) + 1
        # top: the intact beams, coloured by sigma_eq / strength
        pl.subplot(0, col)
        beams = g.threshold(0.5, scalars="alive", preference="cell")
        if beams.n_cells:
            pl.add_mesh(beams, scalars="sigma_ratio", cmap="inferno", clim=(0, 1), line_width=1.5,
                        show_scalar_bar=col == len(picks) - 1,
                        scalar_bar_args=dict(title="beams: sigma_eq / strength", vertical=False,
                                             position_x=0.2, position_y=0.02, width=0.6,
                                             color="black"))
        pl.add_text(f"t = {t * 1e9:.3g} ns, strain {eps:.2e}, mean stress {stress[k] / 1e6:.3g} MPa\n"
                    f"broken {broken:.0f} % of the beams", font_size=10, color="black")
        pl.view_xy()
        pl.camera.zoom(1.1)
        # bottom: the DEs, coloured by fragment (the nine largest; the rest grey)
        pl.subplot(1, col)
        cloud = pv.PolyData(g.points)
        fid, size = g.point_data["fragment_id"], g.point_data["fragment_size"]
        cloud.point_data["fragment"] = np.where((fid < 9) & (size >= 10), fid, 9)
        pl.add_mesh(cloud, scalars="fragment", cmap=colours, clim=(-0.5, 9.5), point_size=5.0,
                    render_points_as_spheres=True, show_scalar_bar=False)
        pl.add_text(f"DEs by fragment_id: {nfrag} components", font_size=10, color="black")
        pl.view_xy()
        pl.camera.zoom(1.1)
    pl.set_background("white")
    pl.screenshot(str(png))
    # a 64-colour palette: the figure stays a few hundred kB
    Image.open(png).convert("RGB").quantize(colors=64).save(png, optimize=True)
    return picks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures/paraview_dense.png")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep run.h5 / run.vtkhdf here")
    a = ap.parse_args(argv)
    d = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="jaxdem-vtk-"))
    d.mkdir(parents=True, exist_ok=True)
    run = d / "run.h5"
    subprocess.run([sys.executable, "-m", "jaxdem.cli", "tensile", "--out", str(run),
                    "--protocol", "linear", "--strain-rate", "1e7", "--snapshots", "8",
                    "--vtk", "--quiet"], check=True)
    picks = draw(run.with_suffix(".vtkhdf"), a.out, float(defaults.BEAM_STRENGTH))
    print(f"steps {picks} of {run.with_suffix('.vtkhdf')} -> {a.out}")


if __name__ == "__main__":
    main()
