"""Velocity Verlet in a pure `step`, a `lax.scan` chunk runner, and the host driver.

    v½ = v + ½Δt a;  u ← u + Δt v½;  (prescribed u_x on X_min, X_max);  a' = F(u)/m;
    v ← v½ + ½Δt a'  (and the same for θ, ω with J); no damping.

A chunk is `records` records of `stride` steps each, jitted once per static `Config`;
parameters and geometry are traced, so new values of E_B, σ_B^f, ρ_DE, Δt, V_max reuse
the compiled chunk. The host driver runs chunks until a stop rule fires, checks that
everything stayed finite, and shows progress.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem import beam, forces, loading
from jaxdem.state import Geometry, Params, State, _dataclass
from jaxdem.units import Units

DTYPES = {"float64": jnp.float64, "float32": jnp.float32}


class NonFiniteError(FloatingPointError):
    """The dynamics produced NaN or inf."""


@dataclasses.dataclass(frozen=True)
class Config:
    """Static configuration (hashed for jit; changing it recompiles).

    units: internal scales; stride: steps per history record; records: records per
    chunk; breaking: evaluate σ_eq and break bonds (False: no σ_eq work at all);
    reduction: "segment_sum", "table", "native" (the compiled CPU step, `jaxdem.native`) or
    "auto" (native where available, else table; resolved here); energies: record the strain energy (one extra
    bond pass per record); precision: "float64" or "float32"; unroll: scan unroll.
    """

    units: Units
    stride: int = 10
    records: int = 50
    breaking: bool = True
    reduction: str = "table"  # gather, no scatter: faster on CPU (bench/step.py)
    energies: bool = True
    precision: str = "float64"
    unroll: int = 1

    def __post_init__(self):
        if self.reduction == "auto":
            object.__setattr__(self, "reduction", forces.resolve_reduction("auto"))
        if self.precision not in DTYPES:
            raise ValueError(f"unknown precision {self.precision!r}; choose float64 or float32")
        if self.reduction not in forces.REDUCTIONS:
            raise ValueError(f"unknown reduction {self.reduction!r}; choose one of {forces.REDUCTIONS}")
        if self.stride < 1 or self.records < 1:
            raise ValueError("stride and records must be >= 1")

    @property
    def dtype(self):
        return DTYPES[self.precision]


@_dataclass
class Coef:
    """Per-run constants derived from `Params` in internal units (computed once per chunk)."""

    inv_m: jax.Array
    inv_J: jax.Array
    mass: jax.Array
    inertia: jax.Array
    EA: jax.Array
    EI: jax.Array
    A: jax.Array
    I: jax.Array
    rb: jax.Array
    strength: jax.Array
    dt: jax.Array
    v_max: jax.Array
    ramp_time: jax.Array
    k_axial: jax.Array  # (M,) E A / L0 per bond (hoisted out of the step)
    k_bend: jax.Array  # (M,) 2 E I / L0 per bond


def coefficients(params: Params, geo: Geometry, units: Units, dtype) -> Coef:
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    E = c(params.beam.young) / units.pressure
    rho = c(params.de_density) / units.density
    m = rho * (4.0 / 3.0 * math.pi) * geo.radius**3
    J = 0.4 * m * geo.radius**2
    rb, A, I = beam.section(c(params.beam.radius_ratio), geo.mean_radius)
    return Coef(inv_m=1.0 / m, inv_J=1.0 / J, mass=m, inertia=J, EA=E * A, EI=E * I,
                A=A, I=I, rb=rb,
                strength=c(params.beam.strength) / units.pressure,
                dt=c(params.dt) / units.time, v_max=c(params.v_max) / units.velocity,
                ramp_time=c(params.ramp_time) / units.time,
                k_axial=E * A / geo.L0, k_bend=2.0 * E * I / geo.L0)


def step(state: State, geo: Geometry, coef: Coef, cfg: Config,
         particle_forces: Callable = forces.particle_forces) -> State:
    """One velocity-Verlet step with the X_min/X_max boundary conditions.

    particle_forces(u, theta, intact, geo, coef, breaking, reduction) -> (f, tau, intact):
    the force evaluation (`jaxdem.sharded` passes one that sums over bond shards).
    reduction="native" with the default force evaluation runs the whole step as one
    compiled kernel call (`jaxdem.native.step`, same arithmetic)."""
    if cfg.reduction == "native" and particle_forces is forces.particle_forces:
        from jaxdem import native
        return native.step(state, geo, coef, cfg)
    dt = coef.dt
    v_half = state.v + 0.5 * dt * state.f * coef.inv_m[:, None]  # half kick
    w_half = state.omega + 0.5 * dt * state.tau * coef.inv_J
    u = state.u + dt * v_half  # drift
    theta = state.theta + dt * w_half
    t = (state.step + 1).astype(dt.dtype) * dt
    U, V = loading.boundary_motion(t, coef.v_max, coef.ramp_time)
    u = u.at[:, 0].set(jnp.where(geo.fix_x, jnp.where(geo.xmax, U, 0.0), u[:, 0]))
    f, tau, intact = particle_forces(u, theta, state.intact, geo, coef, cfg.breaking,
                                     cfg.reduction)
    v = v_half + 0.5 * dt * f * coef.inv_m[:, None]  # half kick
    v = v.at[:, 0].set(jnp.where(geo.fix_x, jnp.where(geo.xmax, V, 0.0), v[:, 0]))
    omega = w_half + 0.5 * dt * tau * coef.inv_J
    return State(u=u, theta=theta, v=v, omega=omega, f=f, tau=tau, intact=intact,
                 step=state.step + 1)


def refresh_forces(state: State, geo: Geometry, coef: Coef, cfg: Config) -> State:
    """Forces of the current configuration (call once before the first step)."""
    f, tau, intact = forces.particle_forces(state.u, state.theta, state.intact, geo, coef,
                                            cfg.breaking, cfg.reduction)
    return dataclasses.replace(state, f=f, tau=tau, intact=intact)


def measure(state: State, geo: Geometry, coef: Coef, cfg: Config, n_bonds0) -> dict:
    """One history record, in SI (DESIGN §3)."""
    un = cfg.units
    t = state.step.astype(coef.dt.dtype) * coef.dt
    U, V = loading.boundary_motion(t, coef.v_max, coef.ramp_time)
    s_min = jnp.sum(jnp.where(geo.xmin, state.f[:, 0], 0.0)) / geo.s0
    s_max = -jnp.sum(jnp.where(geo.xmax, state.f[:, 0], 0.0)) / geo.s0
    ke = 0.5 * (jnp.sum(coef.mass[:, None] * state.v**2) + jnp.sum(coef.inertia * state.omega**2))
    if not cfg.energies:
        se = jnp.zeros((), ke.dtype)
    elif cfg.reduction == "native":  # the kernel's energy pass (the XLA one cost ≈ a step)
        from jaxdem import native
        se = native.strain_energy(state.u, state.theta, state.intact, geo, coef)
    else:
        se = forces.strain_energy(state.u, state.theta, state.intact, geo, coef)
    broken = 1.0 - jnp.sum(state.intact).astype(ke.dtype) / n_bonds0
    return dict(time=t * un.time, strain=U / geo.lx, strain_rate=V / geo.lx / un.time,
                stress_xmin=s_min * un.pressure, stress_xmax=s_max * un.pressure,
                stress=0.5 * (s_min + s_max) * un.pressure, broken_ratio=broken,
                kinetic_energy=ke * un.energy, strain_energy=se * un.energy)


TRACE_COUNT = {"chunk": 0}  # incremented at trace time: tests check for recompiles


def _chunk(state: State, geo: Geometry, params: Params, n_bonds0, cfg: Config):
    TRACE_COUNT["chunk"] += 1
    coef = coefficients(params, geo, cfg.units, cfg.dtype)

    def advance(s, _):
        return step(s, geo, coef, cfg), None

    def record(s, _):
        s, _ = jax.lax.scan(advance, s, None, length=cfg.stride, unroll=cfg.unroll)
        return s, measure(s, geo, coef, cfg, n_bonds0)

    return jax.lax.scan(record, state, None, length=cfg.records)


run_chunk = jax.jit(_chunk, static_argnames=("cfg",), donate_argnums=(0,))
_COMPILED: dict = {}


def as_params(params: Params) -> Params:
    """Params with every leaf a float64 array, so the compiled signature never changes."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), params)


def compiled_chunk(state, geo, params, n_bonds0, cfg: Config):
    """(executable, compile seconds) for these shapes and `cfg`; compiles at most once."""
    args = (state, geo, params, n_bonds0)
    leaves, tree = jax.tree_util.tree_flatten(args)
    key = (cfg, tree, tuple((x.shape, str(x.dtype)) for x in leaves))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    exe = run_chunk.lower(*args, cfg=cfg).compile()
    if len(_COMPILED) >= 16:
        _COMPILED.pop(next(iter(_COMPILED)))
    _COMPILED[key] = exe
    return exe, time.perf_counter() - t0


@jax.jit
def _finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)
              if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(leaves))


def initial_state(state: State, geo: Geometry, params: Params, cfg: Config) -> State:
    coef = coefficients(params, geo, cfg.units, cfg.dtype)
    return jax.jit(refresh_forces, static_argnames=("cfg",))(state, geo, coef, cfg)


@dataclasses.dataclass
class Trajectory:
    history: dict  # SI arrays (T,)
    state: State
    n_steps: int
    compile_time_s: float
    run_time_s: float
    stop_reason: str


def simulate(state: State, geo: Geometry, params: Params, cfg: Config, max_steps: int,
             stop: Callable[[dict], str | None] | None = None, progress: bool = False,
             n_bonds0: int | None = None, compile: Callable | None = None) -> Trajectory:
    """Run chunks until `stop(history)` returns a reason or `max_steps` are done.

    compile(state, geo, params, n_bonds0, cfg) -> (executable, seconds): the chunk runner
    (default `compiled_chunk`; `jaxdem.sharded` passes its bond-sharded one).
    Raises NonFiniteError naming the first record (step) that went non-finite.
    """
    n_bonds0 = jnp.asarray(geo.n_bonds if n_bonds0 is None else n_bonds0, cfg.dtype)
    params = as_params(params)
    exe, compile_time = (compile or compiled_chunk)(state, geo, params, n_bonds0, cfg)
    per_chunk = cfg.stride * cfg.records
    n_chunks = max(1, math.ceil(max_steps / per_chunk))
    chunks, run_time, reason = [], 0.0, "max_steps"
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=n_chunks * per_chunk, unit="step", delay=2.0, leave=False)
    try:
        for k in range(n_chunks):
            t0 = time.perf_counter()
            new_state, hist = exe(state, geo, params, n_bonds0)
            jax.block_until_ready(hist)
            run_time += time.perf_counter() - t0
            hist = jax.tree_util.tree_map(np.asarray, hist)
            if not (bool(_finite(new_state)) and all(np.all(np.isfinite(v)) for v in hist.values())):
                bad = min(int(np.argmin(np.isfinite(v))) if not np.all(np.isfinite(v)) else cfg.records
                          for v in hist.values())
                first = k * per_chunk + (bad + 1) * cfg.stride
                raise NonFiniteError(
                    f"the simulation became non-finite (NaN/inf) by step {first} "
                    f"(t = {first * float(params.dt):.4g} s); nothing was written. "
                    "Reduce the time-step fraction or check the parameters.")
            state = new_state
            chunks.append(hist)
            if bar is not None:
                bar.update(per_chunk)
            if stop is not None:
                so_far = {key: np.concatenate([c[key] for c in chunks]) for key in hist}
                r = stop(so_far)
                if r:
                    reason = r
                    break
    finally:
        if bar is not None:
            bar.close()
    history = {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}
    n_steps = len(chunks) * per_chunk
    return Trajectory(history=history, state=state, n_steps=n_steps,
                      compile_time_s=compile_time, run_time_s=run_time, stop_reason=reason)
