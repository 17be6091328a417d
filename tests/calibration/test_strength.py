"""The first-failure strength surrogate against the masked (hard-break) tensile test."""

import math

import jax
import jax.numpy as jnp
import pytest

import jaxdem  # noqa: F401  (x64)
from calibration.driver import StrengthProtocol, Targets
from calibration.objectives import StaticModel
from jaxdem import sample as samples
from jaxdem.engine.state import BeamParams

E_B, S_B, LAM = 2622e9, 7.8e9, 0.3  # near the calibrated point (σ_f ≈ 200 MPa)


@pytest.fixture(scope="module")
def small():
    return samples.dense(0.15e-6, 3.3e-9, seed=1)  # ≈ 570 DE


@pytest.fixture(scope="module")
def setup(small):
    model = StaticModel(small)
    proto = StrengthProtocol()
    rate = proto.rate(small, Targets())

    def masked(young=E_B, strength=S_B, lam=LAM):
        r = model.evaluate(young, lam)
        res, _ = proto.run(small, BeamParams(young=young, strength=strength, radius_ratio=lam),
                           rate, strength * r["strength_ratio"] / r["young"])
        return res.scalars["uts"]

    def surrogate(logp):  # log σ_1 of (log E_B, log σ_B^f, log λ)
        r = model.response(jnp.exp(logp[0]), jnp.exp(logp[2]))
        return jnp.log(jnp.exp(logp[1]) * r["strength_ratio"])

    p = jnp.log(jnp.array([E_B, S_B, LAM]))
    grad = jax.jit(jax.grad(surrogate))(p)
    return masked, surrogate, p, grad


def _fd(masked, key, h):
    """Central FD of log UTS of the masked model in log parameter `key`."""
    kw = dict(young=E_B, strength=S_B, lam=LAM)
    up, dn = dict(kw), dict(kw)
    up[key] *= math.exp(h)
    dn[key] *= math.exp(-h)
    return (math.log(masked(**up)) - math.log(masked(**dn))) / (2 * h)


def test_surrogate_value_is_the_masked_uts(setup):
    # dense brittle sample: the UTS is the first failure; dynamic overshoot stays < 1 %
    masked, surrogate, p, _ = setup
    assert masked() == pytest.approx(math.exp(float(surrogate(p))), rel=1e-2)


def test_strength_gradient_matches_masked_slope(setup):
    # 2 % steps: well above the record resolution (0.05 %), small against curvature
    masked, _, _, g = setup
    fd = _fd(masked, "strength", 0.02)
    assert float(g[1]) == pytest.approx(1.0, abs=1e-12)  # exact homogeneity of σ_1
    assert float(g[1]) == pytest.approx(fd, rel=0.05)


def test_radius_ratio_gradient_matches_masked_slope(setup):
    masked, _, _, g = setup
    fd = _fd(masked, "lam", 0.02)
    assert float(g[2]) > 1.0  # thicker beams: stronger sample, not a trivial slope
    assert float(g[2]) == pytest.approx(fd, rel=0.05)


def test_beam_modulus_does_not_change_the_strength(setup):
    # σ_1 is independent of E_B; the masked UTS must be too (|slope| small against 1)
    masked, _, _, g = setup
    assert float(g[0]) == pytest.approx(0.0, abs=1e-12)
    assert abs(_fd(masked, "young", 0.05)) < 0.05
