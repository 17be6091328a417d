"""Figures of samples (matplotlib): DEs as disks, beams as lines, pores as outlines.

Collections (one EllipseCollection for the disks, one LineCollection for the beams) keep
a 26 000-DE, 80 000-beam sample to about a second, as in longchamp2025 Figs. 1–2
(DE blue, beams orange).
"""

from __future__ import annotations

import numpy as np

DE_COLOR = "tab:blue"
BEAM_COLOR = "tab:orange"
PORE_COLOR = "0.25"


def plot_sample(sample, ax=None, *, beams=True, pores=True, de_color=DE_COLOR, beam_color=BEAM_COLOR,
                beam_width=None, units=1e-6, title=None):
    """Draw `sample` on `ax` (a new figure when None); returns the axes.

    beams/pores: draw them; beam_width: line width [pt] (default: scaled to the DE size);
    units: length unit of the axes [m] (1e-6: µm).
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.patches import Circle, Rectangle

    if ax is None:
        _, ax = plt.subplots(figsize=(8, 8 * sample.length[1] / sample.length[0]))
    x = sample.position[:, :2] / units
    d = 2.0 * sample.radius / units
    ax.add_collection(EllipseCollection(d, d, np.zeros_like(d), units="xy", offsets=x,
                                        offset_transform=ax.transData, facecolors=de_color,
                                        edgecolors="none", alpha=0.55, zorder=1))
    if beams and sample.n_bonds:
        if beam_width is None:  # half the beam diameter (0.3 d) at the figure scale: DEs stay visible
            width_pts = ax.get_figure().get_size_inches()[0] * 72
            beam_width = max(0.05, 0.15 * float(np.mean(d)) / (sample.length[0] / units) * width_pts)
        seg = x[sample.pairs]  # (M, 2, 2)
        ax.add_collection(LineCollection(seg, colors=beam_color, linewidths=beam_width, zorder=2))
    if pores and sample.pore_center is not None:
        for c, r in zip(sample.pore_center / units, sample.pore_radius / units):
            ax.add_patch(Circle(c, r, fill=False, ec=PORE_COLOR, lw=0.6, ls="--", zorder=3))
    ax.add_patch(Rectangle((0, 0), *(sample.length[:2] / units), fill=False, ec="0.5", lw=0.5, zorder=0))
    r_max = sample.radius.max() / units
    lo, hi = x.min(0) - r_max, x.max(0) + r_max
    ax.set_xlim(min(lo[0], 0), max(hi[0], sample.length[0] / units))
    ax.set_ylim(min(lo[1], 0), max(hi[1], sample.length[1] / units))
    ax.set_aspect("equal")
    unit = {1e-6: "µm", 1e-9: "nm", 1.0: "m"}.get(units, f"{units:g} m")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    if title is None:
        f = sample.void_fraction()
        title = (f"{sample.n_particles} DE, {sample.n_bonds} beams ({sample.bonds_per_de():.2f}/DE)"
                 + (f", f = {100 * f:.2f} %" if f > 1e-9 else ""))
    ax.set_title(title)
    return ax
