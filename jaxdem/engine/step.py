"""One velocity-Verlet step, pure: the JAX backend.

    v½ = v + ½Δt a;  u ← u + Δt v½;  (prescribed DOFs of the boundary);  a' = F(u)/m;
    v ← v½ + ½Δt a'  (and the same for the rotation and spin, through the dimension);
    no damping (docs/model.md §4).

The step knows no backend and no experiment: the boundary says which DOFs are
prescribed, `particle_forces` is the force pass (`jaxdem.engine.sharded` passes one that
sums over bond shards). The compiled sibling with the same signature is
`jaxdem.engine.native.step`.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from jaxdem import dims
from jaxdem.engine import forces
from jaxdem.engine.beam import Coef
from jaxdem.engine.boundary import Boundary
from jaxdem.engine.state import Geometry, State


def step(state: State, geo: Geometry, coef: Coef, boundary: Boundary, cfg,
         particle_forces: Callable = forces.particle_forces) -> State:
    """One step. cfg: the static `jaxdem.engine.driver.Config` (breaking, reduction, units)."""
    d = dims.of(geo.dim)
    dt = coef.dt
    v_half = state.v + 0.5 * dt * state.f * coef.inv_m[:, None]  # half kick
    w_half = d.kick_spin(state.omega, state.tau, coef.inv_J, dt)
    t = (state.step + 1).astype(dt.dtype) * dt
    U, V = boundary.motion(t, cfg.units)
    u = boundary.impose(state.u + dt * v_half, U)  # drift, then the prescribed DOFs
    rot = d.drift_rotation(state.rot, w_half, dt)
    f, tau, intact = particle_forces(u, rot, state.intact, geo, coef, cfg.breaking, cfg.reduction)
    v = boundary.impose(v_half + 0.5 * dt * f * coef.inv_m[:, None], V)  # half kick
    omega = d.kick_spin(w_half, tau, coef.inv_J, dt)
    return State(u=u, rot=rot, v=v, omega=omega, f=f, tau=tau, intact=intact, step=state.step + 1)


def refresh_forces(state: State, geo: Geometry, coef: Coef, cfg) -> State:
    """Forces of the current configuration (call once before the first step)."""
    f, tau, intact = forces.particle_forces(state.u, state.rot, state.intact, geo, coef,
                                            cfg.breaking, cfg.reduction)
    return dataclasses.replace(state, f=f, tau=tau, intact=intact)
