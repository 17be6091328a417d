"""Batched tensile runs: members that share a compiled step run under one `vmap`.

A member is one tensile test prepared on the host exactly as `jaxdem.tensile.tensile_test`
prepares it (ρ_DE, Δt, t_eq, the protocol's initial field, the step limit). Members of a
batch share the static `Config` (stride, records per chunk, breaking, precision); their
geometry is padded to common shapes — extra DEs carry no bond and sit outside every
boundary group, extra bonds join DE 0 to itself and start broken, so they add nothing —
and their parameters (E_B, σ_B^f, ρ_DE, Δt, V_max, ramp) are traced per member.

The batch axis is sharded over `jax.devices()` (a 1-D `Mesh`, `NamedSharding`; padded to
a multiple of the device count). After every chunk each member's stop rule is checked
on its own history (the same rule and chunking as a single run, so a member's numbers
are those of the single run); with `early_exit` the finished members are dropped and the
batch is compacted to the device count times a power of two (one more compilation
per size, at most log2 of the batch), so a broken sample stops costing work. `BatchStats` says what that saved.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem import integrate, measure, tensile
from jaxdem.sample.base import Sample
from jaxdem.state import Geometry, Params, make_geometry, rest_state
from jaxdem.units import Units


Member = tensile.Plan  # one prepared tensile run (host side)


def prepare(sample: Sample, *, protocol: str = "heterogeneous", **kwargs) -> Member:
    """`tensile.prepare` with the sweeps' default protocol (heterogeneous)."""
    return tensile.prepare(sample, protocol=protocol, **kwargs)


@dataclasses.dataclass
class BatchStats:
    """What a batch cost: lane-steps run (members × steps, padding lanes included),
    member-steps needed (each member until it stopped), compile and run seconds."""

    lane_steps: int = 0
    member_steps: int = 0
    compile_time_s: float = 0.0
    run_time_s: float = 0.0
    chunks: int = 0
    batch_sizes: list = dataclasses.field(default_factory=list)
    devices: int = 1

    @property
    def waste(self) -> float:
        return 1.0 - self.member_steps / max(self.lane_steps, 1)


def _pad_geometry(geo: Geometry, n: int, m: int, k: int) -> Geometry:
    """Pad a geometry to n DEs, m bonds, k table slots (inert padding, see module doc)."""
    n0, m0 = geo.n_particles, geo.n_bonds
    dn, dm = n - n0, m - m0
    r = geo.mean_radius

    def pad(a, count, value):
        if count == 0:
            return a
        fill = jnp.full((count,) + a.shape[1:], value, a.dtype)
        return jnp.concatenate([a, fill])

    d0 = pad(geo.d0, dm, 0.0)
    if dm:
        d0 = d0.at[m0:, 0].set(2.0 * r)
    table = geo.table
    # the table indexes the concatenated (i-ends, j-ends) list padded at 2M: re-index it
    table = jnp.where(table >= m0, table - m0 + m, table)
    table = jnp.where(geo.table == 2 * m0, 2 * m, table)
    table = jnp.concatenate([table, jnp.full((n0, k - table.shape[1]), 2 * m, table.dtype)], axis=1)
    table = pad(table, dn, 2 * m)
    far = jnp.max(geo.x0[:, 0]) + 10.0 * r
    x0 = pad(geo.x0, dn, 0.0)
    if dn:
        x0 = x0.at[n0:, 0].set(far)
    return dataclasses.replace(
        geo, x0=x0, radius=pad(geo.radius, dn, r), xmin=pad(geo.xmin, dn, False),
        xmax=pad(geo.xmax, dn, False), ymin=pad(geo.ymin, dn, False),
        ymax=pad(geo.ymax, dn, False), fix_x=pad(geo.fix_x, dn, False),
        i=pad(geo.i, dm, 0), j=pad(geo.j, dm, 0), d0=d0, L0=pad(geo.L0, dm, 2.0 * r),
        table=table)


def _batched_chunk(state, geo, params, n_bonds0, cfg):
    return jax.vmap(lambda s, g, p, n: integrate._chunk(s, g, p, n, cfg))(state, geo, params, n_bonds0)


_run_batch = jax.jit(_batched_chunk, static_argnames=("cfg",), donate_argnums=(0,))
_COMPILED: dict = {}
TRACE_COUNT = {"batch": 0}


def _compiled(args, cfg):
    leaves, tree = jax.tree_util.tree_flatten(args)
    key = (cfg, tree, tuple((x.shape, str(x.dtype), str(getattr(x, "sharding", ""))) for x in leaves))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    TRACE_COUNT["batch"] += 1
    exe = _run_batch.lower(*args, cfg=cfg).compile()
    if len(_COMPILED) >= 16:
        _COMPILED.pop(next(iter(_COMPILED)))
    _COMPILED[key] = exe
    return exe, time.perf_counter() - t0


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


def _take(tree, idx):
    idx = jnp.asarray(idx)
    return jax.tree_util.tree_map(lambda x: x[idx], tree)


def _place(tree, sharding):
    if sharding is None:
        return tree
    return jax.device_put(tree, sharding)


def batch_config(members: list[Member], *, record_every: int | None = None,
                 records: int | None = None) -> tuple[int, int]:
    """(stride, records per chunk) the members share: tensile_test's rule for the
    largest step limit."""
    n = max(m.n_limit for m in members)
    stride = int(record_every) if record_every else tensile._stride(n)
    if records:
        return stride, int(records)
    fixed = getattr(tensile, "RECORDS_PER_CHUNK", None)  # tensile_test's chunk length
    return stride, int(fixed) if fixed else max(1, min(100, math.ceil(n / stride)))


def run(members: list[Member], *, breaking: bool = True, precision: str = "float64",
        reduction: str | None = None, record_every: int | None = None,
        records: int | None = None, shard: bool = True, early_exit: bool = True,
        stop_when_broken: bool = True, stop="broken", snapshots: int = 0, devices=None,
        progress: bool = False) -> tuple[list[tensile.TensileResult], BatchStats]:
    """Run `members` as one vmapped batch; returns their TensileResults and BatchStats.

    stop: "broken" (`measure.broken_stop`, as tensile_test), "vanished"
    (`analysis.vanished_stop`) or a callable(history) -> reason | None, checked after every
    chunk when stop_when_broken and breaking.
    snapshots: keep up to this many chunk-end snapshots per member (displacement, rotation,
    bond mask, virial σ_xx), always including the one nearest the UTS and the last.
    """
    if not members:
        return [], BatchStats()
    from jaxdem import analysis
    if not (stop in ("broken", "vanished") or callable(stop)):
        raise ValueError(f"unknown stop rule {stop!r}; choose broken, vanished or a callable")
    wall0 = time.perf_counter()
    if reduction is None:  # tensile_test's default, so members equal single runs
        import inspect
        reduction = inspect.signature(tensile.tensile_test).parameters["reduction"].default
    stride, recs = batch_config(members, record_every=record_every, records=records)
    s0 = members[0].sample
    units = Units.for_sample(s0.mean_radius, s0.de_density)
    cfg = integrate.Config(units=units, stride=stride, records=recs, breaking=breaking,
                           reduction=reduction, precision=precision)
    dtype = cfg.dtype
    geos = [make_geometry(m.sample, units, dtype) for m in members]
    n = max(g.n_particles for g in geos)
    mb = max(g.n_bonds for g in geos)
    k = max(g.table.shape[1] for g in geos)
    geos = [_pad_geometry(g, n, mb, k) for g in geos]
    states, params = [], []
    for m, g in zip(members, geos):
        p = integrate.as_params(Params(beam=m.beam, de_density=m.de_density, dt=m.dt,
                                       v_max=m.v_max, ramp_time=m.ramp_time))
        nn = m.sample.n_particles
        v = np.zeros((n, 2))
        w = np.zeros(n)
        v[:nn], w[:nn] = m.v0 / units.velocity, m.w0 * units.time
        s = rest_state(g, dtype)
        s = dataclasses.replace(s, v=jnp.asarray(v, dtype), omega=jnp.asarray(w, dtype),
                                intact=jnp.arange(mb) < m.sample.n_bonds)
        states.append(integrate.initial_state(s, g, p, cfg))
        params.append(p)
    nb0 = [jnp.asarray(m.sample.n_bonds, dtype) for m in members]

    devs = list(devices) if devices is not None else jax.devices()
    ndev = len(devs) if shard else 1
    sharding = None
    if shard and ndev > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec
        sharding = NamedSharding(Mesh(np.array(devs), ("batch",)), PartitionSpec("batch"))

    def bucket(count):
        return ndev * math.ceil(count / ndev)

    def compact_size(count):  # powers of two per device: few sizes, few compilations
        return ndev * (1 << max(0, math.ceil(math.log2(math.ceil(count / ndev)))))

    stats = BatchStats(devices=ndev)
    per_chunk = stride * recs
    max_chunks = [max(1, math.ceil(m.n_limit / per_chunk)) for m in members]

    def rule_for(m):  # tensile_test's rule: broken_stop with a window of one t_eq
        settle = m.stop_window(stride)
        if stop == "broken":
            return lambda h: measure.broken_stop(h, settle=settle)
        if stop == "vanished":
            return lambda h: analysis.vanished_stop(h, settle=settle)
        return stop

    rules = [rule_for(m) for m in members]
    hist = [[] for _ in members]
    reason = ["max_steps"] * len(members)
    final = [None] * len(members)
    snaps = [[] for _ in members]
    lanes = list(range(len(members)))  # member of each lane
    lanes += [0] * (bucket(len(lanes)) - len(lanes))
    live = [True] * len(members) + [False] * (len(lanes) - len(members))  # primary lanes
    batch = _place((_stack([states[i] for i in lanes]), _stack([geos[i] for i in lanes]),
                    _stack([params[i] for i in lanes]), jnp.stack([nb0[i] for i in lanes])),
                   sharding)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=max(max_chunks), unit="chunk", delay=2.0, leave=False)
    try:
        chunk = 0
        while any(live):
            exe, ct = _compiled(batch, cfg)
            stats.compile_time_s += ct
            t0 = time.perf_counter()
            new_state, h = exe(*batch)
            jax.block_until_ready(h)
            stats.run_time_s += time.perf_counter() - t0
            stats.chunks += 1
            stats.lane_steps += len(lanes) * per_chunk
            stats.batch_sizes.append(len(lanes))
            batch = (new_state,) + batch[1:]
            h = jax.tree_util.tree_map(np.asarray, h)
            chunk += 1
            for lane, i in enumerate(lanes):
                if not live[lane]:
                    continue
                hi = {key: v[lane] for key, v in h.items()}
                if not all(np.all(np.isfinite(v)) for v in hi.values()):
                    raise integrate.NonFiniteError(
                        f"member {i} ({members[i].label or members[i].strain_rate:g}) became "
                        f"non-finite in chunk {chunk}; nothing was written. Reduce the "
                        "time-step fraction or check the parameters.")
                hist[i].append(hi)
                stats.member_steps += per_chunk
                if snapshots:
                    snaps[i].append(_snapshot(new_state, lane, members[i], hi))
                r = None
                if stop_when_broken and breaking:
                    so_far = {key: np.concatenate([c[key] for c in hist[i]]) for key in hi}
                    r = rules[i](so_far)
                if r or chunk >= max_chunks[i]:
                    reason[i] = r or "max_steps"
                    final[i] = jax.tree_util.tree_map(lambda x: np.asarray(x[lane]), new_state)
                    live[lane] = False
            if bar is not None:
                bar.update(1)
            n_live = sum(live)
            if early_exit and n_live and compact_size(n_live) < len(lanes):
                # compact: the live lanes first, then copies of one of them (ignored)
                keep = [lane for lane in range(len(lanes)) if live[lane]]
                order = keep + [keep[0]] * (compact_size(n_live) - n_live)
                batch = _place(_take(batch, order), sharding)
                lanes = [lanes[j] for j in order]
                live = [True] * n_live + [False] * (len(order) - n_live)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    results = []
    for i, m in enumerate(members):
        results.append(_result(m, hist[i], final[i], reason[i], stride, units, cfg, stats,
                               wall / len(members), snaps[i], snapshots))
    return results, stats


def _snapshot(state, lane, member, hist) -> dict:
    nn, mm = member.sample.n_particles, member.sample.n_bonds
    return dict(time=float(hist["time"][-1]), u=np.asarray(state.u[lane, :nn]),
                theta=np.asarray(state.theta[lane, :nn]),
                intact=np.asarray(state.intact[lane, :mm]))


def _result(m: Member, chunks, state, reason, stride, units, cfg, stats, wall, snaps, n_snap):
    from jaxdem import analysis
    hist = {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}
    keep = np.arange(1, hist["time"].size + 1) * stride <= max(m.n_limit, stride)
    if reason == "max_steps" and not keep.all():
        hist = {key: v[keep] for key, v in hist.items()}
    n_steps = hist["time"].size * stride
    if reason == "max_steps":
        reason = "max_steps" if m.max_steps is not None and m.n_limit == int(m.max_steps) else "limit"
    nn, mm = m.sample.n_particles, m.sample.n_bonds
    st = integrate.State(u=jnp.asarray(state.u[:nn]), theta=jnp.asarray(state.theta[:nn]),
                         v=jnp.asarray(state.v[:nn]), omega=jnp.asarray(state.omega[:nn]),
                         f=jnp.asarray(state.f[:nn]), tau=jnp.asarray(state.tau[:nn]),
                         intact=jnp.asarray(state.intact[:mm]), step=jnp.asarray(state.step))
    scalars = dict(measure.peak(hist), apparent_modulus=measure.apparent_modulus(hist),
                   broken_ratio=float(hist["broken_ratio"][-1]), n_steps=int(n_steps),
                   dt=m.dt, dt_critical=m.dt_critical, static_young=m.static.young,
                   static_poisson=m.static.poisson, t_eq=m.t_eq, wave_speed=m.wave_speed,
                   compile_time_s=stats.compile_time_s,
                   step_time_s=stats.run_time_s / max(stats.lane_steps, 1),  # per lane-step
                   wall_time_s=wall, stop_reason=reason)
    scalars.update(analysis.equilibrium_scalars(hist, scalars, lx=m.lx, density=m.rho,
                                                young=m.static.young, t_eq=m.t_eq))
    scalars.update(m.field_info)
    b = m.beam
    config = dict(strain_rate=m.strain_rate, protocol=m.protocol, beam_young=float(b.young),
                  beam_poisson=float(b.poisson), beam_radius_ratio=float(b.radius_ratio),
                  beam_strength=float(b.strength), density=m.density, de_density=m.de_density,
                  breaking=bool(cfg.breaking), max_strain=m.max_strain, max_steps=m.max_steps,
                  max_time=m.max_time, dt_fraction=m.dt_fraction, precision=cfg.precision,
                  record_every=stride, ramp_time=m.ramp_time, reduction=cfg.reduction,
                  v_max=m.v_max, n_particles=nn, n_bonds=mm, label=m.label)
    res = tensile.TensileResult(history=hist, scalars=scalars, config=config, state=st, units=units)
    res.snapshots = _pick_snapshots(snaps, n_snap, scalars["time_at_uts"], res, m.sample)
    return res


def _pick_snapshots(snaps, n, t_uts, res, sample):
    if not n or not snaps:
        return []
    from jaxdem import analysis
    times = np.array([s["time"] for s in snaps])
    picks = {int(np.argmin(np.abs(times - t_uts))), len(snaps) - 1}
    for t in np.linspace(times[0], times[-1], max(n - len(picks), 0) + 2)[1:-1]:
        if len(picks) >= n:
            break
        picks.add(int(np.argmin(np.abs(times - t))))
    out = []
    for k in sorted(picks)[:n]:
        s = snaps[k]
        st = dataclasses.replace(res.state, u=jnp.asarray(s["u"]), theta=jnp.asarray(s["theta"]),
                                 intact=jnp.asarray(s["intact"]))
        vir = analysis.virial_of_result(res, sample, st)
        out.append(dict(time=s["time"], displacement=s["u"] * res.units.length,
                        rotation=s["theta"], bond_alive=s["intact"], virial_xx=vir[:, 0, 0]))
    return out
