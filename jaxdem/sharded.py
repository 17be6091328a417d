"""One run with its bonds split over several devices (`shard_map` + `psum`).

Each device holds every DE (positions, velocities: N is small) and one block of the
bonds. A step evaluates the local bonds, reduces their end loads onto all N DEs, sums
the partial forces over the devices (`psum`, N × 3 numbers) and then advances the
replicated DE state identically everywhere. On a CPU this is how one run uses several
cores: XLA runs a single-device step on about one core, while
`XLA_FLAGS=--xla_force_host_platform_device_count=2` gives two host devices that run
concurrently (set it before JAX starts). The numbers equal the single-device run's up
to the order of the force summation (round-off).

Bonds are cut into contiguous blocks of the given order and padded with inert bonds
(DE 0 to itself, broken from the start); each block has its own per-DE table of local
bond ends, so the "table" reduction needs no scatter on any device.

    from jaxdem import sharded
    traj = sharded.simulate(state, geo, params, cfg, max_steps)   # like integrate.simulate
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from jaxdem import forces, integrate
from jaxdem.state import Geometry, State, _bond_table

AXIS = "bonds"
_BOND_FIELDS = ("i", "j", "d0", "L0", "table")


def mesh(devices=None) -> Mesh:
    devs = list(jax.devices() if devices is None else devices)
    return Mesh(np.array(devs), (AXIS,))


def shard_geometry(geo: Geometry, n_shards: int) -> Geometry:
    """`geo` with its bonds padded to a multiple of n_shards and `table` replaced by one
    (N, K) table of local ends per block, stacked to (n_shards, N, K)."""
    m, n = geo.n_bonds, geo.n_particles
    per = -(-m // n_shards)
    pad = per * n_shards - m
    i = np.concatenate([np.asarray(geo.i), np.zeros(pad, np.int32)])
    j = np.concatenate([np.asarray(geo.j), np.zeros(pad, np.int32)])
    r = float(geo.mean_radius)
    d0 = np.concatenate([np.asarray(geo.d0), np.tile([[2.0 * r, 0.0]], (pad, 1))])
    L0 = np.concatenate([np.asarray(geo.L0), np.full(pad, 2.0 * r)])
    tables = []
    for s in range(n_shards):
        sl = slice(s * per, (s + 1) * per)
        real = np.arange(s * per, (s + 1) * per) < m  # padding bonds act on no DE
        pairs = np.stack([i[sl], j[sl]], axis=1)
        t = _bond_table(np.where(real[:, None], pairs, n), n + 1)[:n]  # pads go to DE n
        tables.append(t)
    k = max(t.shape[1] for t in tables)
    table = np.stack([np.pad(t, ((0, 0), (0, k - t.shape[1])), constant_values=2 * per)
                      for t in tables])
    dt = geo.d0.dtype
    return dataclasses.replace(geo, i=jnp.asarray(i), j=jnp.asarray(j), d0=jnp.asarray(d0, dt),
                               L0=jnp.asarray(L0, dt), table=jnp.asarray(table))


def shard_state(state: State, n_bonds_padded: int) -> State:
    pad = n_bonds_padded - state.intact.shape[0]
    return dataclasses.replace(state, intact=jnp.concatenate([state.intact,
                                                               jnp.zeros(pad, bool)]))


def _specs(tree, sharded_fields):
    """PartitionSpec pytree: P(AXIS) for the named dataclass fields, P() elsewhere."""
    return dataclasses.replace(tree, **{f.name: (P(AXIS) if f.name in sharded_fields else P())
                                        for f in dataclasses.fields(tree)})


def _psum_forces(u, theta, intact, geo, coef, breaking, reduction):
    f, tau, intact = forces.particle_forces(u, theta, intact, geo, coef, breaking, reduction)
    f, tau = jax.lax.psum((f, tau), AXIS)
    return f, tau, intact


def _local(geo: Geometry) -> Geometry:
    return dataclasses.replace(geo, table=geo.table[0])


def _chunk(state, geo, params, n_bonds0, cfg):
    integrate.TRACE_COUNT["chunk"] += 1
    geo = _local(geo)
    coef = integrate.coefficients(params, geo, cfg.units, cfg.dtype)
    plain = dataclasses.replace(cfg, energies=False)

    def advance(s, _):
        return integrate.step(s, geo, coef, cfg, particle_forces=_psum_forces), None

    def record(s, _):
        s, _ = jax.lax.scan(advance, s, None, length=cfg.stride, unroll=cfg.unroll)
        h = integrate.measure(s, geo, coef, plain, n_bonds0)
        intact = jax.lax.psum(jnp.sum(s.intact).astype(n_bonds0.dtype), AXIS)
        h["broken_ratio"] = 1.0 - intact / n_bonds0
        if cfg.energies:
            se = forces.strain_energy(s.u, s.theta, s.intact, geo, coef)
            h["strain_energy"] = jax.lax.psum(se, AXIS) * cfg.units.energy
        return s, h

    return jax.lax.scan(record, state, None, length=cfg.records)


_COMPILED: dict = {}


def compiled_chunk(state, geo, params, n_bonds0, cfg, devices=None):
    """(executable, compile seconds) of the bond-sharded chunk for sharded `geo`/`state`."""
    msh = mesh(devices)
    leaves, tree = jax.tree_util.tree_flatten((state, geo, params, n_bonds0))
    key = (cfg, tree, tuple(msh.devices.flat),
           tuple((x.shape, str(x.dtype)) for x in leaves))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    sspec = _specs(state, ("intact",))
    gspec = _specs(geo, _BOND_FIELDS)
    pspec = jax.tree_util.tree_map(lambda _: P(), params)
    # an FFI call's outputs carry no varying-axis type, so the native kernel needs the
    # shard_map type check off (the psum and specs are the same)
    fn = jax.shard_map(lambda s, g, p, n: _chunk(s, g, p, n, cfg), mesh=msh,
                       in_specs=(sspec, gspec, pspec, P()), out_specs=(sspec, P()),
                       check_vma=cfg.reduction != "native")
    exe = jax.jit(fn, donate_argnums=(0,)).lower(state, geo, params, n_bonds0).compile()
    _COMPILED[key] = exe
    return exe, time.perf_counter() - t0


def place(state: State, geo: Geometry, devices=None):
    """(state, geo) laid out on the mesh: bond arrays split, the rest replicated."""
    msh = mesh(devices)
    put = lambda tree, spec: jax.tree_util.tree_map(  # noqa: E731
        lambda x, s: jax.device_put(x, NamedSharding(msh, s)), tree, spec)
    return (put(state, _specs(state, ("intact",))), put(geo, _specs(geo, _BOND_FIELDS)))


def simulate(state: State, geo: Geometry, params, cfg: integrate.Config, max_steps: int,
             stop=None, progress: bool = False, devices=None) -> integrate.Trajectory:
    """`integrate.simulate` with the bonds split over `devices` (default: all).

    Takes and returns the unsharded state and geometry of a single run."""
    ndev = len(jax.devices() if devices is None else devices)
    m = geo.n_bonds
    sgeo = shard_geometry(geo, ndev)
    sst, sgeo = place(shard_state(state, sgeo.n_bonds), sgeo, devices)
    comp = lambda *a: compiled_chunk(*a, devices=devices)  # noqa: E731
    tr = integrate.simulate(sst, sgeo, params, cfg, max_steps, stop=stop, progress=progress,
                            n_bonds0=m, compile=comp)
    st = jax.tree_util.tree_map(np.asarray, tr.state)
    tr.state = State(**{f.name: jnp.asarray(getattr(st, f.name)) for f in dataclasses.fields(st)})
    tr.state = dataclasses.replace(tr.state, intact=tr.state.intact[:m])
    return tr
