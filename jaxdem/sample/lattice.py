"""Regular triangular lattice of equal disks in contact, nearest neighbours bonded."""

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


def chain(n: int, radius: float = 3.3e-9, density: float = DEFAULT_DENSITY) -> Sample:
    """`n` disks in a straight line along x, each bonded to the next (beam tests)."""
    return triangular_lattice(n, 1, radius, density)
