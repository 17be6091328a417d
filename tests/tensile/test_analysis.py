"""Fragments on hand-made graphs, breakage and equilibrium numbers, the virial stress."""

import math

import numpy as np
import pytest

from jaxdem.engine.state import BeamParams
from jaxdem.sample import chain, triangular_lattice
from jaxdem.sample.base import faces
from jaxdem.tensile import analysis
from jaxdem.tensile.run import tensile_test


def test_fragments_of_hand_made_graphs():
    # two triangles joined by one bond (2-3), plus an isolated DE 6
    pairs = np.array([[0, 1], [1, 2], [0, 2], [2, 3], [3, 4], [4, 5], [3, 5]])
    alive = np.ones(len(pairs), bool)
    s = analysis.fragment_stats(7, pairs, alive, min_size=2)
    assert (s["fragments"], s["components"], s["loose"]) == (1, 2, 1)
    np.testing.assert_array_equal(s["sizes"], [6])
    alive[3] = False  # cut the joint: two triangles
    s = analysis.fragment_stats(7, pairs, alive, min_size=2)
    assert (s["fragments"], s["components"], s["loose"]) == (2, 3, 1)
    np.testing.assert_array_equal(s["sizes"], [3, 3])
    assert s["largest_fraction"] == pytest.approx(3 / 7)
    # a 10-DE chain cut after DE 3 and after DE 6: sizes 4, 3, 3; min_size filters
    cp = np.stack([np.arange(9), np.arange(1, 10)], axis=1)
    a = np.ones(9, bool)
    a[[3, 6]] = False
    np.testing.assert_array_equal(analysis.fragment_sizes(10, cp, a), [4, 3, 3])
    assert analysis.fragment_stats(10, cp, a, min_size=4)["fragments"] == 1
    assert analysis.fragment_stats(10, cp, np.zeros(9, bool), min_size=1)["loose"] == 10


def test_breakage_at_uts_and_at_vanished_stress():
    t = np.arange(10.0)
    h = dict(time=t, strain=t * 1e-4,
             stress=np.array([0, 1, 2, 3, 2, 1, 0.005, -0.5, 0.3, 0.0]) * 1e7,
             broken_ratio=np.array([0, 0, 0, .01, .02, .03, .04, .05, .05, .05]))
    b = analysis.breakage(h)
    assert b["broken_at_uts"] == 0.01 and b["broken_at_null"] == 0.04
    assert b["time_at_null"] == 6.0 and b["broken_final"] == 0.05
    h2 = dict(h, stress=np.array([0, 1, 2, 3, 2, 1, 1, 1, 1, 1.0]))
    assert math.isnan(analysis.breakage(h2)["broken_at_null"])
    # the sweeps' stop: twice the vanishing time (6) is not reached by t = 9
    assert analysis.vanished_stop(h) is None
    h3 = {k: np.concatenate([v, v[-1:].repeat(3)]) for k, v in h.items()}
    h3["time"] = np.arange(13.0)
    assert analysis.vanished_stop(h3, settle=100) == "vanished"


def test_equilibrium_rate_of_eq5_and_balance_ratio():
    # porous study values: σ_f 68 MPa, L 1 µm, ρ 5365, E 150 GPa, n = 4 -> 6e5 1/s (§5.3.1)
    r = analysis.equilibrium_rate_limit(68e6, 1e-6, 5365.0, 150e9)
    assert r == pytest.approx(68e6 / (4e-6 * math.sqrt(5365 * 150e9)))
    assert 5e5 < r < 7e5
    h = dict(stress_min=np.array([1.0, 2.0, 0.0]), stress_max=np.array([2.0, 2.0, 0.0]))
    r = analysis.balance_ratio(h)
    assert r[0] == 0.5 and r[1] == 1.0 and np.isnan(r[2])


def test_virial_of_one_stretched_bond():
    s = chain(2)
    r = tensile_test(s, strain_rate=1e6, protocol="quasistatic", breaking=False,
                     max_strain=1e-4)
    V = analysis.virial_of_result(r, s)
    u = np.asarray(r.state.u) * r.units.length
    L0 = np.linalg.norm(s.position[1] - s.position[0])
    L = L0 + u[1, 0] - u[0, 0]
    b = BeamParams()
    A = math.pi * (b.radius_ratio * s.mean_radius) ** 2
    N = b.young * A / L0 * (L - L0)
    Vi = 4 / 3 * math.pi * s.radius**3 * s.volume / s.de_volume.sum()
    np.testing.assert_allclose(V[:, 0, 0], L * N / (2 * Vi), rtol=1e-9)  # (1/2V_i) d ⊗ f
    assert np.all(V[:, 0, 0] > 0)  # tension positive


def test_virial_volume_average_tracks_mean_stress():
    s = triangular_lattice(16, 14)
    r = tensile_test(s, strain_rate=1e6, protocol="quasistatic", breaking=False, max_strain=1e-4)
    V = analysis.virial_of_result(r, s)
    w = s.radius**3
    avg = float((V[:, 0, 0] * w).sum() / w.sum())
    # algebra: Σ_i V_i σ_i = Σ_b d ⊗ F_i = −Σ_i x_i ⊗ f_i (f_i the beam force on DE i)
    x = s.position + np.asarray(r.state.u) * r.units.length
    f = np.asarray(r.state.f) * r.units.force
    np.testing.assert_allclose(avg * s.volume, -(x[:, 0] * f[:, 0]).sum(), rtol=1e-8)
    # and only the boundary reactions remain in −Σ x f at equilibrium: σ̄ S0 times the
    # centre-to-centre lever (≈ 0.93 L_x on this short lattice; 5 %: the two-column groups)
    low, high = faces(s, "x")
    lever = s.position[high, 0].mean() - s.position[low, 0].mean()
    s0 = s.thickness * s.extent()[1]
    assert avg == pytest.approx(r.history["stress"][-1] * s0 * lever / s.volume, rel=0.05)
