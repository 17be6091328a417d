"""3D sample figures: a slab holds the DEs near the plane, a projection all; cracks drawn."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxdem import defaults, io  # noqa: E402
from jaxdem.sample import Sample, cubic_lattice, triangular_lattice  # noqa: E402
from jaxdem.viz.sample import plot_sample  # noqa: E402


def _drawn(ax):
    disks = sum(len(c.get_offsets()) for c in ax.collections if type(c).__name__ == "EllipseCollection")
    lines = {tuple(np.round(c.get_colors()[0], 3)): len(c.get_segments())
             for c in ax.collections if type(c).__name__ == "LineCollection"}
    return disks, lines


def test_slice_and_projection():
    s = cubic_lattice(4, 5, 6)  # layers 2r apart along z
    ax = plot_sample(s)  # default: slab of 2 r̄ at the middle → one or two layers of 4 × 5
    disks, lines = _drawn(ax)
    assert disks in (20, 40) and ax.get_xlabel().startswith("x") and ax.get_ylabel().startswith("y")
    plt.close("all")
    ax = plot_sample(s, axis="x", at=float(s.position[0, 0]), width=s.mean_radius)
    disks, lines = _drawn(ax)
    assert disks == 30 and sum(lines.values()) == 4 * 6 + 5 * 5  # the y–z layer's own bonds
    assert ax.get_xlabel().startswith("y") and ax.get_ylabel().startswith("z")
    plt.close("all")
    ax = plot_sample(s, projection=True)
    assert _drawn(ax) == (s.n_particles, {tuple(np.round(matplotlib.colors.to_rgba("tab:orange"), 3)): s.n_bonds})
    plt.close("all")


def test_cracks_in_red_and_bad_slab():
    s = io.read_sample(defaults.sample_path("dense3d"))
    sb = np.ones(s.n_bonds)
    sb[:50] = 0.0
    t = Sample(**{**s.__dict__, "strength_scale": sb})
    ax = plot_sample(t, projection=True)
    _, lines = _drawn(ax)
    assert lines[tuple(np.round(matplotlib.colors.to_rgba("tab:red"), 3))] == 50 and "50 broken" in ax.get_title()
    plt.close("all")
    alive = np.ones(s.n_bonds, bool)
    alive[-7:] = False
    _, lines = _drawn(plot_sample(s, projection=True, bond_alive=alive))
    assert lines[tuple(np.round(matplotlib.colors.to_rgba("tab:red"), 3))] == 7
    plt.close("all")
    with pytest.raises(ValueError, match="outside the sample"):
        plot_sample(s, at=1.0)
    with pytest.raises(ValueError, match="unknown axis"):
        plot_sample(s, axis="w")
    plt.close("all")


def test_2d_figure_unchanged_by_default():
    s = triangular_lattice(6, 5)
    disks, lines = _drawn(plot_sample(s))
    assert disks == s.n_particles and list(lines.values()) == [s.n_bonds]
    plt.close("all")
