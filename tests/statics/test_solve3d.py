"""The solver choice of `jaxdem.statics.linear.solve` (direct, CG, AMG-CG, auto) on a
small 3D sample: the iterative paths give the direct E and ν to 1e-8, unknown methods are
refused, and "amg" without pyamg falls back to "cg" with a note."""

import dataclasses

import numpy as np
import pytest

from jaxdem.sample import cubic_lattice, triangular_lattice
from jaxdem.statics import linear as statics
from jaxdem.tensile import static as ts

TOL = 1e-8  # the agreement the iterative paths promise at the default rtol


@pytest.fixture(scope="module")
def sample():
    s = cubic_lattice(5, 5, 6)  # 150 DE, 900 DOFs
    rng = np.random.default_rng(1)
    return dataclasses.replace(s, position=s.position + 0.05 * s.mean_radius * rng.standard_normal(s.position.shape))


@pytest.fixture(scope="module")
def K(sample):
    return statics.stiffness(sample, 1.0, 0.3)


@pytest.fixture(scope="module")
def direct(sample, K):
    return ts.tensile(sample, 1.0, 0.3, K=K, axis="z", method="direct")


def _check(r, ref):
    np.testing.assert_allclose(r.young, ref.young, rtol=TOL)
    np.testing.assert_allclose(r.poisson, ref.poisson, rtol=TOL)
    np.testing.assert_allclose(r.displacement, ref.displacement, rtol=0, atol=TOL * np.abs(ref.displacement).max())


def test_direct_is_at_round_off(sample, K):
    fixed, u = ts.constraints(sample, 2, 1e-4 * sample.extent()[2])
    x = statics.solve(K, fixed, u, method="direct", sample=sample)
    A, b, s = statics.held_system(K, fixed, u)
    y = np.where(fixed, 0.0, (x - u) / s)
    assert np.linalg.norm(A @ y - b) <= 1e-13 * np.linalg.norm(b)
    np.testing.assert_array_equal(x[fixed], u[fixed])


def test_cg_gives_the_direct_result(sample, K, direct):
    _check(ts.tensile(sample, 1.0, 0.3, K=K, axis="z", method="cg"), direct)


def test_amg_gives_the_direct_result(sample, K, direct):
    pytest.importorskip("pyamg")
    _check(ts.tensile(sample, 1.0, 0.3, K=K, axis="z", method="amg"), direct)


def test_auto_goes_iterative_above_the_threshold_in_3d_only(sample, K, direct, monkeypatch):
    monkeypatch.setattr(statics, "ITERATIVE_FROM", 0)
    calls = []
    real = statics.iterate
    monkeypatch.setattr(statics, "iterate", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    _check(ts.tensile(sample, 1.0, 0.3, K=K, axis="z", method="auto"), direct)
    assert calls == ["amg" if statics._pyamg() is not None else "cg"]
    s2 = triangular_lattice(8, 7)  # 2D: always the LU, whatever the size
    K2 = statics.stiffness(s2, 1.0, 0.3)
    fixed, u = ts.constraints(s2, 0, 1e-4 * s2.extent()[0])
    a = statics.solve(K2, fixed, u, method="auto", sample=s2)
    np.testing.assert_array_equal(a, statics.solve(K2, fixed, u, method="direct"))
    assert len(calls) == 1


def test_unknown_method_is_refused(sample, K):
    fixed, u = ts.constraints(sample, 2, 1e-4)
    with pytest.raises(ValueError, match="unknown solve method 'lu'.*'auto', 'direct', 'cg', 'amg'"):
        statics.solve(K, fixed, u, method="lu", sample=sample)
    with pytest.raises(ValueError, match="unknown solve method"):
        ts.tensile(sample, 1.0, 0.3, axis="z", method="spsolve")


def test_amg_without_pyamg_falls_back_to_cg(sample, K, direct, monkeypatch):
    monkeypatch.setattr(statics, "_pyamg", lambda: None)
    monkeypatch.setattr(statics, "NOTES", [])
    with pytest.warns(RuntimeWarning, match="pyamg is not installed"):
        r = ts.tensile(sample, 1.0, 0.3, K=K, axis="z", method="amg")
    _check(r, direct)
    assert len(statics.NOTES) == 1 and "falls back to 'cg'" in statics.NOTES[0]
