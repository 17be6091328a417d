"""jaxdem: a differentiable beam-lattice discrete-element simulator on JAX.

Importing jaxdem turns on ``jax_enable_x64`` — the one place the library touches JAX's
precision flags. Float64 is the default everywhere; float32 runs are asked for explicitly
(``precision="float32"``) and cast their arrays themselves.
"""

import jax

jax.config.update("jax_enable_x64", True)

from jaxdem.sample import Sample, SampleError, triangular_lattice  # noqa: E402

__version__ = "0.1.0"

from jaxdem.kimberley import fit_kimberley  # noqa: E402
from jaxdem.sweep import sweep  # noqa: E402

__all__ = ["Sample", "SampleError", "fit_kimberley", "sweep", "triangular_lattice", "__version__"]
