"""Differentiable objectives: implicit static gradients and the checkpointed scan gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxdem  # noqa: F401  (x64)
from calibration import sparse
from calibration.dynamic import dynamic_modulus, gradient_memory
from calibration.objectives import StaticModel
from jaxdem import defaults, io, triangular_lattice
from jaxdem.engine.state import BeamParams
from jaxdem.tensile import static as statics


@pytest.fixture(scope="module")
def dense():
    return io.read_sample(defaults.sample_path("dense"))


@pytest.fixture(scope="module")
def model(dense):
    return StaticModel(dense)


def _log_out(model):
    def f(p):
        r = model.response(jnp.exp(p[0]), jnp.exp(p[1]))
        return jnp.log(jnp.stack([r["young"], r["poisson"], r["strength_ratio"]]))
    return jax.jit(f)


def test_static_model_matches_engine_statics(dense, model):
    # same linear problem as jaxdem.tensile.static: equal to solver round-off
    for lam in (0.25, 0.3):
        r = model.evaluate(2865e9, lam)
        ref = statics.tensile(dense, 2865e9, lam)
        assert r["young"] == pytest.approx(ref.young, rel=1e-9)
        assert r["poisson"] == pytest.approx(ref.poisson, rel=1e-9)


def test_implicit_gradient_matches_central_differences(model):
    f = _log_out(model)
    p = jnp.log(jnp.array([2865e9, 0.3]))
    jf = np.asarray(jax.jit(jax.jacfwd(f))(p))
    jr = np.asarray(jax.jit(jax.jacrev(f))(p))
    np.testing.assert_allclose(jf, jr, rtol=1e-10, atol=1e-12)  # forward = adjoint
    h = 1e-4  # central-difference truncation ~h² ≈ 1e-8 relative
    fd = np.stack([(np.asarray(f(p + h * e)) - np.asarray(f(p - h * e))) / (2 * h)
                   for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(jf, fd, rtol=1e-5, atol=1e-7)
    assert jf[:, 0] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)  # E ∝ E_B; ν, σ_1 independent
    assert jf[0, 1] > 1.5  # E grows faster than λ² (bending adds to the axial part)


def test_value_and_gradient_share_one_factorisation(model):
    f = _log_out(model)
    p = jnp.log(jnp.array([2000e9, 0.31]))
    before = dict(sparse.STATS)
    jax.jit(jax.jacrev(f))(p)  # forward solve + one adjoint solve per output, same LU
    assert sparse.STATS["factorizations"] - before["factorizations"] == 1
    assert sparse.STATS["solves"] - before["solves"] == 1 + 3


@pytest.fixture(scope="module")
def lattice():
    return triangular_lattice(8, 6)


def test_scan_gradient_against_central_differences(lattice):
    # a short float64 Verlet rollout (40 steps): reverse and forward mode vs central FD
    obj = dynamic_modulus(lattice, n_steps=40, stride=4, strain_rate=1e7)
    f = jax.jit(lambda p: obj(p) / 1e11)  # O(1) output for the FD comparison
    p = jnp.log(jnp.array([2865e9, 0.3]))
    check_grads(f, (p,), order=1, modes=("rev", "fwd"), eps=1e-4, rtol=1e-5, atol=1e-8)


def test_checkpointing_keeps_the_gradient_and_bounds_memory(lattice):
    p = jnp.log(jnp.array([2865e9, 0.3]))
    grads, mem = {}, {}
    for ck in ("none", "step", "record"):
        obj = dynamic_modulus(lattice, n_steps=200, stride=10, strain_rate=1e7, checkpoint=ck)
        m = gradient_memory(obj, p)
        grads[ck], mem[ck] = np.asarray(m["grad_fn"](p)), m["grad"]
    np.testing.assert_allclose(grads["record"], grads["none"], rtol=1e-10)
    np.testing.assert_allclose(grads["step"], grads["none"], rtol=1e-10)
    # plain reverse mode keeps every step's residuals; per-record checkpoints only carries
    assert mem["record"] < mem["step"] < mem["none"]
    assert mem["record"] * 5 < mem["none"]


def test_dynamic_modulus_and_gradient_agree_with_statics(dense, model):
    # quasistatic protocol, ε ≤ 2e-4 at 1e6 1/s: inertia is negligible (measured 0.008 %)
    obj = dynamic_modulus(dense, beam=BeamParams(young=2865e9, radius_ratio=0.3))
    p = jnp.log(jnp.array([2865e9, 0.3]))
    val, g = jax.jit(jax.value_and_grad(obj.fn))(p)
    ref = model.evaluate(2865e9, 0.3)["young"]
    gs = np.asarray(jax.jacfwd(_log_out(model))(p))[0]
    assert float(val) == pytest.approx(ref, rel=1e-3)
    np.testing.assert_allclose(np.asarray(g) / float(val), gs, rtol=2e-3, atol=2e-3)
