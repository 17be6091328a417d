"""`jaxdem calibrate`: defaults calibrate the embedded dense sample; the file drives a
tensile run that reproduces 220 GPa and 200 MPa; bad input exits 2 with one line."""

import json

import pytest

import jaxdem  # noqa: F401
from calibration import beamfile
from jaxdem import defaults, io
from jaxdem.cli.app import main
from jaxdem.tensile import run as tensile


def test_calibrate_defaults_and_verification_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate", "--json", "--quiet"]) == 0  # no sample, no targets
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("beam_young", "beam_strength", "beam_radius_ratio", "young", "strength",
                "poisson", "iterations", "forward_equivalents", "wall_time_s"):
        assert key in out
    assert out["young"] == pytest.approx(220e9, rel=5e-3)
    assert out["strength"] == pytest.approx(200e6, rel=5e-3)
    data = json.loads((tmp_path / "calib.json").read_text())
    beam = beamfile.load_beam(tmp_path / "calib.json")
    assert float(beam.young) == out["beam_young"]
    p = data["strength_protocol"]
    run = tensile.tensile_test(io.read_sample(defaults.sample_path("dense")), beam=beam,
                               strain_rate=p["strain_rate"], protocol=p["protocol"],
                               record_every=p["record_every"], max_strain=1.3e-3)
    assert run.scalars["uts"] == pytest.approx(200e6, rel=5e-3)
    assert run.scalars["apparent_modulus"] == pytest.approx(220e9, rel=5e-3)
    assert run.scalars["static_young"] == pytest.approx(220e9, rel=5e-3)


@pytest.mark.parametrize("argv, match", [
    (["--target-young", "-1"], "positive"),
    (["--target-strength", "nan"], "finite"),
    (["--target-poisson", "0.45"], "unreachable"),
    (["--method", "newton"], None),
])
def test_bad_input_exits_2(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if match is None:
        with pytest.raises(SystemExit) as e:
            main(["calibrate", *argv])
        assert e.value.code == 2
        return
    assert main(["calibrate", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / "calib.json").exists()
