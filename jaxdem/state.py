"""The three kinds of engine input, kept apart (STYLE.md).

- `Geometry`: reference arrays of one sample in internal units (traced, never differentiated).
- `Params`: physical parameters in SI (traced pytree: `grad` and `vmap` act on these).
- `State`: the scan carry (displacements from the reference, rotations, velocities,
  spins, the beam forces of the last evaluation, the bond `intact` mask, the step count).
Static choices (breaking on/off, reduction, record stride, precision) live in
`jaxdem.integrate.Config`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxdem.sample.base import Sample
from jaxdem.units import Units


def _dataclass(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    return jax.tree_util.register_dataclass(cls)


@_dataclass
class BeamParams:
    """Beam law parameters (Table 2 defaults). young: E_B [Pa]; poisson: ν_B [-];
    radius_ratio: λ = R_B/r̄ [-]; strength: σ_B^f [Pa]."""

    young: jax.Array | float = 2865e9
    poisson: jax.Array | float = 0.30
    radius_ratio: jax.Array | float = 0.30
    strength: jax.Array | float = 4e9


@_dataclass
class Params:
    """Everything traced that a run depends on [SI].

    beam: BeamParams; de_density: ρ_DE [kg/m³]; dt: time step [s]; v_max: X_max target
    velocity [m/s]; ramp_time: rise time of the static protocol's velocity ramp [s]
    (0: X_max at v_max from t = 0).
    """

    beam: BeamParams
    de_density: jax.Array | float
    dt: jax.Array | float
    v_max: jax.Array | float = 0.0
    ramp_time: jax.Array | float = 0.0


@_dataclass
class Geometry:
    """Reference geometry in internal units (see `jaxdem.units`).

    Particles: x0 (N, 2), radius (N,), xmin/xmax/ymin/ymax boundary masks (N,) and
    fix_x (N,): DEs whose u_x is prescribed. Bonds: i, j (M,), d0 = x0_j − x0_i (M, 2),
    L0 (M,). table (N, K) / table_sign: for each DE the bond ends that act on it, as
    indices into the concatenated (i-ends, j-ends) list, padded with 2M (a zero row).
    Scalars: lx (extent along x), s0 (section t·L_y), mean_radius, n_bonds0 (bonds at t=0).
    """

    x0: jax.Array
    radius: jax.Array
    xmin: jax.Array
    xmax: jax.Array
    ymin: jax.Array
    ymax: jax.Array
    fix_x: jax.Array
    i: jax.Array
    j: jax.Array
    d0: jax.Array
    L0: jax.Array
    table: jax.Array
    lx: jax.Array
    ly: jax.Array
    s0: jax.Array
    mean_radius: jax.Array
    volume_ratio: jax.Array  # V / V_DE_tot (virial volumes)

    @property
    def n_particles(self) -> int:
        return self.x0.shape[-2]

    @property
    def n_bonds(self) -> int:
        return self.i.shape[-1]


@_dataclass
class State:
    u: jax.Array  # (N, 2) displacement from x0
    theta: jax.Array  # (N,) rotation about z
    v: jax.Array  # (N, 2)
    omega: jax.Array  # (N,)
    f: jax.Array  # (N, 2) beam force on each DE at the current configuration
    tau: jax.Array  # (N,) beam moment on each DE
    intact: jax.Array  # (M,) bool: bond not broken
    step: jax.Array  # () int: steps taken


def boundary_groups(sample: Sample) -> dict[str, np.ndarray]:
    """X_min/X_max/Y_min/Y_max DE masks (DESIGN §3): within r̄ of the extreme DE edge."""
    lo = sample.position - sample.radius[:, None]
    hi = sample.position + sample.radius[:, None]
    rbar = sample.mean_radius
    groups = {}
    for ax, name in ((0, "x"), (1, "y")):
        groups[f"{name}min"] = lo[:, ax] <= lo[:, ax].min() + rbar
        groups[f"{name}max"] = hi[:, ax] >= hi[:, ax].max() - rbar
    return groups


def _bond_table(pairs: np.ndarray, n: int) -> np.ndarray:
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


def make_geometry(sample: Sample, units: Units, dtype=jnp.float64,
                  constrain: bool = True) -> Geometry:
    """Geometry of `sample` in internal units. constrain=False leaves every DE free."""
    if sample.dim != 2:
        raise NotImplementedError("only 2D samples are supported so far")
    L = units.length
    x0 = sample.position / L
    pairs = sample.pairs
    d0 = x0[pairs[:, 1]] - x0[pairs[:, 0]]  # float64, then cast
    g = boundary_groups(sample)
    if not constrain:
        g = {k: np.zeros_like(v) for k, v in g.items()}
    if np.any(g["xmin"] & g["xmax"]):
        raise ValueError("the sample is too short along x: some DEs are in both X_min and X_max")
    ext = sample.extent() / L
    thickness = sample.thickness / L
    f = lambda a: jnp.asarray(a, dtype=dtype)  # noqa: E731
    return Geometry(
        x0=f(x0), radius=f(sample.radius / L),
        xmin=jnp.asarray(g["xmin"]), xmax=jnp.asarray(g["xmax"]),
        ymin=jnp.asarray(g["ymin"]), ymax=jnp.asarray(g["ymax"]),
        fix_x=jnp.asarray(g["xmin"] | g["xmax"]),
        i=jnp.asarray(pairs[:, 0], jnp.int32), j=jnp.asarray(pairs[:, 1], jnp.int32),
        d0=f(d0), L0=f(np.linalg.norm(d0, axis=1)),
        table=jnp.asarray(_bond_table(pairs, sample.n_particles)),
        lx=f(ext[0]), ly=f(ext[1]), s0=f(thickness * ext[1]),
        mean_radius=f(sample.mean_radius / L),
        volume_ratio=f(sample.volume / sample.de_volume.sum()),
    )


def rest_state(geo: Geometry, dtype=jnp.float64) -> State:
    n, m = geo.n_particles, geo.n_bonds
    z2, z1 = jnp.zeros((n, 2), dtype), jnp.zeros((n,), dtype)
    return State(u=z2, theta=z1, v=z2, omega=z1, f=z2, tau=z1,
                 intact=jnp.ones((m,), bool), step=jnp.zeros((), jnp.int32))


def sphere_volume(radius):
    return 4.0 / 3.0 * math.pi * radius**3
