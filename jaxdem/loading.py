"""Loading of the tensile test: the X_max velocity program and the initial velocity fields.

X_min DEs hold u_x = 0; X_max DEs move with u_x(t) = ∫V_x dt. The static protocol (V0)
ramps V_x = V_max·½[1 − cos(πt/Δt_r)] for t ≤ Δt_r, then V_max (DESIGN §3; the paper's
eq. 17 misprints 2πt/Δt). With Δt_r = 0 the boundary moves at V_max from t = 0, which
the linear (VL), heterogeneous (VH) and quasistatic protocols use together with a
non-zero initial velocity field. The ramp time is traced, so all protocols share one
compiled step.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

PROTOCOLS = ("static", "linear", "quasistatic", "heterogeneous")


def check_protocol(name: str) -> str:
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; choose one of {', '.join(PROTOCOLS)}")
    return name


def boundary_motion(t, v_max, ramp_time):
    """(U(t), V(t)): X_max displacement and velocity (any consistent units)."""
    tr = jnp.maximum(ramp_time, jnp.finfo(jnp.asarray(t).dtype).tiny)
    s = jnp.pi * jnp.minimum(t, tr) / tr
    ramping = t < ramp_time
    V = jnp.where(ramping, 0.5 * v_max * (1.0 - jnp.cos(s)), v_max)
    U = jnp.where(ramping, v_max * (0.5 * t - 0.5 * tr / jnp.pi * jnp.sin(s)),
                  v_max * (t - 0.5 * ramp_time))
    return U, V


def linear_field(x0: np.ndarray, v_max: float) -> np.ndarray:
    """VL (eq. 18): v_x = V_max (x − X_min)/(X_max − X_min), v_y = 0 (same units as v_max)."""
    x = x0[:, 0]
    v = np.zeros_like(x0)
    v[:, 0] = v_max * (x - x.min()) / (x.max() - x.min())
    return v
