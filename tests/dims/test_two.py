"""One beam: closed form against the energy, rigid motions, stiffness, failure stress."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem import beam

E, LAM, RBAR = 2.0, 0.3, 1.0  # internal-unit values: the law is scale free
RB, A, I = (float(x) for x in beam.section(LAM, RBAR))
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
        Fj, Mi, Mj, N = beam.forces(d0, jnp.array([delta, 0.0]), 2.0, 0.0, 0.0, EA, EI)
        np.testing.assert_allclose(N, EA / 2.0 * delta, rtol=1e-13)
        np.testing.assert_allclose(Fj, [-EA / 2.0 * delta, 0.0], rtol=1e-13, atol=1e-30)
        assert Mi == 0 and Mj == 0


@pytest.mark.parametrize("key", range(5))
def test_forces_are_minus_energy_gradient(key):
    d0, du, L0, ti, tj = _config(key)

    def U(q):  # q = [u_i(2), θ_i, u_j(2), θ_j]
        return beam.energy(d0, q[3:5] - q[0:2], L0, q[2], q[5], EA, EI)

    q = jnp.concatenate([jnp.zeros(2), ti[None], du, tj[None]])
    g = jax.grad(U)(q)
    Fj, Mi, Mj, _ = beam.forces(d0, du, L0, ti, tj, EA, EI)
    closed = jnp.concatenate([-Fj, -Mi[None], Fj, -Mj[None]])
    np.testing.assert_allclose(closed, -g, rtol=1e-11, atol=1e-14 * float(jnp.abs(g).max()))


@pytest.mark.parametrize("key", range(3))
def test_rigid_motion_gives_no_force(key):
    d0, _, L0, _, _ = _config(key)
    # translation: du = 0 whatever the common displacement
    Fj, Mi, Mj, N = beam.forces(d0, jnp.zeros(2), L0, 0.0, 0.0, EA, EI)
    assert float(jnp.abs(Fj).max()) == 0 and Mi == 0 and Mj == 0
    # rigid rotation by α of the chord and both DEs (large angle too)
    for alpha in (1e-3, 0.7, 2.5, 3.5, -4.0, 7.0):  # past ±π: β wraps, φ must not jump
        R = jnp.array([[jnp.cos(alpha), -jnp.sin(alpha)], [jnp.sin(alpha), jnp.cos(alpha)]])
        du = R @ d0 - d0
        Fj, Mi, Mj, N = beam.forces(d0, du, L0, alpha, alpha, EA, EI)
        scale = EA  # force scale of a unit strain
        assert float(jnp.abs(Fj).max()) < 1e-12 * scale
        assert abs(float(Mi)) < 1e-12 * scale and abs(float(Mj)) < 1e-12 * scale


def test_moment_balance():
    d0, du, L0, ti, tj = _config(7, scale=0.2)
    Fj, Mi, Mj, _ = beam.forces(d0, du, L0, ti, tj, EA, EI)
    d = d0 + du
    torque = d[0] * Fj[1] - d[1] * Fj[0] - Mi - Mj  # about DE i
    assert abs(float(torque)) < 1e-12 * float(jnp.abs(Fj).max() * jnp.linalg.norm(d))


def test_cantilever_end_moment_matches_beam_theory():
    """Clamped i, tip rotation θ_j: M_j = 4EI/L θ, M_i = 2EI/L θ (beam element)."""
    L0 = 2.0
    _, Mi, Mj, _ = beam.forces(jnp.array([L0, 0.0]), jnp.zeros(2), L0, 0.0, 1e-6, EA, EI)
    np.testing.assert_allclose(Mj, 4 * EI / L0 * 1e-6, rtol=1e-12)
    np.testing.assert_allclose(Mi, 2 * EI / L0 * 1e-6, rtol=1e-12)


def test_equivalent_stress():
    N, M = 3.0, 0.5
    np.testing.assert_allclose(beam.equivalent_stress_2d(N, 0.0, 0.0, A, I, RB), N / A)
    np.testing.assert_allclose(beam.equivalent_stress_2d(0.0, M, -2 * M, A, I, RB), 2 * M * RB / I)
    assert beam.equivalent_stress_2d(-N, 0.0, 0.0, A, I, RB) == 0.0  # compression: τ = 0
    # the general Rankine form reduces to the 2D one at τ = 0
    np.testing.assert_allclose(beam.equivalent_stress(N, M, 0.0, A, I, RB),
                               beam.equivalent_stress_2d(N, M, 0.0, A, I, RB), rtol=1e-14)
