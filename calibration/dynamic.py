"""E from the dynamic tensile test, differentiable: `jax.grad` through the Verlet scan.

The run is the engine's own chunk (`jaxdem.engine.driver.chunk`, the JAX backend, no
breaking) under the
quasistatic protocol: initial velocity V_max × the static field per unit boundary
displacement, X_max at V_max from t = 0, for `strain`/ε̇ of simulated time. E is the
least-squares slope of σ̄ against ε over the records (as `jaxdem.tensile.analysis`).

Held fixed (not differentiated): Δt (from the reference beam, so the step count does not
change with the parameters) and the initial velocity field (computed at the reference λ).
Both are protocol choices; the FD checks hold them fixed too.

Memory in reverse mode: `checkpoint="none"` stores every step's residuals;
`"step"` stores one carry per step; `"record"` (default) stores one carry per record and
recomputes one record's steps in the backward pass (≈ one extra forward run).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem import defaults
from jaxdem.engine import driver
from jaxdem.engine.beam import coefficients
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.engine.step import refresh_forces
from jaxdem.sample.base import Sample
from jaxdem.statics import stability
from jaxdem.tensile import run as tensile, static as statics
from jaxdem.tensile.loading import make_boundary
from jaxdem.units import Units

CHECKPOINTS = driver.CHECKPOINTS


@dataclasses.dataclass
class DynamicModulus:
    """Callable log-parameters [log E_B, log λ] → E [Pa]; see the module docstring."""

    fn: object  # the pure function
    n_steps: int
    stride: int
    dt: float
    strain: np.ndarray  # (records,) strains of the records

    def __call__(self, log_params):
        return self.fn(log_params)


def dynamic_modulus(sample: Sample, *, beam: BeamParams = BeamParams(), strain: float = 2e-4,
                    strain_rate: float = 1e6, dt_fraction: float = defaults.DT_FRACTION,
                    stride: int = 8, n_steps: int | None = None,
                    checkpoint: str = "record") -> DynamicModulus:
    """Build the differentiable dynamic-modulus objective of `sample` (see module doc).

    beam: reference beam (fixes Δt and the initial field) [SI]; strain: last strain of
    the fit; strain_rate: ε̇ [1/s]; n_steps: override the step count (short test runs).
    """
    if checkpoint not in CHECKPOINTS:
        raise ValueError(f"checkpoint must be one of {CHECKPOINTS}, got {checkpoint!r}")
    young, lam = float(beam.young), float(beam.radius_ratio)
    rho_de = sample.de_density
    dt, _ = stability.time_step(sample, young, lam, rho_de, dt_fraction)
    lx = float(sample.extent()[0])
    v_max = strain_rate * lx
    if n_steps is None:
        n_steps = math.ceil(strain / strain_rate / dt)
    records = max(3, math.ceil(n_steps / stride))
    units = Units.for_sample(sample.mean_radius, sample.de_density)
    cfg = driver.Config(units=units, stride=stride, records=records, breaking=False,
                        energies=False, backend="jax", checkpoint=checkpoint)
    geo = make_geometry(sample, units, cfg.dtype)
    boundary = driver.as_boundary(make_boundary(sample, units, v_max=v_max, ramp_time=0.0))
    v0, w0 = tensile.initial_velocity("quasistatic", sample, units, v_max,
                                      statics.tensile(sample, young, lam))
    state0 = dataclasses.replace(rest_state(geo, cfg.dtype), v=jnp.asarray(v0), omega=jnp.asarray(w0))
    eps = strain_rate * dt * stride * np.arange(1, records + 1)
    de = jnp.asarray(eps - eps.mean())
    n_bonds0 = jnp.asarray(geo.n_bonds, cfg.dtype)

    def fn(log_params):
        b = BeamParams(young=jnp.exp(log_params[0]), poisson=beam.poisson,
                       radius_ratio=jnp.exp(log_params[1]), strength=beam.strength)
        params = Params(beam=b, de_density=rho_de, dt=dt)
        s = refresh_forces(state0, geo, coefficients(params, geo, units, cfg.dtype), cfg)
        _, hist = driver.chunk(s, geo, params, boundary, n_bonds0, cfg)
        sig = hist["stress"]
        return jnp.sum(de * (sig - sig.mean())) / jnp.sum(de * de)

    return DynamicModulus(fn=fn, n_steps=records * stride, stride=stride, dt=dt, strain=eps)


def gradient_memory(objective: DynamicModulus, log_params) -> dict:
    """Compiled temporary memory [bytes] of the value and of `jax.grad` (XLA's estimate),
    with the compiled gradient under "grad_fn"."""
    x = jnp.asarray(log_params, jnp.float64)
    out = {}
    for name, f in (("value", objective.fn), ("grad", jax.grad(objective.fn))):
        exe = jax.jit(f).lower(x).compile()
        mem = exe.memory_analysis()
        out[name] = int(mem.temp_size_in_bytes) if mem is not None else -1
        out[name + "_fn"] = exe
    return out
