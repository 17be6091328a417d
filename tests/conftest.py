import jaxdem  # noqa: F401  (turns on float64)
import jax
import pytest


@pytest.fixture(autouse=True)
def _x64():
    assert jax.config.jax_enable_x64
    yield
