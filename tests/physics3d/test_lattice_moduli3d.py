"""Elastic constants of the simple cubic and face-centred cubic beam lattices against
their closed forms (beams of axial stiffness E_B A and bending stiffness E_B I).

Homogeneous strain ε (symmetric) imposed on every DE's translation, u = ε x0, with the
DEs' rotations solved for. Both lattices are Bravais lattices (one DE per primitive
cell), so the relaxed field is translation invariant: no internal translation and one
rotation θ shared by all DEs. A bond of direction n and length ℓ then has axial strain
n·εn, chord rotation n × εn, both end rotations θ_⊥ − n × εn relative to the chord and no
twist, so its energy is
    U_b = ½ E_B A ℓ (n·εn)² + (6 E_B I/ℓ) |θ_⊥ − n × εn|².
Σ_n n n ∝ 1 over the bond star makes the θ–ε coupling Σ n × εn = 0 (ε symmetric): the
rotations stay zero, and the energy density W = (1/v) Σ_{half star} U_b (v: volume per
DE) gives, with engineering shear strains (W = ½ Σ C_IJ e_I e_J, Voigt):

- simple cubic (a = 2r = ℓ, v = a³): C11 = E_B A/a², C12 = 0, C44 = 6 E_B I/a⁴;
- fcc (a = cube edge = 2√2 r, ℓ = a/√2, v = a³/4, 12 neighbours):
  C11 = 2√2 E_B A/a² + 48√2 E_B I/a⁴, C12 = √2 E_B A/a² − 24√2 E_B I/a⁴,
  C44 = √2 E_B A/a² + 24√2 E_B I/a⁴
  (central forces alone give C12 = C44, the Cauchy relation; bending breaks it).

The test builds full bond stars of interior DEs from the lattice generators (one fcc
star, two unbonded simple cubic ones), assembles their stiffness with `jaxdem.statics.linear.stiffness`, reduces it to the 6 strains and the 3
shared rotations, eliminates the rotations (Schur complement) and divides by 2v per star
(each bond is shared by two DEs). Tolerance 1e-8 relative to C11, for two radius ratios
(the bending terms are 0.3–7 % of C11 at λ = 0.3, 1–25 % at λ = 0.6).

Uniaxial stress along an axis of a simple cubic block (static tensile solve,
`jaxdem.tensile.static.tensile`): each z-chain of n_z spheres is a series of n_z − 1
beams spanning the extent L_z = n_z a, so E = (E_B A/a²) n_z/(n_z − 1) and ν = 0 exactly.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.engine import forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry
from jaxdem.sample import cubic_lattice, fcc_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import linear as statics
from jaxdem.tensile import static
from jaxdem.units import Units

E_B, NU_B, R = 2865e9, 0.3, 3.3e-9
S2 = np.sqrt(2.0)


def _section(lam):
    rb = lam * R
    return np.pi * rb**2, np.pi * rb**4 / 4


def sc_constants(lam):
    A, I = _section(lam)
    a = 2 * R
    return E_B * A / a**2, 0.0, 6 * E_B * I / a**4


def fcc_constants(lam):
    A, I = _section(lam)
    a = 2 * S2 * R
    ax, b = E_B * A / a**2, E_B * I / a**4
    return 2 * S2 * ax + 48 * S2 * b, S2 * ax - 24 * S2 * b, S2 * ax + 24 * S2 * b


# (block, volume per DE v, bonds per DE z, stars taken, closed form): two simple cubic
# stars, one fcc star — 12 beams each, so the element stiffness compiles once
LATTICES = {"sc": (lambda: cubic_lattice(4, 4, 3, R), (2 * R) ** 3, 6, 2, sc_constants),
            "fcc": (lambda: fcc_lattice(2, 2, 2, R), (2 * S2 * R) ** 3 / 4, 12, 1, fcc_constants)}


def _star(sample, count):
    """`count` interior DEs (the most bonds, nearest the block's centre, no two bonded,
    so that no bond is counted twice), their neighbours and their bonds only: every bond
    direction of the lattice appears `count` times."""
    n = sample.n_particles
    deg = np.bincount(sample.pairs.ravel(), minlength=n)
    dist = np.linalg.norm(sample.position - sample.position.mean(0), axis=1)
    centres = []
    interior = np.flatnonzero(deg == deg.max())
    for c in interior[np.argsort(dist[interior], kind="stable")]:
        bonded = [(min(c, o), max(c, o)) for o in centres]
        if not any(((sample.pairs == b).all(1)).any() for b in bonded):
            centres.append(int(c))
        if len(centres) == count:
            break
    mine = sample.pairs[np.isin(sample.pairs, centres).any(1)]
    nodes, pairs = np.unique(mine, return_inverse=True)
    pairs = np.sort(pairs.reshape(-1, 2), axis=1)
    pos = sample.position[nodes] - sample.position[centres[0]]
    star = Sample(position=pos - pos.min(0) + R, radius=np.full(nodes.size, R), pairs=pairs,
                  length=pos.max(0) - pos.min(0) + 2 * R, thickness=None,
                  de_density=sample.de_density, mean_radius=R)
    return star, pos


def _voigt(k):
    """The strain tensor of a unit Voigt component k (e = [ε11, ε22, ε33, γ23, γ13, γ12])."""
    eps = np.zeros((3, 3))
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
    i, j = pairs[k]
    if i == j:
        eps[i, i] = 1.0
    else:
        eps[i, j] = eps[j, i] = 0.5
    return eps


def _strain_and_rotation_basis(pos):
    """(6N, 9) DOFs of the 6 homogeneous strains (u = ε x) and the 3 shared rotations."""
    n = pos.shape[0]
    B = np.zeros((6 * n, 9))
    for k in range(6):
        B[np.arange(6 * n).reshape(n, 6)[:, :3].ravel(), k] = (pos @ _voigt(k).T).ravel()
    for c in range(3):
        B[6 * np.arange(n) + 3 + c, 6 + c] = 1.0
    return B


@pytest.mark.parametrize("lam", [0.3, 0.6])
@pytest.mark.parametrize("kind", sorted(LATTICES))
def test_lattice_elastic_constants_match_the_closed_forms(kind, lam):
    make, v, z, count, closed = LATTICES[kind]
    star, pos = _star(make(), count)
    assert star.n_bonds == z * count  # interior DEs: their full stars
    K = statics.stiffness(star, E_B, lam, NU_B).toarray()
    B = _strain_and_rotation_basis(pos)
    Kr = B.T @ K @ B
    kee, ket, ktt = Kr[:6, :6], Kr[:6, 6:], Kr[6:, 6:]
    # the rotations do not couple to a symmetric strain: they stay zero
    assert np.abs(ket).max() < 1e-12 * np.abs(kee).max()
    # the stars hold `count` DEs' worth of bonds twice over (a bond is shared by two DEs)
    C = (kee - ket @ np.linalg.solve(ktt, ket.T)) / (2 * count * v)
    c11, c12, c44 = closed(lam)
    expect = np.zeros((6, 6))
    expect[:3, :3] = c12
    expect[np.arange(3), np.arange(3)] = c11
    expect[np.arange(3, 6), np.arange(3, 6)] = c44
    np.testing.assert_allclose(C, expect, rtol=0, atol=1e-8 * c11)


def test_engine_energy_of_a_small_homogeneous_strain_is_the_quadratic_form():
    """The engine's nonlinear strain energy (`strain_energy`) of the fcc star under
    u = ε x0, |ε| ~ 1e-6, equals v ΣC_IJ e_I e_J (twice the energy per DE) to O(ε)."""
    star, pos = _star(LATTICES["fcc"][0](), 1)
    units = Units.for_sample(star.mean_radius, star.de_density)
    geo = make_geometry(star, units)
    coef = coefficients(Params(beam=BeamParams(young=E_B, poisson=NU_B), de_density=star.de_density,
                               dt=1.0), geo, units, jnp.float64)
    e = 1e-6 * np.random.default_rng(1).normal(size=6)
    eps = sum(e[k] * _voigt(k) for k in range(6))
    u = jnp.asarray(pos @ eps.T / units.length)
    rot = jnp.zeros((star.n_particles, 4)).at[:, 0].set(1.0)
    U = float(jax.jit(forces.strain_energy)(u, rot, jnp.ones(star.n_bonds, bool), geo, coef))
    c11, c12, c44 = fcc_constants(0.3)
    w = 0.5 * (c11 * np.sum(e[:3]**2) + 2 * c12 * (e[0] * e[1] + e[0] * e[2] + e[1] * e[2])
               + c44 * np.sum(e[3:]**2))
    np.testing.assert_allclose(U * units.energy, 2 * LATTICES["fcc"][1] * w, rtol=1e-5)


def test_simple_cubic_uniaxial_tension_has_no_lateral_contraction():
    nz = 2
    s = cubic_lattice(2, 2, nz, R)  # 12 beams, as the stars
    res = static.tensile(s, E_B, 0.3, axis="z", poisson=NU_B)
    c11 = sc_constants(0.3)[0]
    np.testing.assert_allclose(res.young, c11 * nz / (nz - 1), rtol=1e-10)
    assert abs(res.poisson) < 1e-10
    assert np.abs(res.displacement[:, :2]).max() < 1e-10 * np.abs(res.displacement[:, 2]).max()
