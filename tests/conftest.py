"""Suite-wide settings and fixtures.

- float64 on (importing jaxdem), strict dtype and rank promotion (as diffrax's suite): a
  float32 array meeting a float64 one, or an implicit rank promotion, is an error here
  rather than a silent upcast.
- `backend`: every engine test that takes it runs on the JAX step and, where the C++
  compiler is available, on the compiled kernel (skipped cleanly otherwise).
- `dim`: the implemented dimensions (`jaxdem.dims.DIMS`).
- `@pytest.mark.native`: a test of the compiled kernel itself; skipped without a compiler.
- JAX's persistent compilation cache (`$JAX_COMPILATION_CACHE_DIR`, else
  ~/.cache/jaxdem/jax-tests): the suite is dominated by XLA compilations, and a rerun (or
  the CI's second, compiler-less pass, or a CLI test's subprocess) reuses them — measured
  80 → 38 s on the 3D test files. It changes no number: entries are keyed on the program,
  the compile options and the jax version.
"""

import os
from pathlib import Path

import jax
import pytest

import jaxdem  # noqa: F401  (turns on float64)
from jaxdem import dims
from jaxdem.engine import native

if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    _cache = Path.home() / ".cache" / "jaxdem" / "jax-tests"
    try:
        _cache.mkdir(parents=True, exist_ok=True)
        os.environ["JAX_COMPILATION_CACHE_DIR"] = str(_cache)  # the CLI tests' subprocesses too
        jax.config.update("jax_compilation_cache_dir", str(_cache))
    except OSError:  # read-only home: no cache, only slower
        pass
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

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
