"""A 3D cantilever chain against Euler–Bernoulli beam theory, through the static solver.

The chain: n equal spheres on a straight line (spacing L0 = 2r), each bonded to the next
(n − 1 beams). Clamping all six DOFs of the first DE and loading the last one makes it
an Euler–Bernoulli cantilever of length L = Σ L0 = (n − 1) 2r with the beam's section
(A = πR_B², I = πR_B⁴/4, J_t = 2I, R_B = λ r̄): the linearised element of the 3D law is
the exact two-node (cubic Hermite) beam element, whose nodal values are exact for end
loads, so the tip responses equal the closed forms to round-off:

- transverse tip force P along t ⊥ e: tip deflection P L³/(3 E_B I) along t, tip rotation
  P L²/(2 E_B I) about e × t (both transverse planes);
- tip torque T about e: tip rotation T L/(G_B J_t), G_B = E_B/(2(1 + ν_B));
- axial tip force P along e: tip displacement P L/(E_B A);
and nothing else moves (no coupling). Tolerance: 1e-10 relative.
"""

import numpy as np
import pytest

from jaxdem.sample import cubic_lattice
from jaxdem.sample.base import Sample
from jaxdem.statics import linear as statics

E_B, NU_B, LAM, R = 2865e9, 0.3, 0.3, 3.3e-9
RB = LAM * R
AREA, INERTIA = np.pi * RB**2, np.pi * RB**4 / 4
G_B, J_T = E_B / (2 * (1 + NU_B)), 2 * INERTIA
N = 13  # spheres (12 beams: the bond count of the lattice stars, one compiled element)
L = (N - 1) * 2 * R  # cantilever length: the sum of the L0
RTOL = 1e-10


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _oblique_chain(direction):
    e = _unit(direction)
    pos = np.arange(N)[:, None] * 2 * R * e[None, :]
    pos = pos - pos.min(0) + R
    pairs = np.stack([np.arange(N - 1), np.arange(1, N)], axis=1)
    return Sample(position=pos, radius=np.full(N, R), pairs=pairs, length=pos.max(0) + R,
                  thickness=None, de_density=6060.0, mean_radius=R)


CHAINS = {"x": (lambda: cubic_lattice(N, 1, 1, R), [1.0, 0.0, 0.0]),
          "oblique": (lambda: _oblique_chain([1.0, 2.0, -2.0]), [1.0, 2.0, -2.0])}


@pytest.fixture(scope="module", params=sorted(CHAINS))
def cantilever(request):
    make, direction = CHAINS[request.param]
    s = make()
    e = _unit(direction)
    order = np.argsort(s.position @ e)  # root first, tip last
    root, tip = int(order[0]), int(order[-1])
    assert np.isclose((s.position[tip] - s.position[root]) @ e, L, rtol=1e-14)
    K = statics.stiffness(s, E_B, LAM, NU_B)
    fixed = np.zeros(6 * s.n_particles, bool)
    fixed[6 * root:6 * root + 6] = True  # clamped: all six DOFs of the first DE

    def tip_response(force=np.zeros(3), torque=np.zeros(3)):
        load = np.zeros(6 * s.n_particles)
        load[6 * tip:6 * tip + 3], load[6 * tip + 3:6 * tip + 6] = force, torque
        q = statics.solve(K, fixed, np.zeros(6 * s.n_particles), load)
        return q[6 * tip:6 * tip + 3], q[6 * tip + 3:6 * tip + 6]

    # two transverse directions: t1 ⊥ e (not a frame axis for the oblique chain), t2 = e × t1
    t1 = _unit(np.cross(e, [0.3, -0.7, 0.2]))
    return e, t1, np.cross(e, t1), tip_response


def test_tip_force_in_both_transverse_planes(cantilever):
    """Tip force P along t: u_tip = P L³/(3 E_B I) t, rotation P L²/(2 E_B I) (e × t)."""
    e, t1, t2, tip_response = cantilever
    P = 1e-9  # [N]
    for t in (t1, t2):
        u, phi = tip_response(force=P * t)
        w, psi = P * L**3 / (3 * E_B * INERTIA), P * L**2 / (2 * E_B * INERTIA)
        np.testing.assert_allclose(u, w * t, rtol=0, atol=RTOL * w)
        np.testing.assert_allclose(phi, psi * np.cross(e, t), rtol=0, atol=RTOL * psi)


def test_tip_torque_twists_by_TL_over_GJ(cantilever):
    """Tip torque T about e: rotation T L/(G_B J_t) about e, no displacement."""
    e, _, _, tip_response = cantilever
    T = 1e-18  # [N m]
    u, phi = tip_response(torque=T * e)
    psi = T * L / (G_B * J_T)
    np.testing.assert_allclose(phi, psi * e, rtol=0, atol=RTOL * psi)
    np.testing.assert_allclose(u, 0.0, rtol=0, atol=RTOL * psi * L)


def test_axial_tip_force_stretches_by_PL_over_EA(cantilever):
    """Axial tip force P along e: u_tip = P L/(E_B A) e, no rotation."""
    e, _, _, tip_response = cantilever
    P = 1e-9
    u, phi = tip_response(force=P * e)
    w = P * L / (E_B * AREA)
    np.testing.assert_allclose(u, w * e, rtol=0, atol=RTOL * w)
    np.testing.assert_allclose(phi, 0.0, rtol=0, atol=RTOL * w / L)


def test_tip_moment_bends_by_ML_over_EI(cantilever):
    """Tip bending moment M about b ⊥ e: rotation M L/(E_B I) about b and deflection
    M L²/(2 E_B I) along b × e (the same beam read through its other load case)."""
    e, t1, _, tip_response = cantilever
    M = 1e-18
    u, phi = tip_response(torque=M * t1)
    psi, w = M * L / (E_B * INERTIA), M * L**2 / (2 * E_B * INERTIA)
    np.testing.assert_allclose(phi, psi * t1, rtol=0, atol=RTOL * psi)
    np.testing.assert_allclose(u, w * np.cross(t1, e), rtol=0, atol=RTOL * w)
