"""A slow dynamic 3D tensile test along z equals the static solve: the apparent modulus
(least-squares slope of σ̄ against ε up to 2e-4) of `tensile_test` on an fcc block
(2 × 2 × 3 cells, 88 DEs, 352 beams), breaking off, ε̇ = 1e6 1/s (the high face crosses
the sample's length in ≈ 1/40 of a wave transit per 1e-5 of strain), against
`static_young` from the static tensile solve, within 1 %. Both the static protocol (a
smooth ramp over t_eq) and the quasistatic one (the static field from t = 0) are run.
"""

import pytest

from jaxdem.sample import fcc_lattice
from jaxdem.tensile.run import tensile_test

BLOCK = fcc_lattice(2, 2, 3)


@pytest.mark.parametrize("protocol", ["quasistatic", "static"])
def test_slow_dynamic_modulus_along_z_is_the_static_modulus(protocol, backend):
    r = tensile_test(BLOCK, strain_rate=1e6, protocol=protocol, breaking=False,
                     max_strain=2.5e-4, axis="z", backend=backend, energies=False)
    s = r.scalars
    assert r.config["loading_axis"] == "z" and s["n_steps"] > 1000
    assert abs(s["apparent_modulus"] / s["static_young"] - 1) < 0.01
