"""calibrate(): targets reached, confirmed by independent runs; bad targets refused."""

import json
import math

import pytest

import jaxdem  # noqa: F401  (x64)
from calibration import beamfile
from calibration.driver import CalibrationError, Targets, calibrate
from jaxdem import sample as samples
from jaxdem.tensile import run as tensile, static as statics

TOL = 5e-3


@pytest.fixture(scope="module")
def small():
    return samples.dense(0.15e-6, 3.3e-9, seed=2)


@pytest.fixture(scope="module")
def result(small):
    return calibrate(small, Targets(poisson=0.30), method="gradient", tol=TOL)


def test_gradient_calibration_reaches_targets(result):
    s = result.summary()
    assert result.converged
    for key, target in (("young", 220e9), ("strength", 200e6), ("poisson", 0.30)):
        assert abs(s[key] / target - 1) <= TOL, key
    assert result.cost["elastic"]["forward_equivalents"] <= 10
    assert result.cost["strength"]["forward_equivalents"] <= 10
    kinds = {it["kind"] for it in result.iterates}
    assert {"forward", "gradient"} <= kinds  # every evaluation is recorded


def test_independent_forward_runs_confirm(result, small, tmp_path):
    path = tmp_path / "calib.json"
    beamfile.write(path, result.to_file_dict())
    beam = beamfile.load_beam(path)
    assert float(beam.strength) == float(result.beam.strength)
    st = statics.tensile(small, float(beam.young), float(beam.radius_ratio))
    assert st.young == pytest.approx(220e9, rel=TOL)
    assert st.poisson == pytest.approx(0.30, rel=TOL)
    p = result.strength_protocol
    run = tensile.tensile_test(small, strain_rate=p["strain_rate"], protocol=p["protocol"], beam=beam,
                               max_strain=2.0 * 200e6 / 220e9, record_every=p["record_every"],
                               dt_fraction=p["dt_fraction"])
    assert run.scalars["uts"] == pytest.approx(200e6, rel=TOL)
    assert run.scalars["apparent_modulus"] == pytest.approx(220e9, rel=TOL)


def test_derivative_free_baseline_reaches_targets(small):
    r = calibrate(small, Targets(), method="derivative-free", tol=TOL)
    assert r.converged
    assert abs(r.achieved["young"] / 220e9 - 1) <= TOL
    assert abs(r.achieved["strength"] / 200e6 - 1) <= TOL
    assert r.cost["strength"]["gradients"] == 0 and r.cost["strength"]["forwards"] >= 2


@pytest.mark.parametrize("targets, match", [
    (Targets(young=-1.0), "positive"),
    (Targets(strength=float("nan")), "positive"),
    (Targets(young=0.0), "positive"),
    (Targets(strength=5e9), "unreachable"),  # failure strain 2.3 %
    (Targets(poisson=0.45), "unreachable Poisson"),  # beam lattices stay below ≈ 1/3
    (Targets(poisson=float("nan")), "Poisson"),
])
def test_bad_targets_refused(small, targets, match):
    with pytest.raises(CalibrationError, match=match):
        calibrate(small, targets)


def test_bad_method_and_tolerance(small):
    with pytest.raises(CalibrationError, match="method"):
        calibrate(small, method="newton")
    with pytest.raises(CalibrationError, match="tolerance"):
        calibrate(small, tol=-0.1)


def _write(tmp_path, obj, text=None):
    p = tmp_path / "b.json"
    p.write_text(text if text is not None else json.dumps(obj))
    return p


GOOD = dict(format="jaxdem-calibration", version=1, beam_young=2.6e12, beam_poisson=0.3,
            beam_radius_ratio=0.3, beam_strength=7.8e9)


def test_load_beam_validates(tmp_path):
    b = beamfile.load_beam(_write(tmp_path, GOOD))
    assert (b.young, b.poisson, b.radius_ratio, b.strength) == (2.6e12, 0.3, 0.3, 7.8e9)
    cases = [
        ({k: v for k, v in GOOD.items() if k != "beam_strength"}, "missing key.*beam_strength"),
        (dict(GOOD, beam_young=-1.0), "beam_young must be positive"),
        (dict(GOOD, beam_radius_ratio="0.3"), "beam_radius_ratio must be a finite number"),
        (dict(GOOD, beam_poisson=0.7), "beam_poisson"),
        (dict(GOOD, format="jaxdem-run"), "format"),
        ([1, 2], "JSON object"),
    ]
    for obj, match in cases:
        with pytest.raises(ValueError, match=match):
            beamfile.load_beam(_write(tmp_path, obj))
    with pytest.raises(ValueError, match="not valid JSON"):
        beamfile.load_beam(_write(tmp_path, None, text="{beam_young: 1"))
    with pytest.raises(ValueError, match="cannot read"):
        beamfile.load_beam(tmp_path / "absent.json")
    assert math.isfinite(float(b.young))
