"""What a tensile record measures (docs/model.md §5): the face stresses, σ̄, ε and ε̇.

σ_min = (axis force from the beams on the low face)/S0, σ_max = −(the same on the high
face)/S0, both > 0 in tension; σ̄ = ½(σ_min + σ_max); ε = U/L, ε̇ = V/L along the
loading axis. `face_stresses` is the one definition of the boundary stress: the
dynamic records, the static solve and the calibration objectives all call it.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdem.engine.state import pytree_dataclass


def face_stresses(f_axis, low, high, section):
    """(σ_min, σ_max) from the axis component of the beam forces on the DEs `f_axis`
    (N,), the face masks and the section S0 (any consistent units; numpy or JAX)."""
    s_min = jnp.sum(jnp.where(low, f_axis, 0.0)) / section
    s_max = -jnp.sum(jnp.where(high, f_axis, 0.0)) / section
    return s_min, s_max


@pytree_dataclass
class Probe:
    """The traced data a record reads [internal units]: the face masks (N,), the section
    S0 and the length L along the loading axis."""

    low: object
    high: object
    section: object
    length: object


def record(state, boundary, coef, units, t) -> dict:
    """The tensile quantities of one record [SI] (a `Boundary.record`)."""
    p = boundary.probe
    c = lambda x: jnp.asarray(x, t.dtype)  # noqa: E731
    U, V = boundary.motion(t, units)
    s_min, s_max = face_stresses(state.f[:, boundary.axis], p.low, p.high, c(p.section))
    L = c(p.length)
    return dict(strain=U / L, strain_rate=V / L / units.time, stress_min=s_min * units.pressure,
                stress_max=s_max * units.pressure, stress=0.5 * (s_min + s_max) * units.pressure)
