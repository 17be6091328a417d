"""The dynamic uniaxial tensile test (DESIGN §3) as one call: `tensile_test(sample, ...)`.

It checks the inputs, derives ρ_DE, Δt (refusing unstable fractions) and the equilibrium
time from a static solve, builds the initial field of the chosen protocol, runs the
chunked Verlet driver until the sample is broken or a user limit is reached, and returns
the history with the derived scalars. `write_run_file` stores it (DESIGN §4).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np

from jaxdem import integrate, io, loading, measure, stability, statics
from jaxdem.sample.base import Sample
from jaxdem.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.units import Units

EQUILIBRIUM_TRANSITS = 4  # n in t_eq = n L_x / C0
TARGET_RECORDS = 2000  # default history length up to the strain limit
RECORDS_PER_CHUNK = 64  # host checks (stop rules, finiteness, progress) every 64 records


@dataclasses.dataclass
class TensileResult:
    history: dict  # SI arrays (T,), DESIGN §4 names
    scalars: dict  # uts, strain_at_uts, ..., wall_time_s
    config: dict  # every parameter of the run
    state: integrate.State  # final state (internal units)
    units: Units


def _positive(name, value):
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def check_beam(beam: BeamParams) -> BeamParams:
    _positive("beam Young's modulus", beam.young)
    _positive("beam radius ratio", beam.radius_ratio)
    _positive("beam strength", beam.strength)
    nu = float(beam.poisson)
    if not (math.isfinite(nu) and -1.0 < nu < 0.5):
        raise ValueError(f"beam Poisson ratio must lie in (-1, 0.5), got {beam.poisson!r}")
    return beam


def de_density(sample: Sample, density: float | None) -> float:
    """ρ_DE for a dense-material density ρ (None: the sample's own ρ_DE) [kg/m³]."""
    if density is None:
        return sample.de_density
    rho = _positive("density", density)
    if sample.material_density is not None:
        return sample.de_density * rho / sample.material_density
    return rho * sample.volume / sample.de_volume.sum()  # a foreign file: taken as dense


def _stride(n_steps: int) -> int:
    """A power of two giving about TARGET_RECORDS records (few distinct compilations)."""
    return 1 << max(0, math.ceil(math.log2(max(1.0, n_steps / TARGET_RECORDS))))


def initial_velocity(protocol: str, sample: Sample, units: Units, v_max: float,
                     static: statics.StaticResult, *, beam: BeamParams | None = None,
                     de_density: float | None = None,
                     dt_fraction: float = stability.DEFAULT_DT_FRACTION,
                     precision: str = "float64", info: dict | None = None):
    """(v (N, 2), ω (N,)) of the protocol at t = 0, internal units.

    heterogeneous needs `beam` and `de_density` (its preliminary run); its force-balance
    diagnostics go into `info` (a dict) when given.
    """
    n = sample.n_particles
    if protocol == "static":
        return np.zeros((n, 2)), np.zeros(n)
    if protocol == "linear":
        return loading.linear_field(sample.position, v_max) / units.velocity, np.zeros(n)
    if protocol == "quasistatic":  # V_max × the static field per unit X_max displacement
        from jaxdem import protocols
        f = protocols.quasistatic_field(sample, beam, static)
        return v_max * f.velocity / units.velocity, v_max * f.spin * units.time
    if protocol == "heterogeneous":  # the study's preliminary run at 0.01 m/s (eq. 19)
        from jaxdem import protocols
        beam = BeamParams() if beam is None else beam
        rho_de = sample.de_density if de_density is None else de_density
        f = protocols.heterogeneous_field(sample, beam, rho_de, dt_fraction=dt_fraction,
                                          precision=precision)
        if info is not None:
            info.update(protocols.diagnostic_scalars(f))
        return v_max * f.velocity / units.velocity, v_max * f.spin * units.time
    raise ValueError(f"protocol {protocol!r} is not available; choose one of {loading.PROTOCOLS}")


@dataclasses.dataclass
class Plan:
    """One prepared tensile run (host side): everything derived before the first step.
    Times [s], rates [1/s], SI throughout; v0, w0 the protocol's initial field."""

    sample: Sample
    strain_rate: float
    protocol: str
    beam: BeamParams
    density: float | None
    de_density: float
    dt: float
    dt_critical: float
    static: statics.StaticResult
    t_eq: float
    wave_speed: float
    lx: float
    rho: float
    ramp_time: float
    v_max: float
    n_limit: int
    max_strain: float
    max_steps: int | None
    max_time: float | None
    dt_fraction: float
    v0: np.ndarray  # (N, 2) [m/s]
    w0: np.ndarray  # (N,) [rad/s]
    field_info: dict
    label: str = ""

    def stop_window(self, stride: int) -> int:
        """Records in one t_eq (at least 10): the broken-sample rule's averaging window."""
        return max(10, math.ceil(self.t_eq / (stride * self.dt)))


def prepare(sample: Sample, *, strain_rate: float = 1e6, protocol: str = "static",
            beam: BeamParams = BeamParams(), density: float | None = None,
            breaking: bool = True, max_strain: float | None = None,
            max_steps: int | None = None, max_time: float | None = None,
            dt_fraction: float = stability.DEFAULT_DT_FRACTION, precision: str = "float64",
            ramp_time: float | None = None, label: str = "") -> Plan:
    """Check the inputs and derive ρ_DE, Δt, the static E, t_eq, the ramp, V_max, the step
    limit and the protocol's initial field (arguments as `tensile_test`)."""
    loading.check_protocol(protocol)
    rate = _positive("strain rate", strain_rate)
    beam = check_beam(beam)
    rho_de = de_density(sample, density)
    if max_strain is None:
        max_strain = 5e-3 if breaking else 3e-4
    max_strain = _positive("max strain", max_strain)
    if max_steps is not None and int(max_steps) < 1:
        raise ValueError(f"max steps must be >= 1, got {max_steps!r}")
    young, lam = float(beam.young), float(beam.radius_ratio)
    dt, dtc = stability.time_step(sample, young, lam, rho_de, dt_fraction)
    static = statics.tensile(sample, young, lam)
    lx = float(sample.extent()[0])
    rho = rho_de * sample.de_volume.sum() / sample.volume
    c0 = math.sqrt(static.young / rho)
    t_eq = EQUILIBRIUM_TRANSITS * lx / c0
    if ramp_time is None:
        ramp_time = t_eq if protocol == "static" else 0.0
    elif protocol != "static" and ramp_time:
        raise ValueError(f"a velocity ramp applies to the static protocol only, not {protocol!r}")
    v_max = rate * lx
    t_limit = max_strain / rate + 0.5 * ramp_time
    if max_time is not None:
        t_limit = min(t_limit, _positive("max time", max_time))
    n_limit = math.ceil(t_limit / dt)
    if max_steps is not None:
        n_limit = min(n_limit, int(max_steps))
    units = Units.for_sample(sample.mean_radius, sample.de_density)
    info: dict = {}
    v0, w0 = initial_velocity(protocol, sample, units, v_max, static, beam=beam,
                              de_density=rho_de, dt_fraction=dt_fraction,
                              precision=precision, info=info)
    return Plan(sample=sample, strain_rate=rate, protocol=protocol, beam=beam, density=density,
                de_density=rho_de, dt=dt, dt_critical=dtc, static=static, t_eq=t_eq,
                wave_speed=c0, lx=lx, rho=rho, ramp_time=float(ramp_time), v_max=v_max,
                n_limit=int(n_limit), max_strain=max_strain, max_steps=max_steps,
                max_time=max_time, dt_fraction=float(dt_fraction),
                v0=np.asarray(v0) * units.velocity, w0=np.asarray(w0) / units.time,
                field_info=info, label=label)


def tensile_test(sample: Sample, *, strain_rate: float = 1e6, protocol: str = "static",
                 beam: BeamParams = BeamParams(), density: float | None = None,
                 breaking: bool = True, max_strain: float | None = None,
                 max_steps: int | None = None, max_time: float | None = None,
                 dt_fraction: float = stability.DEFAULT_DT_FRACTION,
                 precision: str = "float64", record_every: int | None = None,
                 ramp_time: float | None = None, reduction: str = "auto",
                 stop_when_broken: bool = True, energies: bool = True,
                 progress: bool = False) -> TensileResult:
    """Dynamic uniaxial tension of `sample` along x.

    strain_rate: ε̇ = V_max/L_x [1/s]; protocol: static | linear | quasistatic; beam: beam
    parameters [SI]; density: macroscopic density of the dense material [kg/m³] (None:
    the sample's ρ_DE); max_strain: stop at this strain (default 5e-3, 3e-4 without
    breaking); max_steps / max_time [s]: further limits; dt_fraction: Δt/Δt_c;
    record_every: steps per history record (default: ≈ 2000 records); ramp_time: the
    static protocol's rise time [s] (default t_eq); energies: record the strain energy
    (one extra bond pass per record; False records zeros); reduction: the force pass
    (`integrate.Config`; "auto": the compiled CPU kernel where available, else "table").
    """
    wall0 = time.perf_counter()
    plan = prepare(sample, strain_rate=strain_rate, protocol=protocol, beam=beam,
                   density=density, breaking=breaking, max_strain=max_strain,
                   max_steps=max_steps, max_time=max_time, dt_fraction=dt_fraction,
                   precision=precision, ramp_time=ramp_time)
    beam, rho_de, dt, dtc, static = plan.beam, plan.de_density, plan.dt, plan.dt_critical, plan.static
    rate, lx, rho, c0, t_eq = plan.strain_rate, plan.lx, plan.rho, plan.wave_speed, plan.t_eq
    ramp_time, v_max, n_limit, max_strain = plan.ramp_time, plan.v_max, plan.n_limit, plan.max_strain
    young, lam = float(beam.young), float(beam.radius_ratio)
    stride = int(record_every) if record_every else _stride(n_limit)
    records = RECORDS_PER_CHUNK  # fixed, so only the stride can change the compiled chunk

    units = Units.for_sample(sample.mean_radius, sample.de_density)
    cfg = integrate.Config(units=units, stride=stride, records=records, breaking=breaking,
                           reduction=reduction, precision=precision, energies=energies)
    geo = make_geometry(sample, units, cfg.dtype)
    params = Params(beam=beam, de_density=rho_de, dt=dt, v_max=v_max, ramp_time=ramp_time)
    field_info = plan.field_info
    state = dataclasses.replace(rest_state(geo, cfg.dtype),
                                v=jnp.asarray(plan.v0 / units.velocity, cfg.dtype),
                                omega=jnp.asarray(plan.w0 * units.time, cfg.dtype))
    state = integrate.initial_state(state, geo, params, cfg)

    def stop(h):
        if stop_when_broken and breaking:
            return measure.broken_stop(h, settle=plan.stop_window(stride))
        return None

    traj = integrate.simulate(state, geo, params, cfg, n_limit, stop=stop, progress=progress)
    hist = traj.history
    keep = np.arange(1, hist["time"].size + 1) * stride <= max(n_limit, stride)
    if traj.stop_reason == "max_steps" and not keep.all():  # trim the last chunk's overshoot
        hist = {k: v[keep] for k, v in hist.items()}
    n_steps = hist["time"].size * stride
    reason = traj.stop_reason if traj.stop_reason != "max_steps" else (
        "max_steps" if max_steps is not None and n_limit == int(max_steps) else "limit")
    scalars = dict(measure.peak(hist), apparent_modulus=measure.apparent_modulus(hist),
                   broken_ratio=float(hist["broken_ratio"][-1]), n_steps=int(n_steps),
                   dt=dt, dt_critical=dtc, static_young=static.young,
                   static_poisson=static.poisson, t_eq=t_eq, wave_speed=c0,
                   compile_time_s=traj.compile_time_s,
                   step_time_s=traj.run_time_s / max(traj.n_steps, 1),
                   wall_time_s=time.perf_counter() - wall0, stop_reason=reason)
    from jaxdem import analysis
    scalars.update(analysis.equilibrium_scalars(hist, scalars, lx=lx, density=rho,
                                                young=static.young, t_eq=t_eq))
    scalars.update(field_info)
    config = dict(strain_rate=rate, protocol=protocol, beam_young=young,
                  beam_poisson=float(beam.poisson), beam_radius_ratio=lam,
                  beam_strength=float(beam.strength), density=density, de_density=rho_de,
                  breaking=bool(breaking), max_strain=max_strain, max_steps=max_steps,
                  max_time=max_time, dt_fraction=float(dt_fraction), precision=precision,
                  record_every=stride, ramp_time=ramp_time, reduction=cfg.reduction, energies=energies,
                  v_max=v_max, n_particles=sample.n_particles, n_bonds=sample.n_bonds)
    return TensileResult(history=hist, scalars=scalars, config=config, state=traj.state,
                         units=units)


def write_run_file(result: TensileResult, path, sample_path=None, sample_sha256=None) -> None:
    """Write `result` as a run file (DESIGN §4), atomically."""
    from jaxdem import __version__
    attrs = dict(result.config)
    attrs.update(result.scalars)
    attrs["sample_file"] = str(sample_path) if sample_path else "embedded"
    attrs["sample_sha256"] = sample_sha256 or (io.sha256(sample_path) if sample_path else "")
    attrs["package_version"] = __version__
    snaps = [dict(displacement=np.asarray(result.state.u) * result.units.length,
                  rotation=np.asarray(result.state.theta),
                  bond_alive=np.asarray(result.state.intact))]
    io.write_run(path, attrs, result.history, snapshots=snaps)
