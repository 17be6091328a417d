"""The velocity-Verlet step as a compiled CPU kernel (XLA FFI custom call): `backend="native"`.

`step` is the sibling of `jaxdem.engine.step.step` with the same signature and the same
numbers to round-off (drift, beam forces with masked breaking, kick, the boundary's
prescribed DOFs) in one call; `particle_forces` is the force pass alone, as
`jaxdem.engine.forces.particle_forces`; `strain_energy` the records' energy pass. The
kernel runs 3–5× faster than the JAX path on CPU (docs/performance.md §1): each bond's
intermediates stay in registers, the law loop is vectorised, and every phase is split
over the cores by a small spinning thread pool (beam_kernel.cc). Results do not depend
on the number of threads. 2D and 3D (quaternion orientations, the corotated-frame law
of jaxdem.dims.three with its exact gradient written out (docs/model.md §3, "3D"); per-bond
`strength_scale` in both). Derivatives (jvp, grad) use the JAX step (`custom_jvp`), so
the kernel must compute exactly what the JAX step computes: `check` refuses, with
`NativeUnavailable`, every configuration, coefficient field, boundary or dimension the
kernel does not implement. Under `vmap` every operand is broadcast to the batch and the
kernel runs the members one after another, each on all threads. CPU only.

This module imports the engine (the JAX step for the derivatives); the engine never
imports it: `jaxdem.engine.backends` chooses between the two.

The kernel is compiled at first use by the C++ compiler (`$CXX`, else g++) against the
XLA FFI headers that ship with jaxlib, into a cache keyed on the source, flags, jaxlib,
compiler and CPU (`$JAXDEM_CACHE`, else ~/.cache/jaxdem); `available()` says whether that
worked, `build_error()` why not. `$JAXDEM_NATIVE_THREADS` (default: all cores) and
`$JAXDEM_NATIVE_SPIN_US` (default 1000) tune the pool.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import jaxlib

from jaxdem.engine import forces as jax_forces
from jaxdem.engine import step as jax_step
from jaxdem.engine.beam import Coef
from jaxdem.engine.boundary import Boundary

SOURCE = Path(__file__).with_name("beam_kernel.cc")
FLAGS = ("-O3", "-march=native", "-std=c++17", "-shared", "-fPIC", "-fno-math-errno",
         "-fno-trapping-math", "-ffp-contract=fast")
_TARGETS = {jnp.dtype("float64"): "jaxdem_beam_forces_f64",
            jnp.dtype("float32"): "jaxdem_beam_forces_f32"}
_STEP_TARGETS = {jnp.dtype("float64"): "jaxdem_verlet_step_f64",
                 jnp.dtype("float32"): "jaxdem_verlet_step_f32"}
_ENERGY_TARGETS = {jnp.dtype("float64"): "jaxdem_bond_energy_f64",
                   jnp.dtype("float32"): "jaxdem_bond_energy_f32"}
# the 3D handlers: same suffix, "3" after the name
_TARGETS3, _STEP_TARGETS3, _ENERGY_TARGETS3 = (
    {k: "3_f".join(v.rsplit("_f", 1)) for k, v in t.items()}
    for t in (_TARGETS, _STEP_TARGETS, _ENERGY_TARGETS))
_STATE: dict = {}


class NativeUnavailable(RuntimeError):
    """The compiled kernel could not be built or loaded here."""


def _cache_dir() -> Path:
    if os.environ.get("JAXDEM_CACHE"):
        return Path(os.environ["JAXDEM_CACHE"])
    home = Path.home() / ".cache" / "jaxdem"
    try:
        home.mkdir(parents=True, exist_ok=True)
        return home
    except OSError:  # read-only home: a per-user temporary folder
        return Path(tempfile.gettempdir()) / f"jaxdem-{os.getuid()}"


def _cpu_tag() -> bytes:
    """What -march=native depends on: a library built for one CPU may not run on another
    that shares the cache."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line.encode()
    except OSError:
        pass
    return platform.processor().encode() + platform.machine().encode()


def compiler() -> str | None:
    """The C++ compiler the kernel is built with: $CXX, else g++ or c++ (None: none)."""
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")


def _compile(source: Path = SOURCE) -> Path:
    """The kernel library built from `source` (the package's kernel; bench/ab_step.py
    builds others), from the cache when it is there."""
    cxx = compiler()
    if not cxx:
        raise NativeUnavailable("no C++ compiler found (set $CXX or install g++)")
    key = hashlib.sha256(b"\0".join([source.read_bytes(), " ".join(FLAGS).encode(),
                                      jaxlib.__version__.encode(), cxx.encode(),
                                      _cpu_tag()])).hexdigest()[:16]
    lib = _cache_dir() / f"beam_kernel-{key}.so"
    if lib.exists():
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)  # atomic: build, then rename
    os.close(fd)
    cmd = [cxx, *FLAGS, "-I", jax.ffi.include_dir(), str(source), "-o", tmp]
    try:
        try:
            out = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as e:
            raise NativeUnavailable(f"cannot run the C++ compiler {cxx!r}: {e}") from e
        if out.returncode != 0:
            errors = [ln for ln in out.stderr.splitlines() if "error" in ln] or [out.stderr[-2000:]]
            raise NativeUnavailable("compiling the beam kernel failed (" + " ".join(cmd)
                                    + "):\n" + "\n".join(errors[:20]))
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def _load() -> None:
    if "lib" in _STATE or "error" in _STATE:
        return
    try:
        lib = ctypes.cdll.LoadLibrary(str(_compile()))
        for name in (*_TARGETS.values(), *_STEP_TARGETS.values(), *_ENERGY_TARGETS.values(),
                     *_TARGETS3.values(), *_STEP_TARGETS3.values(), *_ENERGY_TARGETS3.values()):
            jax.ffi.register_ffi_target(name, jax.ffi.pycapsule(getattr(lib, name)),
                                        platform="cpu")
        _STATE["lib"] = lib
    except (NativeUnavailable, OSError) as e:
        _STATE["error"] = str(e)


def available() -> bool:
    """True when JAX runs on the CPU and the kernel is built (or builds now)."""
    if jax.default_backend() != "cpu":  # nothing to compile for a GPU run
        return False
    _load()
    return "lib" in _STATE


def build_error() -> str | None:
    """Why `available()` is False (None when it is True)."""
    if jax.default_backend() != "cpu":
        return f"the native kernel is CPU only (default backend: {jax.default_backend()})"
    _load()
    return _STATE.get("error")


def _require():
    if not available():
        raise NativeUnavailable(f"the native backend is not available: {build_error()}")


# What the kernel implements. A field added to Coef, the Config or the Boundary must be
# implemented in beam_kernel.cc (and added here) before the native backend accepts it:
# otherwise its forward pass would ignore what its derivatives (the JAX step) honour.
COEF_FIELDS = frozenset({"inv_m", "inv_J", "mass", "inertia", "EA", "EI", "A", "I", "rb",
                         "strength", "dt", "k_axial", "k_bend", "k_twist"})  # k_twist: 3D only
CONFIG_FIELDS = frozenset({"units", "stride", "records", "breaking", "backend", "reduction",
                           "energies", "precision", "unroll", "checkpoint", "dim"})
BOUNDARY_FIELDS = frozenset({"fixed", "moving", "drive", "probe", "axis", "program", "record"})
GEOMETRY_FIELDS = frozenset({"x0", "radius", "i", "j", "d0", "L0", "table", "mean_radius",
                             "volume_ratio", "frame", "strength_scale"})
DIMS = (2, 3)


def check(geo, coef=None, cfg=None, boundary=None, dtype=None) -> None:
    """Refuse (NativeUnavailable) what the kernel does not implement."""
    _require()
    if geo.dim not in DIMS:
        raise NativeUnavailable(f"the native kernel implements 2D and 3D, not {geo.dim}D; "
                                'use backend="jax"')
    if dtype is not None and jnp.dtype(dtype) not in _TARGETS:
        raise NativeUnavailable(f"the native kernel takes float64 or float32, not {dtype}")
    for obj, known, what in ((geo, GEOMETRY_FIELDS, "geometry"), (coef, COEF_FIELDS, "coefficient"),
                             (cfg, CONFIG_FIELDS, "configuration"),
                             (boundary, BOUNDARY_FIELDS, "boundary")):
        if obj is None:
            continue
        extra = {f.name for f in dataclasses.fields(obj)} - known
        if extra:
            raise NativeUnavailable(f"the native kernel does not implement the {what} field(s) "
                                    f"{', '.join(sorted(extra))}; use backend=\"jax\"")
    if geo.dim == 3 and coef is not None and getattr(coef, "k_twist", None) is None:
        raise NativeUnavailable("a 3D run needs the torsion stiffness coef.k_twist")
    if boundary is not None and boundary.axis not in range(geo.dim):
        raise NativeUnavailable(f"the native kernel prescribes an axis of 0 … {geo.dim - 1}, "
                                f"not {boundary.axis}")


def _law_scalars(coef, dtype, dim=2):
    """[1/A, R_B/I, σ_B^f] (and R_B/J_t in 3D, J_t = 2I), as jaxdem.engine.beam."""
    xs = [1.0 / coef.A, coef.rb / coef.I, coef.strength]
    if dim == 3:
        xs.append(coef.rb / (2.0 * coef.I))
    return [jnp.asarray(x, dtype) for x in xs]


def _scale(geo, dtype):
    """(strength_scale operand, scaled): the per-bond factor s_b, or a (1,) placeholder
    when the geometry has none (all ones)."""
    s = geo.strength_scale
    if s is None:
        return jnp.ones((1,), dtype), False
    return jnp.asarray(s, dtype), True


def _law_operands(geo, coef, dtype):
    """The bond law's operands in the kernel's order: i, j, d0, L0, k_A, k_B (2D); i, j,
    d0, L0, k_A, k_T, k_B, C0 (3D)."""
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    base = (geo.i, geo.j, c(geo.d0), c(geo.L0), c(coef.k_axial))
    if geo.dim == 3:
        return base + (c(coef.k_twist), c(coef.k_bend), c(geo.frame))  # C0 = [e0, a0, b0]
    return base + (c(coef.k_bend),)


def _bond_operands(geo, coef, dtype):
    """(operands, scaled) of the force pass and the step: the law's operands with the end
    table and the strength factors (2D: table, s_b; 3D: s_b, table)."""
    sscale, scaled = _scale(geo, dtype)
    tail = (sscale, geo.table) if geo.dim == 3 else (geo.table, sscale)
    return _law_operands(geo, coef, dtype) + tail, scaled


def _targets(dim):
    """(force, step, energy) target names by dtype for the dimension."""
    if dim == 3:
        return _TARGETS3, _STEP_TARGETS3, _ENERGY_TARGETS3
    return _TARGETS, _STEP_TARGETS, _ENERGY_TARGETS


def _ends(m, dim, dtype):
    """The kernel's scratch for the bond loads: 2M + 1 rows of the DOFs' loads (3 in 2D: a row
    per bond end; 6 in 3D, where the kernel keeps one 9-value record a bond in the same buffer)."""
    return jax.ShapeDtypeStruct((2 * m + 1, 3 * (dim - 1)), dtype)


def _call(u, rot, intact, geo, coef, breaking: bool):
    dt = u.dtype
    scalars = jnp.stack(_law_scalars(coef, dt, geo.dim))
    bonds, scaled = _bond_operands(geo, coef, dt)
    n, m = rot.shape[0], geo.L0.shape[0]
    spin = jax.ShapeDtypeStruct((n,) + ((3,) if geo.dim == 3 else ()), dt)  # τ: θ's or ω's shape
    out = (jax.ShapeDtypeStruct((n, geo.dim), dt), spin, jax.ShapeDtypeStruct((m,), jnp.bool_),
           _ends(m, geo.dim, dt))
    call = jax.ffi.ffi_call(_targets(geo.dim)[0][jnp.dtype(dt)], out, vmap_method="broadcast_all")
    f, tau, new_intact, _ = call(u, rot, intact, *bonds, scalars, breaking=bool(breaking),
                                 scaled=scaled)
    return f, tau, new_intact


@functools.partial(jax.custom_jvp, nondiff_argnums=(5,))
def _forces(u, rot, intact, geo, coef, breaking):
    return _call(u, rot, intact, geo, coef, breaking)


@_forces.defjvp
def _forces_jvp(breaking, primals, tangents):
    law = lambda *a: jax_forces.particle_forces(*a, breaking, "table")  # noqa: E731
    _, t_out = jax.jvp(law, primals, tangents)
    return _forces(*primals, breaking), t_out


def particle_forces(u, rot, intact, geo, coef, breaking: bool, reduction: str = "table"):
    """Beam force (N, dim) and moment ((N,) in 2D, (N, 3) in 3D) on every DE, and the updated intact mask
    (`jaxdem.engine.forces.particle_forces`'s signature; `reduction` is not used)."""
    del reduction
    check(geo, coef, dtype=u.dtype)
    return _forces(u, rot, intact, geo, coef, breaking)


def _step_call(state, geo, coef, boundary, cfg):
    dt, dtype = coef.dt, state.u.dtype
    t = (state.step + 1).astype(dt.dtype) * dt  # as jaxdem.engine.step
    U, V = boundary.motion(t, cfg.units)
    scalars = jnp.stack(_law_scalars(coef, dtype, geo.dim) + [jnp.asarray(x, dtype) for x in (dt, U, V)])
    bonds, scaled = _bond_operands(geo, coef, dtype)
    m = geo.L0.shape[0]
    fields = (state.u, state.rot, state.v, state.omega, state.f, state.tau)
    out = tuple(jax.ShapeDtypeStruct(x.shape, dtype) for x in fields) + (
        jax.ShapeDtypeStruct((m,), jnp.bool_), _ends(m, geo.dim, dtype))
    # state in place: without the aliases XLA copied the seven new state arrays back into
    # the scan carry every step (≈ 100 µs a step on 26 k DEs). Safe: every phase writes
    # only entries it has read (drift: its DE; bonds: their mask; reduce: f, τ of its DE).
    call = jax.ffi.ffi_call(_targets(geo.dim)[1][jnp.dtype(dtype)], out, vmap_method="broadcast_all",
                            input_output_aliases={k: k for k in range(7)})
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    u, rot, v, omega, f, tau, intact, _ = call(
        *fields, state.intact, *bonds, c(coef.inv_m), c(coef.inv_J),
        boundary.fixed, boundary.moving, scalars,
        breaking=bool(cfg.breaking), scaled=scaled, axis=int(boundary.axis))
    return type(state)(u=u, rot=rot, v=v, omega=omega, f=f, tau=tau, intact=intact,
                       step=state.step + 1)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def _step(state, geo, coef, boundary, cfg):
    return _step_call(state, geo, coef, boundary, cfg)


@_step.defjvp
def _step_jvp(cfg, primals, tangents):
    fn = lambda s, g, c, b: jax_step.step(s, g, c, b, cfg)  # noqa: E731
    _, t_out = jax.jvp(fn, primals, tangents)
    return _step(*primals, cfg), t_out


def step(state, geo, coef: Coef, boundary: Boundary, cfg):
    """One velocity-Verlet step, as `jaxdem.engine.step.step`, in one kernel call."""
    check(geo, coef, cfg, boundary, state.u.dtype)
    return _step(state, geo, coef, boundary, cfg)


@jax.custom_jvp
def _energy(u, rot, intact, geo, coef):
    dtype = u.dtype
    call = jax.ffi.ffi_call(_targets(geo.dim)[2][jnp.dtype(dtype)],
                            jax.ShapeDtypeStruct(geo.L0.shape, dtype), vmap_method="broadcast_all")
    U = call(u, rot, *_law_operands(geo, coef, dtype))
    return jnp.sum(jnp.where(intact, U, 0.0))


@_energy.defjvp
def _energy_jvp(primals, tangents):
    _, t_out = jax.jvp(jax_forces.strain_energy, primals, tangents)
    return _energy(*primals), t_out


def strain_energy(u, rot, intact, geo, coef):
    """Σ U over intact bonds, as `jaxdem.engine.forces.strain_energy`."""
    check(geo, coef, dtype=u.dtype)
    return _energy(u, rot, intact, geo, coef)


def kernel_stats(reset: bool = False) -> tuple[float, int]:
    """(seconds inside the force pass, number of passes) since the last reset: how much
    of a step the kernel takes (bench/step.py)."""
    _require()
    fn = _STATE["lib"].jaxdem_kernel_stats
    sec, calls = ctypes.c_double(), ctypes.c_int64()
    fn(ctypes.byref(sec), ctypes.byref(calls), ctypes.c_int(int(reset)))
    return sec.value, calls.value
