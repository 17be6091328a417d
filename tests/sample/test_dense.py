"""Dense random packings: targets reached, radii, bonding rule, determinism, bad input."""

import filecmp

import numpy as np
import pytest
from scipy.spatial import cKDTree

from jaxdem.io import read_sample, write_sample
from jaxdem.sample.base import SampleError
from jaxdem.sample.dense import dense, dense_with_report

R = 3.3e-9  # mean DE radius of the study [m]


@pytest.fixture(scope="module")
def packed():
    return dense_with_report(0.2e-6, R, seed=0)


def _contacts(s, periodic=True):
    """Mean contact number recomputed from the sample alone (periodic box)."""
    tree = cKDTree(s.position, boxsize=s.length if periodic else None)
    p = tree.query_pairs(2 * s.radius.max(), output_type="ndarray")
    d = s.position[p[:, 1]] - s.position[p[:, 0]]
    d -= s.length * np.round(d / s.length)
    return 2.0 * np.count_nonzero(np.linalg.norm(d, axis=1) < s.radius[p].sum(1)) / s.n_particles


def test_targets_reached(packed):
    s, rep = packed
    assert abs(rep["contacts"] - 4.5) <= 0.05
    assert abs(_contacts(s) - 4.5) <= 0.05
    assert abs(s.bonds_per_de() - 6.1) <= 0.05
    assert rep["contacts_no_rattlers"] >= rep["contacts"]
    assert 0.80 < rep["packing_fraction"] < 0.92


def test_radii_box_and_density(packed):
    s, _ = packed
    assert np.all(s.radius >= (1 - 0.125) * R * (1 - 1e-12))
    assert np.all(s.radius <= (1 + 0.125) * R * (1 + 1e-12))
    assert s.radius.std() > 0.06 * R  # really polydisperse (uniform: s/sqrt(3) = 0.072)
    assert s.radius.mean() == pytest.approx(R, rel=1e-4)
    assert s.thickness == 2 * R
    np.testing.assert_array_equal(s.length, [0.2e-6, 0.2e-6])
    assert np.all((s.position >= 0) & (s.position < s.length))
    assert s.density == pytest.approx(6060.0, rel=1e-12)  # eq. 9
    assert s.void_fraction() == pytest.approx(0.0, abs=1e-12)


def test_every_de_bonded_and_distance_rule(packed):
    s, rep = packed
    assert np.all(np.bincount(s.pairs.ravel(), minlength=s.n_particles) > 0)
    q_bond = np.linalg.norm(np.diff(s.position[s.pairs], axis=1)[:, 0], axis=1) / s.radius[s.pairs].sum(1)
    q_star = rep["bond_ratio"]
    assert q_bond.max() == pytest.approx(q_star, rel=1e-12) and q_star >= 1.0
    # every other pair of the open cell is farther apart than q* (r_i + r_j)
    p = cKDTree(s.position).query_pairs(2 * s.radius.max() * q_star, output_type="ndarray")
    q = np.linalg.norm(np.diff(s.position[p], axis=1)[:, 0], axis=1) / s.radius[p].sum(1)
    bonded = set(map(tuple, s.pairs.tolist()))
    assert all(tuple(sorted(pq)) in bonded for pq in p[q <= q_star * (1 - 1e-12)].tolist())


def test_other_targets_and_rectangular_box():
    s, rep = dense_with_report([0.2e-6, 0.12e-6], R, contacts=4.3, bonds_per_de=6.3, seed=3)
    np.testing.assert_array_equal(s.length, [0.2e-6, 0.12e-6])
    assert abs(rep["contacts"] - 4.3) <= 0.05
    assert abs(s.bonds_per_de() - 6.3) <= 0.05


def test_periodic_cell(packed):
    s, rep = dense_with_report(0.2e-6, R, seed=0, periodic=True)
    assert abs(rep["bonds_per_de"] - 6.1) <= 0.05  # over the periodic material
    assert rep["cell_bonds_per_de"] == pytest.approx(s.bonds_per_de())
    assert s.bonds_per_de() < rep["bonds_per_de"]  # the cell leaves out its wrap-around bonds
    # same packing as the open cell with the same seed; only the bonding differs
    np.testing.assert_array_equal(s.position[:10], packed[0].position[:10])


def test_same_seed_identical_file(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    write_sample(dense(0.15e-6, R, seed=7), a)
    write_sample(dense(0.15e-6, R, seed=7), b)
    assert filecmp.cmp(a, b, shallow=False)
    s = read_sample(a)
    assert s.n_particles > 300


def test_seeds_differ_but_statistically_equivalent(packed):
    s0, r0 = packed
    s1, r1 = dense_with_report(0.2e-6, R, seed=1)
    assert not np.array_equal(s0.position[:20], s1.position[:20])
    assert abs(r0["contacts"] - r1["contacts"]) <= 0.1
    assert abs(r0["packing_fraction"] - r1["packing_fraction"]) <= 0.01
    assert abs(s0.n_particles - s1.n_particles) <= 0.03 * s0.n_particles
    assert abs(s0.bonds_per_de() - s1.bonds_per_de()) <= 0.05


@pytest.mark.parametrize("kwargs, match", [
    (dict(length=-1e-6), "length must be positive"),
    (dict(mean_radius=-3e-9), "mean_radius must be positive"),
    (dict(length=30e-9), "at least 10 mean DE diameters"),
    (dict(radius_spread=0.8), "radius_spread"),
    (dict(contacts=3.0), "contacts must be within"),
    (dict(contacts=4.5, bonds_per_de=4.0), "bonds_per_de must be within"),
    (dict(density=0.0), "density must be positive"),
])
def test_bad_arguments(kwargs, match):
    args = dict(length=0.2e-6, mean_radius=R) | kwargs
    with pytest.raises(SampleError, match=match):
        dense(**args)
