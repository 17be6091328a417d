"""jaxdem: a differentiable beam-lattice discrete-element simulator on JAX.

Importing jaxdem turns on ``jax_enable_x64`` — the one place the library touches JAX's
precision flags. Float64 is the default everywhere; float32 runs are asked for explicitly
(``precision="float32"``) and cast their arrays themselves.

Layers, each importing only those before it: `units`, `defaults` · `sample` (host-side
geometry) · `dims` (what depends on the dimension) · `engine` (state, bond pass, step,
backends, driver, batches) · `statics` (linear solves, Δt limits) · `io.files` (HDF5) ·
`tensile` (the experiment) · `io.vtkhdf`, `viz` · `calibration` · `cli`
(docs/engine.md). The model is described in docs/model.md.
"""

import jax

jax.config.update("jax_enable_x64", True)

from jaxdem.version import __version__  # noqa: E402
from jaxdem.engine.state import BeamParams  # noqa: E402
from jaxdem.sample import Sample, SampleError, triangular_lattice  # noqa: E402
from jaxdem.tensile import fit_kimberley, sweep, tensile_test  # noqa: E402

__all__ = ["BeamParams", "Sample", "SampleError", "fit_kimberley", "sweep", "tensile_test",
           "triangular_lattice", "__version__"]
