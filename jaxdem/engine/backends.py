"""The backend switch: the JAX step or its compiled sibling, chosen once.

    "jax"     `jaxdem.engine.step.step`, pure JAX: any device, any dimension, every
              reduction, differentiable.
    "native"  `jaxdem.engine.native.step`: the same step as one compiled CPU kernel (2D and 3D);
              derivatives through the JAX step; refuses what it does not implement.
    "auto"    "native" where JAX runs on the CPU, the kernel builds and implements the
              dimension, else "jax".

`resolve` turns a name into "jax" or "native" (the driver's `Config` calls it once);
`step_fn`, `forces_fn` and `energy_fn` give the backend's functions, all with the JAX
path's signatures.
"""

from __future__ import annotations

from jaxdem.engine import forces, native, step

BACKENDS = ("auto", "jax", "native")


def resolve(backend: str, dim: int | None = None) -> str:
    """"jax" or "native" for `backend`; dim: the samples' dimension where known ("auto" picks
    the kernel only for a dimension it implements)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend == "auto":
        ok = native.available() and (dim is None or int(dim) in native.DIMS)
        return "native" if ok else "jax"
    if backend == "native" and not native.available():
        raise native.NativeUnavailable(f"the native backend is not available: {native.build_error()}")
    return backend


def step_fn(backend: str):
    """step(state, geo, coef, boundary, cfg) -> state."""
    return native.step if backend == "native" else step.step


def forces_fn(backend: str):
    """particle_forces(u, rot, intact, geo, coef, breaking, reduction) -> (f, tau, intact)."""
    return native.particle_forces if backend == "native" else forces.particle_forces


def energy_fn(backend: str):
    """strain_energy(u, rot, intact, geo, coef) -> Σ U over intact bonds."""
    return native.strain_energy if backend == "native" else forces.strain_energy
