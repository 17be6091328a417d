"""The static tensile test (`jaxdem.tensile.static`): beam theory on a chain, lattice moduli."""

import numpy as np

from jaxdem.sample import chain, triangular_lattice
from jaxdem.tensile import static as statics

E_B, LAM, R = 2865e9, 0.3, 3.3e-9
RB = LAM * R
AREA, INERTIA = np.pi * RB**2, np.pi * RB**4 / 4


def test_chain_tension_modulus():
    """A chain in tension: σ = N/S0 with N = E_B A ε_bond; the DEs are rigid, so the
    bond strain is ε L_x / ((n−1) L0)."""
    n = 6
    s = chain(n, R)
    r = statics.tensile(s, E_B, LAM)
    lx = s.extent()[0]
    n_bond = E_B * AREA * r.strain * lx / ((n - 1) * 2 * R)
    np.testing.assert_allclose(r.young * r.strain, n_bond / (s.thickness * s.extent()[1]), rtol=1e-10)
    np.testing.assert_allclose(r.stress_min, r.stress_max, rtol=1e-10)
    assert r.axis == 0


def test_lattice_moduli_linear_in_beam_young_and_equilibrated():
    s = triangular_lattice(16, 14, R)
    a = statics.moduli(s, E_B, LAM)
    b = statics.moduli(s, 2 * E_B, LAM)
    np.testing.assert_allclose(b.young, 2 * a.young, rtol=1e-10)
    np.testing.assert_allclose(a.stress_min, a.stress_max, rtol=1e-8)
    # a triangular beam lattice: E of order E_B A/(t L0)·2/√3 (axial springs), ν ≈ 1/3
    springs = 2 / np.sqrt(3) * E_B * AREA / (2 * R) / s.thickness
    assert 0.9 * springs < a.young < 1.3 * springs
    assert 0.2 < a.poisson < 0.4
