"""The small-rotation form of the 3D beam loads, with its sign fixed by the energy.

For end rotations θ_k and an extension small enough to linearise (here 1e-6), the exact
negative gradient of U gives, with the generalised bending moments written as vectors
M_k = M_k2 a + M_k3 b (M_k,c = k_B (2θ_kc + θ_lc)) and N = k_A (L − L0),
T = k_T (θ_j1 − θ_i1):
    F_j = −N e + ((M_i + M_j) × e)/L,   F_i = −F_j,
    moment on DE i: T e − M_i,   on DE j: −T e − M_j.
(The plus sign of the shear: turning end j by +ψ about b pushes j along +a, as the 2D
law's F_j = −N e + V n with V = (M_i + M_j)/L and n = ẑ × e.) Checked against
`jaxdem.dims.three.end_loads` (autodiff of U) for random bond directions, rotations and
stretches of 1e-6: the difference is second order, ≤ 1e-5 of the loads.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.dims import three

KA, KT, KB = 0.7, 0.011, 0.02
end_loads = jax.jit(three.end_loads)


def test_small_rotation_loads_and_the_sign_of_the_shear():
    rng = np.random.default_rng(7)
    one = jnp.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(5):
        d0 = rng.normal(size=3) * 2.0
        L0 = np.linalg.norm(d0)
        C0 = np.asarray(three.reference_frame(jnp.asarray(d0)))
        e, a, b = C0.T
        ti, tj = rng.normal(size=3) * 1e-6, rng.normal(size=3) * 1e-6  # in C0's components
        ext = rng.normal() * 1e-6 * L0
        du = ext * e  # a stretch: the chord stays along e0, C = C0 to first order
        loads = np.asarray(end_loads(jnp.asarray(d0), jnp.asarray(du), three.quat_exp(jnp.asarray(C0 @ ti)),
                                     three.quat_exp(jnp.asarray(C0 @ tj)), KA, KT, KB))
        N, T = KA * ext, KT * (tj[0] - ti[0])
        Mi = KB * ((2 * ti[1] + tj[1]) * a + (2 * ti[2] + tj[2]) * b)
        Mj = KB * ((ti[1] + 2 * tj[1]) * a + (ti[2] + 2 * tj[2]) * b)
        Fj = -N * e + np.cross(Mi + Mj, e) / L0
        expect = np.concatenate([-Fj, T * e - Mi, Fj, -T * e - Mj])
        scale = np.abs(expect).max()
        np.testing.assert_allclose(loads, expect, rtol=0, atol=1e-5 * scale)
    # the sign, on its own: turn j by +ψ about b0 of a bond along x
    psi = 1e-6
    d0 = jnp.array([2.0, 0.0, 0.0])
    loads = end_loads(d0, jnp.zeros(3), one, three.quat_exp(jnp.array([0.0, 0.0, psi])), KA, KT, KB)
    np.testing.assert_allclose(loads[6:9], [0.0, 3 * KB * psi / 2.0, 0.0], rtol=1e-5, atol=1e-15)
