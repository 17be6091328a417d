"""The three kinds of engine input, kept apart.

- `Geometry`: reference arrays of one sample in internal units (traced, never
  differentiated): particles and bonds only — what an experiment does to them comes
  from a `jaxdem.engine.boundary.Boundary`.
- `Params`: physical parameters in SI (traced pytree: `grad` and `vmap` act on these).
- `State`: the scan carry (displacements from the reference, rotations, velocities,
  spins, the beam loads of the last evaluation, the bond `intact` mask, the step count).
Static choices (breaking, backend, record stride, precision) live in
`jaxdem.engine.driver.Config`. Whatever depends on the dimension (the rotation's
representation, the bond law) comes from `jaxdem.dims`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem import defaults, dims
from jaxdem.sample.base import Sample
from jaxdem.units import Units


def pytree_dataclass(cls):
    """A frozen dataclass registered as a pytree (fields marked static are metadata)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    return jax.tree_util.register_dataclass(cls)


@pytree_dataclass
class BeamParams:
    """Beam law parameters (Table 2 defaults). young: E_B [Pa]; poisson: ν_B [-];
    radius_ratio: λ = R_B/r̄ [-]; strength: σ_B^f [Pa]."""

    young: jax.Array | float = defaults.BEAM_YOUNG
    poisson: jax.Array | float = defaults.BEAM_POISSON
    radius_ratio: jax.Array | float = defaults.BEAM_RADIUS_RATIO
    strength: jax.Array | float = defaults.BEAM_STRENGTH


@pytree_dataclass
class Params:
    """Everything traced about the material that a run depends on [SI].

    beam: BeamParams; de_density: ρ_DE [kg/m³]; dt: time step [s]. What the experiment
    prescribes (velocities, ramps) travels in its `Boundary`.
    """

    beam: BeamParams
    de_density: jax.Array | float
    dt: jax.Array | float


@pytree_dataclass
class Geometry:
    """Reference geometry in internal units (see `jaxdem.units`).

    Particles: x0 (N, dim), radius (N,). Bonds: i, j (M,), d0 = x0_j − x0_i (M, dim),
    L0 (M,). table (N, K): for each DE the bond ends that act on it, as indices into the
    concatenated (i-ends, j-ends) list, padded with 2M (a zero row). Scalars:
    mean_radius (r̄), volume_ratio (V / V_DE_tot, for the virial volumes). frame: the
    reference bond frames C0 (M, 3, 3) in 3D (the dimension's `bond_frames`), None in 2D.
    strength_scale: per-bond strength factor s_b (M,) (σ_B,bond^f = s_b σ_B^f), or None
    when every s_b is 1 (the failure test then skips the product).
    """

    x0: jax.Array
    radius: jax.Array
    i: jax.Array
    j: jax.Array
    d0: jax.Array
    L0: jax.Array
    table: jax.Array
    mean_radius: jax.Array
    volume_ratio: jax.Array
    frame: jax.Array | None = None
    strength_scale: jax.Array | None = None

    @property
    def dim(self) -> int:
        return self.x0.shape[-1]

    @property
    def n_particles(self) -> int:
        return self.x0.shape[-2]

    @property
    def n_bonds(self) -> int:
        return self.i.shape[-1]


@pytree_dataclass
class State:
    u: jax.Array  # (N, dim) displacement from x0
    rot: jax.Array  # rotation from the reference: (N,) angle about z in 2D, (N, 4) quaternion in 3D
    v: jax.Array  # (N, dim)
    omega: jax.Array  # spin: (N,) in 2D, (N, 3) world frame in 3D
    f: jax.Array  # (N, dim) beam force on each DE at the current configuration
    tau: jax.Array  # beam moment on each DE, shaped as omega
    intact: jax.Array  # (M,) bool: bond not broken
    step: jax.Array  # () int: steps taken


def inert_bonds(geo: Geometry, count: int, scaled: bool = False) -> dict:
    """The bond fields of `geo` with `count` inert bonds appended (DE 0 to itself, chord
    2r̄ along x, frame the identity, s_b = 1; callers start them broken): the padding of
    batches and bond shards. scaled: give `strength_scale` even where `geo` has none (a
    batch whose other members have one)."""
    r = geo.mean_radius
    dt = geo.d0.dtype

    def pad(a, value):
        return jnp.concatenate([a, jnp.full((count,) + a.shape[1:], value, a.dtype)])

    d0 = pad(geo.d0, 0.0).at[geo.n_bonds:, 0].set(2.0 * r)
    out = dict(i=pad(geo.i, 0), j=pad(geo.j, 0), d0=d0, L0=pad(geo.L0, 2.0 * r))
    if geo.frame is not None:
        eye = jnp.broadcast_to(jnp.eye(geo.dim, dtype=dt), (count, geo.dim, geo.dim))
        out["frame"] = jnp.concatenate([geo.frame, eye])
    if geo.strength_scale is not None or scaled:
        base = jnp.ones((geo.n_bonds,), dt) if geo.strength_scale is None else geo.strength_scale
        out["strength_scale"] = pad(base, 1.0)
    return out


def bond_table(pairs: np.ndarray, n: int) -> np.ndarray:
    """(N, K) indices into the concatenated end list [i-ends (M), j-ends (M)], pad 2M."""
    m = pairs.shape[0]
    ends = np.concatenate([pairs[:, 0], pairs[:, 1]])
    order = np.argsort(ends, kind="stable")
    counts = np.bincount(ends, minlength=n)
    k = max(int(counts.max()), 1)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(2 * m) - np.repeat(start, counts)
    table = np.full((n, k), 2 * m, dtype=np.int32)
    table[ends[order], slot] = order
    return table


def make_geometry(sample: Sample, units: Units, dtype=jnp.float64) -> Geometry:
    """Geometry of `sample` in internal units (refuses a dimension not implemented)."""
    d = dims.of(sample.dim)
    L = units.length
    x0 = sample.position / L
    pairs = sample.pairs
    d0 = x0[pairs[:, 1]] - x0[pairs[:, 0]]  # float64, then cast
    f = lambda a: jnp.asarray(a, dtype=dtype)  # noqa: E731
    frame = d.bond_frames(d0)
    scale = sample.strength_scale
    scale = None if scale is None or np.all(scale == 1.0) else f(scale)
    return Geometry(
        x0=f(x0), radius=f(sample.radius / L),
        i=jnp.asarray(pairs[:, 0], jnp.int32), j=jnp.asarray(pairs[:, 1], jnp.int32),
        d0=f(d0), L0=f(np.linalg.norm(d0, axis=1)),
        table=jnp.asarray(bond_table(pairs, sample.n_particles)),
        mean_radius=f(sample.mean_radius / L),
        volume_ratio=f(sample.volume / sample.de_volume.sum()),
        frame=None if frame is None else f(frame), strength_scale=scale,
    )


def rest_state(geo: Geometry, dtype=jnp.float64) -> State:
    n, m = geo.n_particles, geo.n_bonds
    d = dims.of(geo.dim)
    vec = jnp.zeros((n, geo.dim), dtype)
    # s_b = 0: a bond broken from the start (a pre-existing crack)
    intact = jnp.ones((m,), bool) if geo.strength_scale is None else geo.strength_scale > 0
    return State(u=vec, rot=d.rest_rotation(n, dtype), v=vec, omega=d.zero_spin(n, dtype),
                 f=vec, tau=d.zero_spin(n, dtype), intact=intact,
                 step=jnp.zeros((), jnp.int32))
