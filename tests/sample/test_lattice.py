"""3D lattice blocks: neighbour counts, bond lengths, sizes, density; bad input refused."""

import numpy as np
import pytest

from jaxdem.sample import SampleError, bond_lengths, cubic_lattice, fcc_lattice

R = 3.3e-9


def _degree(s):
    return np.bincount(s.pairs.ravel(), minlength=s.n_particles)


def test_cubic_block():
    nx, ny, nz = 4, 3, 5
    s = cubic_lattice(nx, ny, nz, R)
    assert s.dim == 3 and s.n_particles == nx * ny * nz and s.thickness is None and s.mean_radius == R
    assert s.n_bonds == (nx - 1) * ny * nz + nx * (ny - 1) * nz + nx * ny * (nz - 1)
    np.testing.assert_allclose(bond_lengths(s), 2 * R, rtol=1e-14)
    deg = _degree(s)
    g = np.round(s.position / (2 * R) - 0.5).astype(int)
    inner = np.all((g > 0) & (g < [nx - 1, ny - 1, nz - 1]), axis=1)
    assert inner.sum() == (nx - 2) * (ny - 2) * (nz - 2) and np.all(deg[inner] == 6)
    assert deg.max() == 6 and deg.min() == 3  # corners
    # bonds are along the axes only: every bond vector has exactly one non-zero component
    d = np.abs(np.diff(s.position[s.pairs], axis=1)[:, 0])
    assert np.all((d > 1e-3 * R).sum(1) == 1)
    np.testing.assert_allclose(s.length, 2 * R * np.array([nx, ny, nz]), rtol=1e-14)
    assert s.volume == pytest.approx((2 * R) ** 3 * nx * ny * nz, rel=1e-13)  # a³ per sphere, exactly
    assert s.density == pytest.approx(6060.0, rel=1e-12)
    assert np.all(s.position - R >= -1e-20)


def test_fcc_block():
    nx, ny, nz = 3, 2, 4
    s = fcc_lattice(nx, ny, nz, R)
    n = (nx + 1) * (ny + 1) * (nz + 1) + nx * ny * (nz + 1) + nx * (ny + 1) * nz + (nx + 1) * ny * nz
    assert s.n_particles == n
    np.testing.assert_allclose(bond_lengths(s), 2 * R, rtol=1e-14)
    deg = _degree(s)
    assert deg.max() == 12
    a = 2 * np.sqrt(2) * R
    g = np.round((s.position - R) / (a / 2)).astype(int)  # half-cell grid indices
    inner = np.all((g > 0) & (g < 2 * np.array([nx, ny, nz])), axis=1)
    assert inner.any() and np.all(deg[inner] == 12)
    assert np.all(g.sum(1) % 2 == 0)
    # the next neighbours (distance a = 2√2 r) are not bonded
    d = np.linalg.norm(np.diff(s.position[s.pairs], axis=1)[:, 0], axis=1)
    assert d.max() < 1.01 * 2 * R
    np.testing.assert_allclose(s.length, a * np.array([nx, ny, nz]) + 2 * R, rtol=1e-14)
    assert s.density == pytest.approx(6060.0, rel=1e-12)


@pytest.mark.parametrize("f", [cubic_lattice, fcc_lattice])
@pytest.mark.parametrize("args, kwargs, match", [
    ((0, 2, 2), {}, "nx must be an integer >= 1"),
    ((2, 1.5, 2), {}, "ny must be an integer"),
    ((2, 2, 2), dict(radius=-1e-9), "radius must be positive"),
    ((2, 2, 2), dict(density=0.0), "density must be positive"),
])
def test_bad_input(f, args, kwargs, match):
    with pytest.raises(SampleError, match=match):
        f(*args, **kwargs)


def test_cubic_needs_two_spheres():
    with pytest.raises(SampleError, match="two spheres"):
        cubic_lattice(1, 1, 1)
