"""The 2D bond law (`jaxdem.dims.two`), one beam: closed form against the energy, rigid
motions, stiffness; the dimension interface the engine calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.dims import two
from jaxdem.engine.beam import section

E, LAM, RBAR = 2.0, 0.3, 1.0  # internal-unit values: the law is scale free
RB, A, I = (float(x) for x in section(LAM, RBAR))
EA, EI = E * A, E * I


def _config(key, scale=0.05):
    k = jax.random.split(jax.random.PRNGKey(key), 4)
    d0 = jax.random.normal(k[0], (2,)) * 0.3 + jnp.array([2.0, 0.4])
    du = scale * jax.random.normal(k[1], (2,))
    th = 0.2 * jax.random.normal(k[2], (2,))
    return d0, du, jnp.linalg.norm(d0), th[0], th[1]


def test_axial_stiffness_is_EA_over_L0():
    d0 = jnp.array([2.0, 0.0])
    for delta in (1e-8, 1e-4):
        Fj, Mi, Mj, N = two.forces(d0, jnp.array([delta, 0.0]), 2.0, 0.0, 0.0, EA, EI)
        np.testing.assert_allclose(N, EA / 2.0 * delta, rtol=1e-13)
        np.testing.assert_allclose(Fj, [-EA / 2.0 * delta, 0.0], rtol=1e-13, atol=1e-30)
        assert Mi == 0 and Mj == 0


@pytest.mark.parametrize("key", range(5))
def test_forces_are_minus_energy_gradient(key):
    d0, du, L0, ti, tj = _config(key)

    def U(q):  # q = [u_i(2), θ_i, u_j(2), θ_j]
        return two.energy(d0, q[3:5] - q[0:2], L0, q[2], q[5], EA, EI)

    q = jnp.concatenate([jnp.zeros(2), ti[None], du, tj[None]])
    g = jax.grad(U)(q)
    Fj, Mi, Mj, _ = two.forces(d0, du, L0, ti, tj, EA, EI)
    closed = jnp.concatenate([-Fj, -Mi[None], Fj, -Mj[None]])
    np.testing.assert_allclose(closed, -g, rtol=1e-11, atol=1e-14 * float(jnp.abs(g).max()))


@pytest.mark.parametrize("key", range(3))
def test_rigid_motion_gives_no_force(key):
    d0, _, L0, _, _ = _config(key)
    # translation: du = 0 whatever the common displacement
    Fj, Mi, Mj, N = two.forces(d0, jnp.zeros(2), L0, 0.0, 0.0, EA, EI)
    assert float(jnp.abs(Fj).max()) == 0 and Mi == 0 and Mj == 0
    # rigid rotation by α of the chord and both DEs (large angle too)
    for alpha in (1e-3, 0.7, 2.5, 3.5, -4.0, 7.0):  # past ±π: β wraps, φ must not jump
        R = jnp.array([[jnp.cos(alpha), -jnp.sin(alpha)], [jnp.sin(alpha), jnp.cos(alpha)]])
        du = R @ d0 - d0
        Fj, Mi, Mj, N = two.forces(d0, du, L0, alpha, alpha, EA, EI)
        scale = EA  # force scale of a unit strain
        assert float(jnp.abs(Fj).max()) < 1e-12 * scale
        assert abs(float(Mi)) < 1e-12 * scale and abs(float(Mj)) < 1e-12 * scale


def test_moment_balance():
    d0, du, L0, ti, tj = _config(7, scale=0.2)
    Fj, Mi, Mj, _ = two.forces(d0, du, L0, ti, tj, EA, EI)
    d = d0 + du
    torque = d[0] * Fj[1] - d[1] * Fj[0] - Mi - Mj  # about DE i
    assert abs(float(torque)) < 1e-12 * float(jnp.abs(Fj).max() * jnp.linalg.norm(d))


def test_cantilever_end_moment_matches_beam_theory():
    """Clamped i, tip rotation θ_j: M_j = 4EI/L θ, M_i = 2EI/L θ (beam element)."""
    L0 = 2.0
    _, Mi, Mj, _ = two.forces(jnp.array([L0, 0.0]), jnp.zeros(2), L0, 0.0, 1e-6, EA, EI)
    np.testing.assert_allclose(Mj, 4 * EI / L0 * 1e-6, rtol=1e-12)
    np.testing.assert_allclose(Mi, 2 * EI / L0 * 1e-6, rtol=1e-12)


def test_wrap_angle_maps_onto_minus_pi_pi():
    a = jnp.linspace(-5 * np.pi, 5 * np.pi, 1001)
    w = np.asarray(two.wrap_angle(a))
    assert np.all(np.abs(w) <= np.pi * (1 + 1e-15))
    k = (np.asarray(a) - w) / (2 * np.pi)  # a differs from its wrap by whole turns
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)
    np.testing.assert_allclose(two.wrap_angle(jnp.array([0.3, -0.3])), [0.3, -0.3], rtol=0, atol=0)


def test_interface_loads_are_the_law_with_the_engine_signs():
    d0, du, L0, ti, tj = _config(3, scale=0.1)
    args = tuple(jnp.atleast_1d(x) for x in (d0[0], d0[1], L0, du[0], du[1], ti, tj,
                                             EA / L0, 2 * EI / L0))
    loads = two.loads(two.law(args))
    Fj, Mi, Mj, N = two.forces(d0, du, L0, ti, tj, EA, EI)
    np.testing.assert_allclose(jnp.stack([c[0] for c in loads.force_j]), Fj, rtol=1e-15)
    np.testing.assert_allclose(loads.moment_i[0][0], -Mi, rtol=1e-15)  # moments on the DEs
    np.testing.assert_allclose(loads.moment_j[0][0], -Mj, rtol=1e-15)
    np.testing.assert_allclose(loads.axial[0], N, rtol=1e-15)
    np.testing.assert_allclose(loads.bending[0], max(abs(float(Mi)), abs(float(Mj))), rtol=1e-15)
    assert loads.torsion is None
    np.testing.assert_allclose(two.bond_energy(args)[0], two.energy(d0, du, L0, ti, tj, EA, EI),
                               rtol=1e-15)
    z = two.loads(two.no_law(args))
    assert all(float(jnp.abs(c).max()) == 0 for c in (*z.force_j, *z.moment_i, *z.moment_j,
                                                      z.axial, z.bending))


def test_element_loads_jacobian_is_a_symmetric_element_stiffness():
    d0 = jnp.array([2.0, 0.0])
    q = jnp.zeros(2 * two.DOFS)
    K = -jax.jacfwd(two.element_loads)(q, d0, 2.0, EA, EI, 0.0)
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-15 * float(jnp.abs(K).max()))
    np.testing.assert_allclose(K[0, 0], EA / 2.0, rtol=1e-13)
    np.testing.assert_allclose(K[1, 1], 12 * EI / 8.0, rtol=1e-13)
    np.testing.assert_allclose(K[2, 2], 4 * EI / 2.0, rtol=1e-13)
    np.testing.assert_allclose(K[2, 5], 2 * EI / 2.0, rtol=1e-13)


def test_rotation_drift_and_spin_kick():
    rot, w, tau, inv_J = jnp.array([0.1, -0.2]), jnp.array([1.0, 2.0]), jnp.array([3.0, -4.0]), \
        jnp.array([0.5, 0.25])
    np.testing.assert_allclose(two.kick_spin(w, tau, inv_J, 0.1), w + 0.05 * tau * inv_J, rtol=1e-15)
    np.testing.assert_allclose(two.drift_rotation(rot, w, 0.1), rot + 0.1 * w, rtol=1e-15)
    assert two.rest_rotation(3, jnp.float32).shape == (3,)
    assert two.rest_rotation(3, jnp.float32).dtype == jnp.float32
    np.testing.assert_array_equal(two.dof_mass(np.array([1.0, 2.0]), np.array([0.1, 0.2])),
                                  [1.0, 1.0, 0.1, 2.0, 2.0, 0.2])
