"""Replication: exact periodic material across the joins, same modulus as the cell."""

import numpy as np
import pytest

from jaxdem.sample.base import SampleError
from jaxdem.sample.dense import dense_with_report
from jaxdem.sample.lattice import chain, triangular_lattice
from jaxdem.sample.pores import carve_pores
from jaxdem.sample.replicate import bond_ratio, replicate, seam_pairs
from jaxdem.tensile import static

R = 3.3e-9


@pytest.fixture(scope="module")
def cell():
    return dense_with_report(0.3e-6, R, seed=0, periodic=True)


def _periodic_bonds(s):
    """Bonds of the periodic material of box s.length: the sample's plus its wrap-around ones."""
    return np.concatenate([s.pairs, seam_pairs(s.position, s.radius, bond_ratio(s), s.length)])


def test_tiling_counts_and_conserved_densities(cell):
    s, _ = cell
    b = replicate(s, 3, 2)
    assert b.n_particles == 6 * s.n_particles
    np.testing.assert_allclose(b.length, s.length * [3, 2])
    np.testing.assert_allclose(b.position[: s.n_particles], s.position)
    np.testing.assert_allclose(b.position[s.n_particles: 2 * s.n_particles] - [0, s.length[1]], s.position,
                               atol=1e-20)
    assert b.de_density == s.de_density and b.thickness == s.thickness
    assert b.density == pytest.approx(s.density, rel=1e-12)


def test_periodic_cell_replicates_exactly(cell):
    """The block is the periodic material: its bond set, wrap included, is the cell's tiled."""
    s, rep = cell
    per = _periodic_bonds(s)
    assert 2 * len(per) / s.n_particles == pytest.approx(rep["bonds_per_de"], rel=1e-12)
    b = replicate(s, 2, 2)
    per_b = _periodic_bonds(b)
    assert len(per_b) == 4 * len(per)
    # fold block bonds back onto cell indices: every cell bond appears exactly 4 times
    n = s.n_particles
    key = lambda p: np.sort(p % n, axis=1) @ [n, 1]  # noqa: E731
    kb, counts = np.unique(key(per_b), return_counts=True)
    np.testing.assert_array_equal(kb, np.unique(key(per)))
    assert np.all(counts == 4)


def test_join_bonds_follow_the_cell_rule(cell):
    s, rep = cell
    b = replicate(s, 2)
    assert b.n_bonds > 2 * s.n_bonds
    q = np.linalg.norm(np.diff(b.position[b.pairs], axis=1)[:, 0], axis=1) / b.radius[b.pairs].sum(1)
    assert q.max() == pytest.approx(rep["bond_ratio"], rel=1e-12)
    assert np.all(np.bincount(b.pairs.ravel(), minlength=b.n_particles) > 0)


def test_modulus_of_replica_equals_cell(cell):
    s, _ = cell
    e = [static.moduli(replicate(s, n)).young for n in (1, 2, 3)]
    assert e[1] / e[0] == pytest.approx(1.0, abs=0.01)
    # exact joins: the compliance of n cells is n bulk cells + the same two ends,
    # 1/E_n = a + b/n, so (1/E1 − 1/E2) / (1/E2 − 1/E3) = 3
    assert (1 / e[0] - 1 / e[1]) / (1 / e[1] - 1 / e[2]) == pytest.approx(3.0, rel=0.1)


def test_porous_periodic_cell(cell):
    s, _ = cell
    p = carve_pores(s, ((0.03e-6, 0.055), (0.0175e-6, 0.10)), seed=0, periodic=True)
    b = replicate(p, 2)
    assert b.void_fraction() == pytest.approx(p.void_fraction(), rel=1e-12)
    assert len(b.pore_radius) == 2 * len(p.pore_radius)


def test_lattice_rows_join_into_a_chain():
    """A non-periodic cell bonded by the same distance rule: three 10-disk rows make a 30-chain."""
    b, c = replicate(chain(10), 3), chain(30)
    np.testing.assert_allclose(b.position, c.position, rtol=0, atol=1e-18)
    np.testing.assert_array_equal(b.pairs, c.pairs)
    lat = replicate(triangular_lattice(6, 4), 2, 2)
    assert lat.n_particles == 96 and np.all(np.bincount(lat.pairs.ravel()) > 0)


@pytest.mark.parametrize("nx, ny", [(0, 1), (2, -1), (1.5, 1)])
def test_bad_counts(cell, nx, ny):
    with pytest.raises(SampleError, match="positive integer"):
        replicate(cell[0], nx, ny)
