"""Tile a sample cell into an nx × ny (× nz in 3D) block bonded across the joins.

The copies are placed at offsets (a L_x, b L_y[, c L_z]), with L the cell's box (`length`). Every
bond of the cell is copied, and the joins are bonded by the cell's own distance rule:
a pair (i, j) from two different copies is bonded when q_ij = d_ij / (r_i + r_j) ≤ q*,
q* being the largest q over the cell's bonds (`bond_ratio`): the rule `dense` used to bond
the packing.

For a cell made by `dense(..., periodic=True)` (a doubly periodic packing, pores carved
with `carve_pores(..., periodic=True)`), the block is exactly the periodic material: the
join bonds are the periodic-image bonds the cell leaves out, and they are recovered
exactly unless a carved pore removed the longest bond of the dense cell *and* a join pair
falls between the two (q* is then underestimated by the gap between two neighbouring q
values; this never happened in our tests). For a non-periodic cell (e.g. a lattice, or a
sample whose border DEs were removed) the same rule bonds whatever faces meet at the
seam: a continuous material, but with a seam whose structure differs from the bulk.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from jaxdem.sample.base import Sample, SampleError


def bond_ratio(sample: Sample) -> float:
    """q* = max over bonds of L0 / (r_i + r_j) [-]: the cell's bonding distance rule."""
    p = sample.pairs
    d = np.linalg.norm(sample.position[p[:, 1]] - sample.position[p[:, 0]], axis=1)
    return float(np.max(d / (sample.radius[p[:, 0]] + sample.radius[p[:, 1]])))


def seam_pairs(position, radius, q_star, box, cell=None):
    """Pairs (i < j) with q ≤ q* across the periodic boundary of `box` (minimum image).

    position, radius [m]; box: (dim,) periodic box [m]. With `cell` (same length as
    position: copy index), pairs inside one copy are left out instead. Returns (P, 2).
    """
    x = np.asarray(position)
    tree = cKDTree(np.mod(x, box), boxsize=box) if cell is None else cKDTree(x)
    p = tree.query_pairs(2.0 * radius.max() * q_star * (1 + 1e-9), output_type="ndarray").reshape(-1, 2)
    p = np.sort(p, axis=1)
    d = x[p[:, 1]] - x[p[:, 0]]
    if cell is None:
        crosses = np.any(np.abs(d) >= 0.5 * box, axis=1)
        d = d - box * np.round(d / box)
    else:
        crosses = cell[p[:, 0]] != cell[p[:, 1]]
    q = np.linalg.norm(d, axis=1) / (radius[p[:, 0]] + radius[p[:, 1]])
    p = p[crosses & (q <= q_star * (1 + 1e-12))]
    return p[np.lexsort((p[:, 1], p[:, 0]))]


def replicate(sample: Sample, nx: int, ny: int = 1, nz: int = 1) -> Sample:
    """nx × ny (× nz, 3D) copies of `sample`, bonded across the joins by the cell's distance rule.

    Positions, radii, bonds, pores, orientations and strength factors are tiled at offsets
    (a L_x, b L_y[, c L_z]) [m] (join bonds get s_b = 1); thickness, ρ_DE, ρ and r̄ are kept,
    so density and void fraction are those of the cell.
    """
    for name, v in (("nx", nx), ("ny", ny), ("nz", nz)):
        try:
            ok = int(v) == v and int(v) >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise SampleError(f"{name} must be a positive integer, got {v!r}")
    nx, ny, nz = int(nx), int(ny), int(nz)
    dim = sample.dim
    if dim == 2 and nz != 1:
        raise SampleError(f"nz = {nz}: a 2D sample has no z axis to tile along (nz must be 1)")
    counts = [nx, ny] if dim == 2 else [nx, ny, nz]
    n, L = sample.n_particles, sample.length
    ext = sample.extent()
    if np.any(ext > L * 1.5):
        raise SampleError(f"the sample extends over {ext.tolist()} m, well beyond its box "
                          f"{L.tolist()} m: copies would overlap")
    grid = np.meshgrid(*[np.arange(c) for c in counts], indexing="ij")
    offsets = np.stack([g.ravel() for g in grid], axis=1) * L  # (copies, dim) [m]
    pos = (sample.position[None] + offsets[:, None]).reshape(-1, dim)
    rad = np.tile(sample.radius, len(offsets))
    base = np.arange(len(offsets))[:, None, None] * n
    pairs = (sample.pairs[None] + base).reshape(-1, 2)
    scale = None if sample.strength_scale is None else np.tile(sample.strength_scale, len(offsets))
    if len(offsets) > 1:
        cell = np.repeat(np.arange(len(offsets)), n)
        seam = seam_pairs(pos, rad, bond_ratio(sample), None, cell)
        pairs = np.concatenate([pairs, seam])
        order = np.lexsort((pairs[:, 1], pairs[:, 0]))
        pairs = pairs[order]
        if scale is not None:
            scale = np.concatenate([scale, np.ones(len(seam))])[order]
    pc = pr = None
    if sample.pore_center is not None:
        pc = (sample.pore_center[None] + offsets[:, None]).reshape(-1, dim)
        pr = np.tile(sample.pore_radius, len(offsets))
    orient = None if sample.orientation is None else np.tile(sample.orientation, (len(offsets), 1))
    return Sample(position=pos, radius=rad, pairs=pairs, length=L * counts,
                  thickness=sample.thickness, de_density=sample.de_density,
                  material_density=sample.material_density, pore_center=pc, pore_radius=pr,
                  mean_radius=sample.mean_radius, orientation=orient, strength_scale=scale)
