"""Vmapped batches equal the loop of single runs; padding is inert; early exit saves
work and changes nothing; sharded equals unsharded (two host devices, in a subprocess)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxdem import defaults, io
from jaxdem.engine.state import BeamParams
from jaxdem.sample import triangular_lattice
from jaxdem.tensile import batch
from jaxdem.tensile.run import tensile_test

POROUS = io.read_sample(defaults.sample_path("porous"))
KW = dict(strain_rate=1e7, protocol="quasistatic", max_strain=1.0e-3)
STRENGTHS = (3e9, 4e9, 5e9)
LAT_A, LAT_B = triangular_lattice(24, 20), triangular_lattice(21, 19)
LKW = dict(strain_rate=1e7, protocol="linear", max_strain=2.5e-3)


def _same(a, b, rtol):
    for k in a.history:
        np.testing.assert_allclose(b.history[k], a.history[k], rtol=rtol,
                                   atol=rtol * np.abs(a.history[k]).max(), err_msg=k)
    for k in ("uts", "strain_at_uts", "apparent_modulus", "broken_ratio", "n_steps"):
        assert b.scalars[k] == pytest.approx(a.scalars[k], rel=rtol), k
    np.testing.assert_array_equal(np.asarray(b.state.intact), np.asarray(a.state.intact))


@pytest.fixture(scope="module")
def loop():
    return [tensile_test(POROUS, beam=BeamParams(strength=s), **KW) for s in STRENGTHS]


def test_vmapped_batch_equals_the_loop_of_single_runs(loop):
    members = [batch.prepare(POROUS, beam=BeamParams(strength=s), **KW) for s in STRENGTHS]
    res, stats = batch.run(members, shard=False)
    assert stats.batch_sizes[0] == 3
    for a, b in zip(loop, res):
        _same(a, b, 1e-9)  # measured: equal to 1e-15
    assert len({r.scalars["uts"] for r in res}) == 3  # the members really differ


def test_padded_members_of_different_samples_equal_their_single_runs():
    members = [batch.prepare(LAT_A, **LKW), batch.prepare(LAT_B, **LKW)]
    assert members[0].sample.n_particles > members[1].sample.n_particles
    res, _ = batch.run(members, shard=False)
    for sample, r in zip((LAT_A, LAT_B), res):
        assert r.scalars["broken_ratio"] > 0.01  # they do break
        _same(tensile_test(sample, **LKW), r, 1e-9)


def test_early_exit_drops_broken_members_and_changes_nothing():
    members = [batch.prepare(LAT_A, beam=BeamParams(strength=s), **LKW) for s in (2e9, 6e9)]
    a, sa = batch.run(members, shard=False, early_exit=True, stop="vanished")
    b, sb = batch.run(members, shard=False, early_exit=False, stop="vanished")
    steps = [r.scalars["n_steps"] for r in a]
    assert steps[0] < steps[1]  # the weak one breaks first
    assert sa.lane_steps < sb.lane_steps and sa.member_steps == sb.member_steps
    assert min(sa.batch_sizes) == 1 and min(sb.batch_sizes) == 2
    for x, y in zip(a, b):
        _same(x, y, 1e-12)  # batch sizes 1 and 2 compile apart: last-bit differences


SHARD_SCRIPT = r"""
import json, jax, numpy as np
from jaxdem.engine.state import BeamParams
from jaxdem.sample import triangular_lattice
from jaxdem.tensile import batch
s = triangular_lattice(24, 20)
kw = dict(strain_rate=1e7, protocol="linear", max_strain=2.5e-3)
ms = [batch.prepare(s, beam=BeamParams(strength=x), **kw) for x in (3e9, 3.5e9, 4e9)]
a, sa = batch.run(ms, shard=True)
b, sb = batch.run(ms, shard=False)
print(json.dumps(dict(devices=jax.device_count(), sa=sa.devices, sizes=sa.batch_sizes[0],
    diff=max(float(np.max(np.abs(x.history["stress"] - y.history["stress"]))) for x, y in zip(a, b)),
    uts=[x.scalars["uts"] for x in a], uts_b=[y.scalars["uts"] for y in b])))
"""


def test_sharded_over_two_host_devices_equals_unsharded():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run([sys.executable, "-c", SHARD_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["devices"] == 2 and r["sa"] == 2
    assert r["sizes"] == 4  # 3 members padded to a multiple of the 2 devices
    assert r["diff"] <= 1e-9 * max(r["uts"])
    np.testing.assert_allclose(r["uts"], r["uts_b"], rtol=1e-12)


def test_bad_stop_rule_is_refused():
    with pytest.raises(ValueError, match="stop rule"):
        batch.run([batch.prepare(POROUS, **KW)], stop="bogus")
