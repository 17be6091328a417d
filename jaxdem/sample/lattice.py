"""Regular lattices of equal DEs in contact, nearest neighbours bonded: the triangular
lattice of disks (2D), and the simple cubic and face-centred cubic blocks of spheres (3D).

The 3D blocks are open (not periodic): every sphere is bonded to its nearest neighbours
that exist in the block (6 inside a simple cubic block, 12 inside an fcc one; fewer on
faces, edges and corners). Their `length` is the extent of the spheres,
max(x0 + r) − min(x0 − r) per axis, with the lower corner at the origin, and
ρ_DE = ρ V / V_DE_tot (eq. 9) with V = L_x L_y L_z, so a block has density ρ exactly.
Closed forms they test (simple cubic, spacing a = 2r, beams of section A, inertia I):
C11 = E_B A / a², C12 = 0, C44 = 6 E_B I / a⁴.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from jaxdem import defaults
from jaxdem.sample.base import Sample, SampleError, de_density_for

DEFAULT_DENSITY = defaults.DENSITY  # ρ of the dense material, Table 1 [kg/m³]


def triangular_lattice(nx: int, ny: int, radius: float = 3.3e-9,
                       density: float = DEFAULT_DENSITY) -> Sample:
    """`nx` disks per row, `ny` rows (odd rows shifted by one radius), bonded at contact.

    radius: disk radius [m]; density: macroscopic density of the material [kg/m³], from
    which ρ_DE = ρ V / V_DE_tot (eq. 9) with V = 2r · L_x · L_y.
    """
    if int(nx) < 1 or int(ny) < 1 or int(nx) * int(ny) < 2:
        raise SampleError(f"a lattice needs at least two disks, got nx={nx}, ny={ny}")
    if not np.isfinite(radius) or radius <= 0:
        raise SampleError(f"radius must be positive, got {radius!r}")
    if not np.isfinite(density) or density <= 0:
        raise SampleError(f"density must be positive, got {density!r}")
    i, k = np.meshgrid(np.arange(nx), np.arange(ny))
    x = 2.0 * radius * i + radius * (k % 2)
    y = np.sqrt(3.0) * radius * k
    pos = np.stack([x.ravel(), y.ravel()], axis=1)
    rad = np.full(pos.shape[0], float(radius))
    pairs = np.array(sorted(cKDTree(pos).query_pairs(2.0 * radius * (1 + 1e-6))), dtype=np.int64)
    length = (pos + radius).max(0) - (pos - radius).min(0)
    pos = pos - (pos - radius).min(0)  # box corner at the origin
    thickness = 2.0 * radius
    return Sample(position=pos, radius=rad, pairs=pairs.reshape(-1, 2), length=length,
                  thickness=thickness, material_density=float(density),
                  de_density=de_density_for(density, pos, rad, length, thickness))


def _check_block(counts, radius, density, minimum=1):
    for name, v in zip(("nx", "ny", "nz"), counts):
        try:
            ok = int(v) == v and int(v) >= minimum
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise SampleError(f"{name} must be an integer >= {minimum}, got {v!r}")
    if not np.isfinite(radius) or radius <= 0:
        raise SampleError(f"radius must be positive, got {radius!r}")
    if not np.isfinite(density) or density <= 0:
        raise SampleError(f"density must be positive, got {density!r}")
    return [int(v) for v in counts]


def _block(pos, radius, density) -> Sample:
    """Sample of equal spheres at `pos` [m], bonded at contact (distance 2r), corner at 0."""
    rad = np.full(pos.shape[0], float(radius))
    pairs = cKDTree(pos).query_pairs(2.0 * radius * (1 + 1e-6), output_type="ndarray").reshape(-1, 2)
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(np.int64)
    length = (pos + radius).max(0) - (pos - radius).min(0)
    pos = pos - (pos - radius).min(0)  # box corner at the origin
    return Sample(position=pos, radius=rad, pairs=pairs, length=length, thickness=None,
                  material_density=float(density), mean_radius=float(radius),
                  de_density=de_density_for(density, pos, rad, length))


def cubic_lattice(nx: int, ny: int, nz: int, radius: float = 3.3e-9,
                  density: float = DEFAULT_DENSITY) -> Sample:
    """Simple cubic block of nx × ny × nz spheres (spacing a = 2r), bonded to their 6
    nearest neighbours (fewer on the faces).

    radius: sphere radius [m]; density: macroscopic density of the material [kg/m³]
    (V = L_x L_y L_z = (2r)³ nx ny nz, exactly the bulk volume per sphere, a³).
    """
    nx, ny, nz = _check_block((nx, ny, nz), radius, density)
    if nx * ny * nz < 2:
        raise SampleError(f"a lattice needs at least two spheres, got nx={nx}, ny={ny}, nz={nz}")
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), axis=-1)
    g = g.transpose(2, 1, 0, 3).reshape(-1, 3)  # x fastest, then y, then z
    return _block(2.0 * radius * g.astype(np.float64), radius, density)


def fcc_lattice(nx: int, ny: int, nz: int, radius: float = 3.3e-9,
                density: float = DEFAULT_DENSITY) -> Sample:
    """Face-centred cubic block of nx × ny × nz cubic cells (cell side a = 2√2 r, nearest
    distance 2r), closed on every face (all corner and face-centre sites of the cells), each
    sphere bonded to its 12 nearest neighbours (fewer on the surface).

    Sites: (a/2)(i, j, k), 0 ≤ i ≤ 2nx, 0 ≤ j ≤ 2ny, 0 ≤ k ≤ 2nz, i + j + k even;
    (nx+1)(ny+1)(nz+1) + nx ny (nz+1) + nx (ny+1) nz + (nx+1) ny nz spheres.
    radius [m]; density [kg/m³] (V: the extent of the spheres, a nx + 2r per axis).
    """
    nx, ny, nz = _check_block((nx, ny, nz), radius, density)
    g = np.stack(np.meshgrid(np.arange(2 * nx + 1), np.arange(2 * ny + 1), np.arange(2 * nz + 1),
                             indexing="ij"), axis=-1)
    g = g.transpose(2, 1, 0, 3).reshape(-1, 3)
    g = g[g.sum(1) % 2 == 0]
    half = np.sqrt(2.0) * radius  # a / 2
    return _block(half * g.astype(np.float64), radius, density)


def chain(n: int, radius: float = 3.3e-9, density: float = DEFAULT_DENSITY) -> Sample:
    """`n` disks in a straight line along x, each bonded to the next (beam tests)."""
    return triangular_lattice(n, 1, radius, density)
