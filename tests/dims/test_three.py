"""The 3D beam law on its own (jaxdem.dims.three), from the physics: frames, maps, rigid
motions, the planar reduction to the 2D law, and the stiffness of one beam."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdem.dims import three, two

KA, KT, KB = 0.7, 0.011, 0.02  # k_A, k_T, k_B (any consistent units)
RNG = np.random.default_rng(0)
energy = jax.jit(three.energy)  # compiled once: op-by-op dispatch of the law is slow
end_loads = jax.jit(three.end_loads)
generalised_loads = jax.jit(three.generalised_loads)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _rot(axis, angle):
    return three.quat_exp(jnp.asarray(_unit(axis) * angle))


def test_exp_and_log_are_inverse_and_smooth_at_zero():
    for _ in range(50):
        v = _unit(RNG.normal(size=3)) * RNG.uniform(1e-9, 3.1)  # angles below π: log's range
        R = three.quat_matrix(three.quat_exp(jnp.asarray(v)))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(three.rotation_log(R), v, rtol=1e-12, atol=1e-15)
    g = jax.jacfwd(lambda v: three.rotation_log(three.quat_matrix(three.quat_exp(v))))(jnp.zeros(3))
    np.testing.assert_allclose(g, np.eye(3), atol=1e-14)  # finite, the identity, at zero angle


def test_reference_frame_is_deterministic_and_orthonormal():
    C0 = three.reference_frame(jnp.array([1.0, 1.0, 0.0]))  # ties x/y? no: z is smallest
    np.testing.assert_allclose(C0[:, 1], [0.0, 0.0, 1.0], atol=1e-15)
    C0 = three.reference_frame(jnp.array([0.0, 0.0, 2.0]))  # x and y tie at 0: x first
    np.testing.assert_allclose(C0[:, 1], [1.0, 0.0, 0.0], atol=1e-15)
    for _ in range(20):
        C0 = three.reference_frame(jnp.asarray(RNG.normal(size=3)))
        np.testing.assert_allclose(C0.T @ C0, np.eye(3), atol=1e-14)
        assert float(jnp.linalg.det(C0)) == pytest.approx(1.0, abs=1e-14)
    # the engine's host-side frames (numpy) follow the same rule, ties included
    d0 = np.concatenate([RNG.normal(size=(20, 3)), [[1.0, 1.0, 0.0], [0.0, 0.0, 2.0], [1.0, 0, 0]]])
    ref = np.stack([np.asarray(three.reference_frame(jnp.asarray(d))) for d in d0])
    np.testing.assert_allclose(three.bond_frames(d0), ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("angle", [0.3, 2.0, np.pi, 3.5, 5.9, 2 * np.pi + 0.4])
def test_a_rigid_rotation_about_any_axis_loads_nothing(angle):
    """Rotating a whole bond (chord and both DEs) by any angle, also past π: U = 0 and no
    load, to round-off."""
    for _ in range(5):
        d0 = jnp.asarray(RNG.normal(size=3)) * 2.0
        q = _rot(RNG.normal(size=3), angle)
        R = three.quat_matrix(q)
        du = R @ d0 - d0
        assert float(energy(d0, du, q, q, KA, KT, KB)) == pytest.approx(0.0, abs=1e-26)
        loads = end_loads(d0, du, q, q, KA, KT, KB)
        np.testing.assert_allclose(loads, 0.0, atol=1e-13)


def _planar(d0_2d, du_2d, ti, tj):
    d0 = jnp.array([d0_2d[0], d0_2d[1], 0.0])
    du = jnp.array([du_2d[0], du_2d[1], 0.0])
    return d0, du, _rot([0, 0, 1], ti), _rot([0, 0, 1], tj)


def test_the_planar_law_is_the_2d_law():
    """Motion in the plane: θ about the normal is φ of the 2D law, so energy, forces and
    moments equal the 2D ones to round-off (k_B = 2EI/L0 in both)."""
    for _ in range(30):
        d0 = RNG.normal(size=2) * 2.0
        du = RNG.normal(size=2) * 0.05
        ti, tj = RNG.normal(size=2) * 0.1
        L0 = float(np.linalg.norm(d0))
        EA, EI = KA * L0, 0.5 * KB * L0
        a = _planar(d0, du, ti, tj)
        U3 = energy(*a, KA, KT, KB)
        U2 = two.energy(jnp.asarray(d0), jnp.asarray(du), L0, ti, tj, EA, EI)
        np.testing.assert_allclose(U3, U2, rtol=1e-12)
        loads = end_loads(*a, KA, KT, KB)
        Fj, Mi, Mj, _ = two.forces(jnp.asarray(d0), jnp.asarray(du), L0, ti, tj, EA, EI)
        scale = float(jnp.abs(Fj).max() + abs(Mi) + abs(Mj))
        np.testing.assert_allclose(loads[6:8], Fj, atol=1e-12 * scale)
        np.testing.assert_allclose(loads[0:2], -Fj, atol=1e-12 * scale)
        np.testing.assert_allclose(loads[5], -Mi, atol=1e-12 * scale)  # moments about z
        np.testing.assert_allclose(loads[11], -Mj, atol=1e-12 * scale)
        np.testing.assert_allclose(loads[np.array([2, 3, 4, 8, 9, 10])], 0.0, atol=1e-12 * scale)


def test_axial_twist_and_bending_stiffness_of_one_beam():
    d0 = jnp.asarray(_unit([0.3, -0.5, 0.8]) * 2.0)
    C0 = three.reference_frame(d0)
    e0, a0, b0 = C0[:, 0], C0[:, 1], C0[:, 2]
    one = three.rest_rotation(1, jnp.float64)[0]
    eps = 1e-6
    # axial: stretch δ along e0 → F_j = −k_A δ e0
    loads = end_loads(d0, eps * e0, one, one, KA, KT, KB)
    np.testing.assert_allclose(loads[6:9], -KA * eps * e0, rtol=1e-6, atol=1e-18)
    # twist: turn j by ψ about e0 → moment −k_T ψ e0 on j, +k_T ψ e0 on i
    loads = end_loads(d0, jnp.zeros(3), one, _rot(e0, eps), KA, KT, KB)
    np.testing.assert_allclose(loads[9:12], -KT * eps * e0, rtol=1e-6, atol=1e-18)
    np.testing.assert_allclose(loads[3:6], KT * eps * e0, rtol=1e-6, atol=1e-18)
    np.testing.assert_allclose(loads[0:3], 0.0, atol=1e-8 * KT * eps)  # second order in ψ
    # bending: turn j by ψ about b0 → generalised M_j = 2 k_B ψ, M_i = k_B ψ; shear on the
    # ends (M_i + M_j)/L perpendicular to e0 and b0
    N, T, Mi, Mj = generalised_loads(d0, jnp.zeros(3), one, _rot(b0, eps), KA, KT, KB)
    np.testing.assert_allclose([float(N), float(T)], 0.0, atol=1e-8 * KB * eps)  # 2nd order
    np.testing.assert_allclose(Mj, [0.0, 2 * KB * eps], rtol=1e-6, atol=1e-8 * KB * eps)
    np.testing.assert_allclose(Mi, [0.0, KB * eps], rtol=1e-6, atol=1e-8 * KB * eps)
    loads = end_loads(d0, jnp.zeros(3), one, _rot(b0, eps), KA, KT, KB)
    shear = 3 * KB * eps / 2.0
    np.testing.assert_allclose(np.abs(jnp.dot(loads[6:9], a0)), shear, rtol=1e-5)
    np.testing.assert_allclose(jnp.dot(loads[6:9], e0), 0.0, atol=1e-15)


def test_loads_balance_forces_and_moments():
    """Σ F = 0 and Σ (x × F + M) = 0 about any point: a beam carries no net load."""
    for _ in range(20):
        d0 = jnp.asarray(RNG.normal(size=3) * 2.0)
        du = jnp.asarray(RNG.normal(size=3) * 0.05)
        qi, qj = _rot(RNG.normal(size=3), 0.1), _rot(RNG.normal(size=3), 0.1)
        loads = end_loads(d0, du, qi, qj, KA, KT, KB)
        Fi, Mi, Fj, Mj = loads[0:3], loads[3:6], loads[6:9], loads[9:12]
        scale = float(jnp.abs(loads).max())
        np.testing.assert_allclose(Fi + Fj, 0.0, atol=1e-13 * scale)
        np.testing.assert_allclose(Mi + Mj + jnp.cross(d0 + du, Fj), 0.0, atol=1e-12 * scale)


def test_drift_turns_by_dt_omega():
    q = three.rest_rotation(3, jnp.float64)
    w = jnp.asarray(RNG.normal(size=(3, 3)))
    q1 = three.drift_rotation(q, w, 0.01)
    np.testing.assert_allclose(jnp.linalg.norm(q1, axis=1), 1.0, atol=1e-15)
    for k in range(3):
        np.testing.assert_allclose(three.rotation_log(three.quat_matrix(q1[k])), 0.01 * w[k],
                                   rtol=1e-12)


def test_element_stiffness_is_minus_the_jacobian_of_the_exact_loads():
    """The written-out 3D element (the static solver's K) equals −∂(end loads)/∂q at the
    reference, the loads being the autodiff gradient of U: to round-off, for oblique,
    axis-aligned and tied chords."""
    d0 = np.concatenate([RNG.normal(size=(6, 3)), [[2.0, 0, 0], [0, 0, 1.5], [1.0, 1.0, 0.0]]])
    L0 = np.linalg.norm(d0, axis=1)
    EA, EI, GJ = 0.7, 0.02, 0.013
    K = three.element_stiffness(d0, L0, EA, EI, GJ)
    jac = jax.jit(jax.vmap(jax.jacfwd(three.element_loads), in_axes=(None, 0, 0, None, None, None)))
    ref = -np.asarray(jac(jnp.zeros(12), jnp.asarray(d0), jnp.asarray(L0), EA, EI, GJ))
    np.testing.assert_allclose(K, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    np.testing.assert_allclose(K, np.swapaxes(K, 1, 2), rtol=0, atol=1e-15 * np.abs(K).max())  # symmetric
