"""Initial velocity fields of the four protocols; VH against the quasistatic field; the
VL inertia artefact and its absence with VH; equilibrium diagnostics on every run.

Runs on the embedded porous sample (≈ 2000 DE, pores: VL's artefact needs heterogeneity).
"""

import numpy as np
import pytest

from jaxdem import defaults, io
from jaxdem.engine.state import BeamParams
from jaxdem.sample import triangular_lattice
from jaxdem.sample.base import faces
from jaxdem.tensile import protocols
from jaxdem.tensile.run import initial_velocity, tensile_test
from jaxdem.units import Units

POROUS = io.read_sample(defaults.sample_path("porous"))
BEAM = BeamParams()


@pytest.fixture(scope="module")
def fields():
    vh = protocols.heterogeneous_field(POROUS, BEAM, POROUS.de_density)
    qs = protocols.quasistatic_field(POROUS, BEAM)
    return vh, qs


def test_static_and_linear_fields():
    units = Units.for_sample(POROUS.mean_radius, POROUS.de_density)
    v, w = initial_velocity("static", POROUS, units, 3.0, None)
    assert not v.any() and not w.any()
    v, w = initial_velocity("linear", POROUS, units, 3.0, None)
    x = POROUS.position[:, 0]
    np.testing.assert_allclose(v[:, 0] * units.velocity, 3.0 * (x - x.min()) / (x.max() - x.min()),
                               rtol=1e-12, atol=1e-15)  # eq. 18
    assert not v[:, 1].any() and not w.any()


def test_quasistatic_field_is_the_static_solution_without_drift(fields):
    _, qs = fields
    low, high = faces(POROUS, "x")
    np.testing.assert_allclose(qs.velocity[high, 0], 1.0, rtol=1e-12)  # per unit V_max
    np.testing.assert_allclose(qs.velocity[low, 0], 0.0, atol=1e-12)
    m = POROUS.radius**3
    assert abs(np.sum(m * qs.velocity[:, 1])) < 1e-12 * m.sum()  # zero y momentum
    assert 0.2 < np.std(qs.velocity[:, 1]) / np.std(qs.velocity[:, 0]) < 0.6  # Poisson flow


def test_heterogeneous_field_is_recorded_balanced_after_the_ramp(fields):
    vh, _ = fields
    d = vh.diagnostics
    assert d["balanced"] and d["balance_window_max"] <= protocols.BALANCE_TOLERANCE
    assert abs(d["balance"] - 1) <= protocols.BALANCE_TOLERANCE
    assert d["record_time"] >= d["ramp_time"]
    assert 1e-6 < d["record_strain"] < 1e-4  # elastic, tiny strain
    h = d["history"]  # the preliminary run reached V_max⁰ = 0.01 m/s
    np.testing.assert_allclose(h["strain_rate"][-1] * POROUS.extent()[0], 0.01, rtol=1e-12)
    m = POROUS.radius**3  # started from rest: no y momentum
    assert abs(np.sum(m * vh.velocity[:, 1])) < 1e-6 * np.sum(m * np.abs(vh.velocity[:, 1]))


def test_heterogeneous_agrees_with_quasistatic(fields):
    vh, qs = fields
    diff = protocols.field_difference(vh, qs, POROUS.mean_radius)
    # measured: v_x 1.8 %, all DOFs 3.3 % (v_y 14 %: DE-scale vibrations on a small v_y)
    assert diff["vx"] < 0.03 and diff["all"] < 0.06
    a = tensile_test(POROUS, strain_rate=1e7, protocol="heterogeneous", max_strain=1e-3)
    b = tensile_test(POROUS, strain_rate=1e7, protocol="quasistatic", max_strain=1e-3)
    assert a.scalars["uts"] == pytest.approx(b.scalars["uts"], rel=0.02)  # measured 0.2 %
    assert a.scalars["vh_balanced"] and "vh_balance" in a.scalars
    for s in (a.scalars, b.scalars):  # equilibrium diagnostics on every run
        for key in ("t_eq", "equilibrium_rate_max", "balance_at_uts", "balance_max_deviation",
                    "broken_at_uts", "broken_at_null"):
            assert np.isfinite(s[key]), key
        assert s["balance_max_deviation"] < 0.1  # balanced through the elastic loading


def _modulus(protocol, rate):
    r = tensile_test(POROUS, strain_rate=rate, protocol=protocol, breaking=False, max_strain=2e-4)
    return r.scalars["apparent_modulus"] / r.scalars["static_young"]


def test_linear_field_modulus_artefact_and_heterogeneous_without_it():
    vl = {rate: _modulus("linear", rate) for rate in (1e6, 1e8)}
    vh = {rate: _modulus("heterogeneous", rate) for rate in (1e6, 1e8)}
    # VL: the slope rises with the rate (the study: 226 GPa instead of 150 at 1e8)
    assert vl[1e8] > 1.15 and vl[1e8] > vl[1e6] + 0.1
    # VH: no rise — within 3 % of the static modulus at both rates
    assert abs(vh[1e6] - 1) < 0.03 and abs(vh[1e8] - 1) < 0.03
    assert vh[1e8] < vl[1e8] - 0.1


def test_static_protocol_is_out_of_equilibrium_at_high_rate():
    r = tensile_test(POROUS, strain_rate=1e8, protocol="static", max_strain=1e-3)
    s = r.scalars
    # eq. 5: 1e8 is far beyond the rate a relaxed sample can take in equilibrium
    assert s["equilibrium_rate_max"] < 1e8 / 10
    assert s["t_fail_over_t_eq"] < 1  # fails while X_max is still ramping up
    assert s["strain_rate_at_uts"] < 0.9e8


def test_a_field_computed_elsewhere_is_found_in_the_cache():
    """What a cluster task does (`jaxdem.tensile.sweepfile.install_fields`): a field put
    under `field_key` is the one `heterogeneous_field` returns, whatever σ_B^f."""
    lat = triangular_lattice(7, 6)  # a sample no other test's cache entry is keyed on
    rho = lat.de_density
    field = protocols.VelocityField(velocity=np.zeros((lat.n_particles, 2)),
                                    spin=np.zeros(lat.n_particles), diagnostics={})
    key = protocols.field_key(lat, BeamParams(strength=1e9), rho, dt_fraction=0.11, axis="x")
    assert protocols.cache_field(key, field) is field
    assert protocols.heterogeneous_field(lat, BEAM, rho, dt_fraction=0.11) is field  # no run
    assert protocols.cache_field(key, protocols.quasistatic_field(lat)) is field  # kept
    other = protocols.field_key(lat, BEAM, rho, dt_fraction=0.11, precision="float32")
    assert other != key
