"""Suite-wide settings and fixtures.

- float64 on (importing jaxdem), strict dtype and rank promotion (as diffrax's suite): a
  float32 array meeting a float64 one, or an implicit rank promotion, is an error here
  rather than a silent upcast.
- `backend`: every engine test that takes it runs on the JAX step and, where the C++
  compiler is available, on the compiled kernel (skipped cleanly otherwise).
- `dim`: the implemented dimensions (`jaxdem.dims.DIMS`).
- `@pytest.mark.native`: a test of the compiled kernel itself; skipped without a compiler.
"""

import jax
import pytest

import jaxdem  # noqa: F401  (turns on float64)
from jaxdem import dims
from jaxdem.engine import native

jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

NATIVE = native.available()
NO_NATIVE = f"native backend unavailable: {native.build_error()}"


def pytest_collection_modifyitems(config, items):
    del config
    skip = pytest.mark.skip(reason=NO_NATIVE)
    for item in items:
        if "native" in item.keywords and not NATIVE:
            item.add_marker(skip)


@pytest.fixture(params=["jax", pytest.param("native", marks=pytest.mark.native)])
def backend(request):
    return request.param


@pytest.fixture(params=sorted(dims.DIMS))
def dim(request):
    return request.param


@pytest.fixture(autouse=True)
def _x64():
    assert jax.config.jax_enable_x64
    yield
