"""3D static tensile solve (along z): direct LU against preconditioned CG, by sample size.

    python bench/statics.py --cubic 13 20 27 37 47 --dense 2000 20000 --lu-mem 6

Samples: jittered simple-cubic blocks n³ (`cubic_lattice`, every centre moved by a
Gaussian of 0.05 r̄ so that no bond is exactly axis-aligned) and dense random packings
(`dense`, ~N spheres, seed 0; cached under --cache as HDF5). For each: the assembly of K
(E_B = 1, λ = 0.3; the second call, the first also compiles the element Jacobian), then

- LU of the held system in a child process capped at --lu-mem GiB of address space
  (peak RSS from the child's rusage; "over" where the cap was hit or the estimate from
  the previous size says it would be): "colamd" = the former path (SuperLU's default
  COLAMD ordering and partial pivoting on the unscaled K_ff, what `spsolve` does),
  "sym" = `jaxdem.statics.linear.symmetric_lu` (scaled system, MMD on A + Aᵀ,
  symmetric mode), L+U entries and time;
- CG with point Jacobi, with 6×6 block Jacobi, and with pyamg smoothed aggregation
  (rigid-body modes as near-null space) as preconditioner, at --rtol (setup, solve,
  iterations), each with the relative error of E and ν against the reference (the sym
  LU where it ran, else AMG-CG at rtol 1e-14, marked *).

--eig times `max_frequency` (eigsh, "LA", tol 1e-4) on the largest sample of each kind.
Output: a table on stdout and JSON (--out).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def lu_child(path: str, variant: str, mem_gib: float) -> None:
    """Factor and solve the saved system in this (child) process, print JSON."""
    lim = int(mem_gib * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    z = np.load(path)
    A = sp.csc_matrix((z["data"], z["indices"], z["indptr"]), shape=tuple(z["shape"]))
    b = z["b"]
    t, c = time.perf_counter(), time.process_time()
    try:
        if variant == "colamd":
            lu = spla.splu(A, permc_spec="COLAMD")
        else:
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
        tf = time.perf_counter() - t
        x = lu.solve(b)
    except MemoryError:
        print(json.dumps(dict(over=True)))
        return
    ts = time.perf_counter() - t - tf
    np.save(path + ".x.npy", x)
    hwm = [ln for ln in Path("/proc/self/status").read_text().splitlines() if ln.startswith("VmHWM")]
    rss = float(hwm[0].split()[1]) / 2**20 if hwm else float("nan")  # (ru_maxrss survives exec)
    print(json.dumps(dict(over=False, factor_s=tf, solve_s=ts, cpu_s=time.process_time() - c,
                          nnz=int(lu.L.nnz + lu.U.nnz), rss_gib=rss)))


def run_lu(A, b, variant, mem_gib):
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "sys.npz")
        A = sp.csc_matrix(A)
        np.savez(p, data=A.data, indices=A.indices, indptr=A.indptr, shape=np.array(A.shape), b=b)
        r = subprocess.run([sys.executable, __file__, "--lu-child", p, variant, str(mem_gib)],
                           capture_output=True, text=True)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        if r.returncode != 0 or not lines:
            return dict(over=True, note=(r.stderr.strip().splitlines() or ["killed"])[-1][:120])
        out = json.loads(lines[-1])
        if not out["over"]:
            out["x"] = np.load(p + ".x.npy")
        return out


def jittered_cubic(n):
    from jaxdem.sample.lattice import cubic_lattice
    s = cubic_lattice(n, n, n)
    rng = np.random.default_rng(0)
    return dataclasses.replace(s, position=s.position + 0.05 * s.mean_radius * rng.standard_normal(s.position.shape))


def dense_sample(n, cache):
    from jaxdem import io
    from jaxdem.sample import dense
    r = 3.3e-9
    side = (n * 4.0 / 3.0 * np.pi * (1 + 0.125**2) / 0.63) ** (1 / 3) * r  # φ ≈ 0.63
    p = Path(cache) / f"dense3d_{n}.h5"
    if p.exists():
        return io.read_sample(p), 0.0
    t = time.perf_counter()
    s = dense([side] * 3, r, seed=0)
    gen = time.perf_counter() - t
    p.parent.mkdir(parents=True, exist_ok=True)
    io.write_sample(s, p)
    return s, gen


def measure(name, s, args, prev_nnz):
    from jaxdem.statics import linear as statics
    from jaxdem.tensile import static as ts
    row = dict(sample=name, n_de=int(s.n_particles), n_bonds=int(s.n_bonds))
    t = time.perf_counter()
    K = statics.stiffness(s, 1.0, 0.3)
    row["assembly_first_s"] = time.perf_counter() - t
    t = time.perf_counter()
    K = statics.stiffness(s, 1.0, 0.3)
    row["assembly_s"] = time.perf_counter() - t
    axis, strain = 2, 1e-4
    fixed, u = ts.constraints(s, axis, strain * s.extent()[axis])
    row["dofs"], row["free"], row["K_nnz"] = int(fixed.size), int((~fixed).sum()), int(K.nnz)
    A, b, sc = statics.held_system(K, fixed, u)

    def moduli(x):
        r = ts.result(s, K, x, strain, axis)
        return r.young, r.poisson

    ref = None
    for variant in ("colamd", "sym"):
        est = prev_nnz.get(variant)
        if est is not None and est * 12 / 2**30 * 1.3 > args.lu_mem:  # bytes per entry ≈ 8 + 4
            row[variant] = dict(over=True, note="estimated over the cap")
            continue
        if variant == "colamd":
            free = np.flatnonzero(~fixed)
            Kc = K.tocsc()
            rhs = -(Kc[free][:, np.flatnonzero(fixed)] @ u[fixed])
            out = run_lu(Kc[free][:, free], rhs, variant, args.lu_mem)
            if not out["over"]:
                x = u.copy()
                x[free] = out.pop("x")
        else:
            out = run_lu(A, b, variant, args.lu_mem)
            if not out["over"]:
                x = u + np.where(fixed, 0.0, sc * out.pop("x"))
        if not out["over"]:
            out["E"], out["nu"] = moduli(x)
            out["resid"] = float(np.linalg.norm(A @ np.where(fixed, 0, (x - u) / sc) - b) / np.linalg.norm(b))
            prev_nnz[variant] = out["nnz"]
            if variant == "sym":
                ref = out["E"], out["nu"]
        row[variant] = out
        print(f"  lu {variant}: {out}", flush=True)
    if ref is None:
        y, info = statics.iterate(A, b, "amg", block=6, modes=_modes(s, fixed, sc), rtol=1e-14)
        ref = moduli(u + np.where(fixed, 0.0, sc * y))
        row["ref"] = "amg rtol 1e-14"
    else:
        row["ref"] = "sym LU"
    row["E_ref"], row["nu_ref"] = ref
    for label, method, kw in (("cg_point", "cg", dict(jacobi="point")), ("cg_block", "cg", dict(jacobi="block")),
                              ("amg", "amg", {})):
        if method == "amg" and statics._pyamg() is None:
            row[label] = dict(skipped="pyamg not installed")
            continue
        if label == "cg_point" and row["free"] > args.point_max:
            row[label] = dict(skipped=f"free DOFs > {args.point_max}")
            continue
        for rtol in args.rtol:
            modes = _modes(s, fixed, sc) if method == "amg" else None
            c = time.process_time()
            y, info = statics.iterate(A, b, method, block=6, modes=modes, rtol=rtol, **kw)
            info["cpu_s"] = time.process_time() - c
            E, nu = moduli(u + np.where(fixed, 0.0, sc * y))
            info.update(E_err=abs(E / ref[0] - 1), nu_err=abs(nu / ref[1] - 1), rtol=rtol)
            row.setdefault(label, []).append(info)
            print(f"  {label} rtol {rtol:g}: {info}", flush=True)
    if args.eig is not None and s.n_particles >= args.eig:
        t = time.perf_counter()
        w = statics.max_frequency(s, 1.0, 0.3, 1.0)
        row["eig"] = dict(s=time.perf_counter() - t, omega=w)
        print(f"  max_frequency: {row['eig']}", flush=True)
    return row


def _modes(s, fixed, sc):
    from jaxdem.statics import linear as statics

    m = statics.rigid_modes(s)
    m[fixed] = 0.0
    return m / sc[:, None]


def table(rows):
    def f(x, fmt="{:.2f}"):
        return "—" if x is None else fmt.format(x)

    def lu(r):
        if r.get("over"):
            return "over cap"
        return (f"{r['nnz'] / 1e6:.1f} M / {r['rss_gib']:.2f} GiB / {r['factor_s'] + r['solve_s']:.1f} s "
                f"({r['cpu_s']:.1f})")

    def it(r):
        if isinstance(r, dict):
            return "skipped"
        r = r[-1]
        return (f"{r['setup_s'] + r['solve_s']:.1f} s ({r['cpu_s']:.1f}), {r['iterations']} it, "
                f"{r['E_err']:.0e}/{r['nu_err']:.0e}")

    out = ["| sample | DE | DOFs (free) | assembly s | LU colamd | LU sym | CG Jacobi | CG block-Jacobi | AMG-CG |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        star = "" if r["ref"] == "sym LU" else " *"
        out.append(f"| {r['sample']} | {r['n_de']} | {r['dofs']} ({r['free']}) | {r['assembly_s']:.2f} | "
                   f"{lu(r['colamd'])} | {lu(r['sym'])} | {it(r['cg_point'])} | {it(r['cg_block'])} | "
                   f"{it(r['amg'])}{star} |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cubic", type=int, nargs="*", default=[13, 20, 27, 37, 47])
    p.add_argument("--dense", type=int, nargs="*", default=[2000, 20000])
    p.add_argument("--rtol", type=float, nargs="*", default=[1e-12])
    p.add_argument("--lu-mem", type=float, default=6.0, help="address-space cap of the LU child [GiB]")
    p.add_argument("--point-max", type=int, default=10**9, help="skip point-Jacobi CG above this many free DOFs")
    p.add_argument("--eig", type=int, default=None, metavar="N",
                   help="time max_frequency on the samples of at least N DE")
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "jaxdem_bench_statics"))
    p.add_argument("--out", default=None)
    p.add_argument("--lu-child", nargs=3, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.lu_child:
        return lu_child(a.lu_child[0], a.lu_child[1], float(a.lu_child[2]))
    import jax
    jax.config.update("jax_enable_x64", True)
    rows = []
    for kind, sizes in (("cubic", a.cubic), ("dense", a.dense)):
        prev = {}
        for n in sizes:
            if kind == "cubic":
                s, name, gen = jittered_cubic(n), f"cubic {n}³", 0.0
            else:
                s, gen = dense_sample(n, a.cache)
                name = f"dense ~{n}"
            print(f"{name}: {s.n_particles} DE, {s.n_bonds} bonds (generated in {gen:.0f} s)", flush=True)
            for v in ("colamd", "sym"):  # fill grows ~ n^(4/3) in 3D: scale the last size's count
                if v in prev:
                    prev[v] *= (s.n_particles / prev["_n"]) ** (4 / 3)
            row = measure(name, s, a, prev)
            prev["_n"] = s.n_particles
            row["generate_s"] = gen
            rows.append(row)
            if a.out:
                Path(a.out).write_text(json.dumps(rows, indent=1, default=float))
    print(table(rows))


if __name__ == "__main__":
    main()
