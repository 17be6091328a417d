"""Figures of samples (matplotlib): DEs as disks, beams as lines, pores as outlines.

Collections (one EllipseCollection for the disks, one LineCollection for the beams) keep
a 26 000-DE, 80 000-beam sample to about a second, as in longchamp2025 Figs. 1–2
(DE blue, beams orange). Broken beams (a `bond_alive` mask, and bonds with s_b = 0, the
sample's pre-existing cracks) are drawn in red, as the study's Fig. 22.

A 3D sample is drawn in the plane normal to `axis` (default z: the x–y plane) as a slice,
the DEs whose centre lies in a slab of width `width` (default 2 r̄) around `at` (default the
middle of the box) with the beams joining two of them, or with `projection=True` as a
projection of every DE and beam. Pores are drawn as their cross-section by the plane
`at` (their outline in a projection).
"""

from __future__ import annotations

import numpy as np

DE_COLOR = "tab:blue"
BEAM_COLOR = "tab:orange"
CRACK_COLOR = "tab:red"
PORE_COLOR = "0.25"
AXES = "xyz"


def _plane(sample, axis, at, width, projection):
    """(in-plane axes, DE mask, slab description) of the view of a 3D sample."""
    if isinstance(axis, str):
        if axis not in AXES:
            raise ValueError(f"unknown axis {axis!r}; choose x, y or z")
        axis = AXES.index(axis)
    axis = int(axis)
    if not 0 <= axis < 3:
        raise ValueError(f"axis must be x, y, z (or 0, 1, 2), got {axis!r}")
    plane = [a for a in range(3) if a != axis]
    if projection:
        return plane, axis, np.ones(sample.n_particles, bool), f"projection along {AXES[axis]}"
    lo = float((sample.position[:, axis] - sample.radius).min())
    hi = float((sample.position[:, axis] + sample.radius).max())
    at = 0.5 * (lo + hi) if at is None else float(at)
    width = 2.0 * sample.mean_radius if width is None else float(width)
    if not np.isfinite(width) or width <= 0:
        raise ValueError(f"slab width must be positive, got {width!r} m")
    if not lo <= at <= hi:
        raise ValueError(f"slab position {AXES[axis]} = {at:g} m is outside the sample [{lo:g}, {hi:g}] m")
    mask = np.abs(sample.position[:, axis] - at) <= 0.5 * width
    return plane, axis, mask, (at, width)


def plot_sample(sample, ax=None, *, beams=True, pores=True, de_color=DE_COLOR, beam_color=BEAM_COLOR,
                beam_width=None, units=1e-6, title=None, bond_alive=None, crack_color=CRACK_COLOR,
                axis="z", at=None, width=None, projection=False):
    """Draw `sample` on `ax` (a new figure when None); returns the axes.

    beams/pores: draw them; beam_width: line width [pt] (default: scaled to the DE size);
    units: length unit of the axes [m] (1e-6: µm); bond_alive: (M,) mask of intact bonds
    (None: all intact but those with s_b = 0); broken ones are drawn in `crack_color`.
    3D only: axis: the view's normal ("x", "y" or "z"); at: slab centre along it [m]
    (None: the middle of the sample); width: slab width [m] (None: 2 r̄); projection:
    every DE and beam instead of a slab.
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.patches import Circle, Rectangle

    alive = np.ones(sample.n_bonds, bool) if bond_alive is None else np.asarray(bond_alive, bool)
    if alive.shape != (sample.n_bonds,):
        raise ValueError(f"bond_alive must have shape ({sample.n_bonds},), got {alive.shape}")
    alive = alive & sample.intact_bonds()  # s_b = 0: a crack from the start
    if sample.dim == 3:
        plane, normal, shown, slab = _plane(sample, axis, at, width, projection)
    else:
        plane, normal, shown, slab = [0, 1], None, np.ones(sample.n_particles, bool), None
    box = sample.length[plane] / units
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 8 * box[1] / box[0]))
    x = sample.position[:, plane] / units
    d = 2.0 * sample.radius / units
    ax.add_collection(EllipseCollection(d[shown], d[shown], np.zeros(int(shown.sum())), units="xy",
                                        offsets=x[shown], offset_transform=ax.transData, facecolors=de_color,
                                        edgecolors="none", alpha=0.55, zorder=1))
    if beams and sample.n_bonds:
        if beam_width is None:  # half the beam diameter (0.3 d) at the figure scale: DEs stay visible
            width_pts = ax.get_figure().get_size_inches()[0] * 72
            beam_width = max(0.05, 0.15 * float(np.mean(d)) / box[0] * width_pts)
        drawn = shown[sample.pairs[:, 0]] & shown[sample.pairs[:, 1]]
        for sel, color, lw in ((drawn & alive, beam_color, beam_width),
                               (drawn & ~alive, crack_color, 2.0 * beam_width)):
            if sel.any():
                ax.add_collection(LineCollection(x[sample.pairs[sel]], colors=color, linewidths=lw, zorder=2))
    if pores and sample.pore_center is not None:
        for c, r in zip(sample.pore_center, sample.pore_radius):
            if normal is not None and slab is not None and not isinstance(slab, str):
                h = abs(c[normal] - slab[0])
                if h >= r:
                    continue
                r = np.sqrt(r * r - h * h)  # the pore's section by the plane at `at`
            ax.add_patch(Circle(c[plane] / units, r / units, fill=False, ec=PORE_COLOR, lw=0.6, ls="--",
                                zorder=3))
    ax.add_patch(Rectangle((0, 0), *box, fill=False, ec="0.5", lw=0.5, zorder=0))
    r_max = sample.radius.max() / units
    lo, hi = x.min(0) - r_max, x.max(0) + r_max
    ax.set_xlim(min(lo[0], 0), max(hi[0], box[0]))
    ax.set_ylim(min(lo[1], 0), max(hi[1], box[1]))
    ax.set_aspect("equal")
    unit = {1e-6: "µm", 1e-9: "nm", 1.0: "m"}.get(units, f"{units:g} m")
    ax.set_xlabel(f"{AXES[plane[0]]} [{unit}]")
    ax.set_ylabel(f"{AXES[plane[1]]} [{unit}]")
    if title is None:
        f = sample.void_fraction()
        title = (f"{sample.n_particles} DE, {sample.n_bonds} beams ({sample.bonds_per_de():.2f}/DE)"
                 + (f", f = {100 * f:.2f} %" if f > 1e-9 else "")
                 + (f", {int((~alive).sum())} broken" if (~alive).any() else ""))
        if isinstance(slab, str):
            title += f"\n{slab}"
        elif slab is not None:
            title += (f"\nslice {AXES[normal]} = {slab[0] / units:.4g} ± {0.5 * slab[1] / units:.3g} {unit}: "
                      f"{int(shown.sum())} DE")
    ax.set_title(title)
    return ax
