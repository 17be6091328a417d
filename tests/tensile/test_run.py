"""The dynamic tensile test against the static solver, breaking, precision, bad input,
loading along y."""

import h5py
import numpy as np
import pytest

from jaxdem import io
from jaxdem.engine import driver
from jaxdem.engine.state import BeamParams
from jaxdem.sample import chain, triangular_lattice
from jaxdem.statics import stability
from jaxdem.tensile import static
from jaxdem.tensile.run import tensile_test, write_run_file

LATTICE = triangular_lattice(16, 14)


@pytest.fixture(scope="module")
def slow_run():
    # static protocol (ramp over t_eq), 1e6 1/s: ≈ 1700 steps to ε = 2.5e-4 on this lattice
    return tensile_test(LATTICE, strain_rate=1e6, breaking=False, max_strain=2.5e-4)


def test_slow_dynamic_modulus_matches_static_solver(slow_run):
    s = slow_run.scalars
    assert abs(s["apparent_modulus"] / s["static_young"] - 1) < 0.01


def test_boundary_stresses_balance_once_equilibrated(slow_run):
    h = slow_run.history
    late = slice(h["stress"].size // 2, None)
    rel = np.abs(h["stress_min"][late] - h["stress_max"][late]) / h["stress"][late]
    assert rel.max() < 0.02


def test_history_is_consistent(slow_run):
    h, s = slow_run.history, slow_run.scalars
    assert np.all(np.diff(h["time"]) > 0)
    np.testing.assert_allclose(h["strain_rate"][-1], 1e6, rtol=1e-12)  # ramp finished
    assert h["strain"][-1] >= 2.5e-4 - 1e-6
    assert np.all(h["broken_ratio"] == 0)
    np.testing.assert_allclose(s["uts"], h["stress"].max())


def test_bond_past_strength_breaks_and_then_carries_nothing():
    s2 = chain(2)
    beam = BeamParams(strength=4e9)
    eps_break = 4e9 / (2 * beam.young)  # bond strain σ_f/E_B over L0 = L_x / 2
    r = tensile_test(s2, strain_rate=1e7, beam=beam, max_strain=2 * eps_break,
                     record_every=1, stop_when_broken=False)
    h = r.history
    k = int(np.argmax(h["broken_ratio"] > 0))
    assert h["broken_ratio"][k] == 1.0
    assert h["strain"][k] >= eps_break > h["strain"][k - 1]
    assert np.all(h["stress_min"][k:] == 0) and np.all(h["stress_max"][k:] == 0)
    assert h["stress"][k - 1] > 0
    assert not bool(r.state.intact[0])


def test_float32_displacement_form_agrees_with_float64():
    kw = dict(strain_rate=3e6, breaking=False, max_strain=2.5e-4)
    a = tensile_test(LATTICE, precision="float64", **kw).history
    b = tensile_test(LATTICE, precision="float32", **kw).history
    scale = np.abs(a["stress"]).max()
    # measured 8e-6 on this lattice; 1e-4 of the peak stress is the stated tolerance
    assert np.abs(b["stress"] - a["stress"]).max() < 1e-4 * scale


def test_quasistatic_field_starts_in_equilibrium():
    r = tensile_test(LATTICE, strain_rate=1e7, protocol="quasistatic", breaking=False,
                     max_strain=2e-4)
    s = r.scalars
    assert abs(s["apparent_modulus"] / s["static_young"] - 1) < 0.01


@pytest.mark.parametrize("kwargs, match", [
    (dict(protocol="bogus"), "unknown protocol"),
    (dict(dt_fraction=1.0), ">= 1"),
    (dict(dt_fraction=0.95), "stability limit"),
    (dict(dt_fraction=-0.1), "positive"),
    (dict(strain_rate=-1e6), "strain rate"),
    (dict(strain_rate=float("nan")), "strain rate"),
    (dict(beam=BeamParams(young=float("nan"))), "Young"),
    (dict(beam=BeamParams(poisson=0.7)), "Poisson"),
    (dict(beam=BeamParams(strength=-1.0)), "strength"),
    (dict(density=0.0), "density"),
    (dict(precision="float16"), "precision"),
    (dict(max_steps=0), "max steps"),
])
def test_bad_input_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tensile_test(LATTICE, **kwargs)


def test_stability_limit_estimate():
    """Eq. 8 overestimates the limit of a triangular lattice (≈ 0.81 Δt_c at λ = 0.3)."""
    b = BeamParams()
    ratio = (stability.stability_limit(LATTICE, b.young, b.radius_ratio, LATTICE.de_density)
             / stability.critical_dt(LATTICE, b.young, b.radius_ratio, LATTICE.de_density))
    assert 0.7 < ratio < 0.9


def test_second_run_with_new_parameters_does_not_recompile():
    kw = dict(breaking=True, max_strain=1e-4, record_every=8)
    tensile_test(LATTICE, strain_rate=1e7, **kw)
    before = driver.TRACE_COUNT["chunk"]
    r = tensile_test(LATTICE, strain_rate=2e7, density=5000.0, protocol="linear",
                     beam=BeamParams(young=2e12, poisson=0.25, radius_ratio=0.28, strength=3e9), **kw)
    assert driver.TRACE_COUNT["chunk"] == before
    assert r.scalars["compile_time_s"] == 0.0


def test_no_breaking_switch_keeps_every_bond():
    s2 = chain(2)
    beam = BeamParams(strength=4e9)
    eps_break = 4e9 / (2 * beam.young)
    r = tensile_test(s2, strain_rate=1e7, beam=beam, breaking=False, max_strain=2 * eps_break)
    assert np.all(r.history["broken_ratio"] == 0) and bool(r.state.intact.all())
    assert r.history["stress"].max() > 1.5 * r.history["stress"][r.history["strain"] <= eps_break].max()


def test_loading_along_y_matches_the_static_solver_along_y(backend):
    # slow_run's conditions along y (the lattice is 0.74 as long along y as along x)
    r = tensile_test(LATTICE, strain_rate=1e6, breaking=False, max_strain=2.5e-4, axis="y",
                     backend=backend)
    s, h = r.scalars, r.history
    ref = static.tensile(LATTICE, float(BeamParams().young), float(BeamParams().radius_ratio),
                         axis="y")
    assert ref.axis == 1 and s["static_young"] == pytest.approx(ref.young, rel=1e-12)
    assert s["uts"] > 0 and np.all(h["broken_ratio"] == 0)
    # the x test's tolerance: a slow ramped run is quasi-static to 1 % (measured 0.1 %)
    assert abs(s["apparent_modulus"] / ref.young - 1) < 0.01
    # the strain is along y: the face moves at ε̇ L_y
    np.testing.assert_allclose(h["strain_rate"][-1], 1e6, rtol=1e-12)
    assert r.config["loading_axis"] == "y" and r.config["backend"] == backend
    assert r.config["v_max"] == pytest.approx(1e6 * LATTICE.extent()[1], rel=1e-12)


def test_run_file_of_a_y_run_records_its_axis(tmp_path):
    r = tensile_test(LATTICE, strain_rate=1e7, breaking=False, max_strain=1e-4, axis="y")
    path = tmp_path / "y.h5"
    write_run_file(r, path)
    with h5py.File(path, "r") as f:
        names = set(f["history"])
        assert {"stress_min", "stress_max"} <= names  # the faces at the ends of the axis
        assert not names & {"stress_xmin", "stress_xmax", "stress_ymin", "stress_ymax"}
    attrs, hist = io.read_run(path)
    assert attrs["loading_axis"] == "y"
    assert {"stress_min", "stress_max"} <= set(hist) and "stress_ymin" not in hist
    np.testing.assert_array_equal(hist["stress_min"], r.history["stress_min"])
    np.testing.assert_array_equal(hist["stress_max"], r.history["stress_max"])
