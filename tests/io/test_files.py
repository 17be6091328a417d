"""Sample and run files: round trip, every malformed input refused by name, atomic writes."""

import h5py
import numpy as np
import pytest

from jaxdem import io
from jaxdem.sample import Sample, SampleError, triangular_lattice


@pytest.fixture
def lattice():
    return triangular_lattice(6, 5)


def _write_raw(path, s, **override):
    """A sample file written by 'another program', with fields overridden."""
    fields = dict(position=s.position, radius=s.radius, pairs=s.pairs)
    fields.update({k: v for k, v in override.items() if k in fields})
    attrs = dict(format="jaxdem-sample", version=1, dim=2, length=s.length,
                 thickness=s.thickness, de_density=s.de_density)
    attrs.update({k: v for k, v in override.items() if k in attrs})
    with h5py.File(path, "w") as f:
        for k, v in attrs.items():
            if v is not None:
                f.attrs[k] = v
        for k, name in (("position", "particles/position"), ("radius", "particles/radius"),
                        ("pairs", "bonds/pairs")):
            if fields[k] is not None:
                f.create_dataset(name, data=fields[k])
    return path


def test_round_trip(tmp_path, lattice):
    p = io.write_sample(lattice, tmp_path / "s.h5")
    t = io.read_sample(p)
    np.testing.assert_array_equal(t.position, lattice.position)
    np.testing.assert_array_equal(t.pairs, lattice.pairs)
    assert t.de_density == lattice.de_density and t.material_density == 6060.0
    assert t.mean_radius == lattice.mean_radius  # written as an optional attr


def test_foreign_file_following_the_schema_is_accepted(tmp_path, lattice):
    t = io.read_sample(_write_raw(tmp_path / "f.h5", lattice, pairs=lattice.pairs.astype(np.int32)))
    assert t.n_bonds == lattice.n_bonds and t.material_density is None
    assert t.mean_radius == 0.5 * lattice.thickness  # absent: r̄ = t/2 in 2D


def _bad(lattice):
    pos = lattice.position.copy()
    nanpos = pos.copy()
    nanpos[3, 1] = np.nan
    rad = lattice.radius.copy()
    rad[2] = -1e-9
    pairs = lattice.pairs.copy()
    oob = pairs.copy()
    oob[0, 1] = 10**6
    selfb = pairs.copy()
    selfb[0] = [4, 4]
    dup = np.concatenate([pairs, pairs[:1]])
    flipped = pairs.copy()
    flipped[0] = flipped[0, ::-1]
    zero = pos.copy()
    zero[pairs[0, 1]] = zero[pairs[0, 0]]
    return {
        "NaN position": (dict(position=nanpos), "non-finite"),
        "negative radius": (dict(radius=rad), "positive"),
        "bond out of range": (dict(pairs=oob), "out of range"),
        "self bond": (dict(pairs=selfb), "itself"),
        "duplicate bond": (dict(pairs=dup), "duplicate"),
        "i > j": (dict(pairs=flipped), "i < j"),
        "zero-length bond": (dict(position=zero), "zero length"),
        "wrong format": (dict(format="something-else"), "format"),
        "missing radius": (dict(radius=None), "particles/radius"),
        "missing thickness": (dict(thickness=None), "thickness"),
        "wrong dim": (dict(dim=3), "shape"),
        "negative density": (dict(de_density=-1.0), "de_density"),
        "short radius": (dict(radius=rad[:-1]), "radius"),
        "float pairs": (dict(pairs=pairs + 0.5), "integer"),
    }


@pytest.mark.parametrize("case", list(_bad(triangular_lattice(6, 5))))
def test_malformed_sample_is_refused_by_name(tmp_path, lattice, case):
    override, match = _bad(lattice)[case]
    p = _write_raw(tmp_path / "bad.h5", lattice, **override)
    with pytest.raises(SampleError, match=match):
        io.read_sample(p)


def test_not_hdf5_and_missing_file(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_bytes(b"this is not HDF5")
    with pytest.raises(SampleError, match="not a readable HDF5"):
        io.read_sample(p)
    with pytest.raises(SampleError, match="no such file"):
        io.read_sample(tmp_path / "absent.h5")


def test_sample_constructor_validates(lattice):
    with pytest.raises(SampleError, match="no bonds"):
        Sample(position=lattice.position, radius=lattice.radius, pairs=np.zeros((0, 2), int),
               length=lattice.length, thickness=lattice.thickness, de_density=1.0)


def _history(n=5, bad=False):
    h = {k: np.linspace(0, 1, n) for k in io.HISTORY_KEYS}
    if bad:
        h["stress"][2] = np.nan
    return h


def test_run_file_written_atomically_and_never_with_nan(tmp_path):
    p = tmp_path / "run.h5"
    io.write_run(p, {"uts": 1.0}, _history())
    before = p.read_bytes()
    with pytest.raises(ValueError, match="non-finite"):
        io.write_run(p, {"uts": 2.0}, _history(bad=True))
    assert p.read_bytes() == before  # the existing file is untouched
    assert [q.name for q in tmp_path.iterdir()] == ["run.h5"]  # no temporary left behind
    attrs, hist = io.read_run(p)
    assert attrs["format"] == "jaxdem-run" and attrs["uts"] == 1.0
    np.testing.assert_array_equal(hist["stress"], np.linspace(0, 1, 5))
    assert set(hist) == set(io.HISTORY_KEYS)  # in memory: stress_min / stress_max
    with h5py.File(p, "r") as f:  # version 2: the same names in the file
        assert f.attrs["version"] == 2 == io.VERSION
        assert {"stress_min", "stress_max"} <= set(f["history"])
        assert "stress_xmin" not in f["history"]


def test_version_1_run_files_are_read_with_the_new_names_and_newer_ones_refused(tmp_path):
    p = tmp_path / "v1.h5"
    with h5py.File(p, "w") as f:  # as version 1 wrote it: face stresses named after the axis
        f.attrs.update(format="jaxdem-run", version=1, uts=1.0, loading_axis="y")
        for k, v in _history().items():
            f.create_dataset(f"history/{io.file_history_name(k, 'y', version=1)}", data=v)
        assert {"stress_ymin", "stress_ymax"} <= set(f["history"])
    _, hist = io.read_run(p)
    assert set(hist) == set(io.HISTORY_KEYS)
    with h5py.File(p, "a") as f:
        f.attrs["version"] = 3
    with pytest.raises(ValueError, match="run file version 3 is not supported"):
        io.read_run(p)


def test_write_sample_refuses_overwrite_when_asked(tmp_path, lattice):
    p = io.write_sample(lattice, tmp_path / "s.h5")
    with pytest.raises(FileExistsError):
        io.write_sample(lattice, p, overwrite=False)
