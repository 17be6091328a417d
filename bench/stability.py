"""Long numerical-stability checks (the fast ones are tests/statics/test_stability.py).

    python bench/stability.py                      # all four parts, ≈ minutes on 2 cores
    python bench/stability.py --parts energy --steps 1000000
    python bench/stability.py --parts blowup gradient --out docs/figures/stability

1. energy: free vibration of a free 8×7 lattice (56 DE, 139 bonds, random small
   displacements, velocities and spins, net momentum and angular momentum removed) for `--steps` Verlet steps at several Δt
   fractions; relative energy error e(t) = E(t)/E(0) − 1 split into a drift (change of
   the linear fit over the run) and a fluctuation (max |e − fit|); log-log slopes
   against Δt (Verlet: fluctuation ∝ Δt², no secular drift). The same at 0.15 in
   float32 (displacement form) for the float32 vs float64 drift.
2. blowup: the largest stable fraction found empirically (bisection on "the energy of a
   free run stays below 10 × E(0) for 20 000 steps") on the 10×9 lattice and the embedded
   porous sample, at vanishing (× 1e-6) and at finite initial motion (u 0.003 r̄, v and ω
   0.01 internal units), against Δt_c of eq. 8 and the linear limit 2/ω_max that
   `stability.time_step` enforces.
   edge: max E/E0 at fixed fractions 0.9–1.001 of that limit, both amplitudes.
3. gradient: d(strain energy after 1e4 steps)/dE_B and /dρ_DE by forward mode
   (`jax.jvp`) and by reverse mode with a checkpointed scan body, against central
   differences.
Prints tables, writes `--out`.json and `--out`_energy.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxdem  # noqa: F401  (float64)
from jaxdem import io
from jaxdem.engine import driver, forces
from jaxdem.engine.beam import coefficients
from jaxdem.engine.boundary import free
from jaxdem.engine.step import refresh_forces, step as jax_step
from jaxdem.statics import stability
from jaxdem.defaults import sample_path
from jaxdem.sample import triangular_lattice
from jaxdem.engine.state import BeamParams, Params, make_geometry, rest_state
from jaxdem.units import Units

BEAM = BeamParams()


def free_system(sample, precision="float64", amp=0.01, seed=0, spin=False):
    """Every DE free; random displacements [r̄], velocities and spins (internal units);
    spin=False removes the rigid-body motion."""
    units = Units.for_sample(sample.mean_radius, sample.de_density)
    dtype = driver.DTYPES[precision]
    geo = make_geometry(sample, units, dtype)
    k = jax.random.split(jax.random.PRNGKey(seed), 3)
    n = sample.n_particles
    st = dataclasses.replace(rest_state(geo, dtype),
                             u=amp * jax.random.normal(k[0], (n, 2), dtype),
                             v=0.01 * jax.random.normal(k[1], (n, 2), dtype),
                             omega=0.01 * jax.random.normal(k[2], (n,), dtype))
    if not spin:
        st = without_rigid_motion(st, geo, sample, units)
    dtc = stability.critical_dt(sample, BEAM.young, BEAM.radius_ratio, sample.de_density)
    return units, geo, st, dtc


def without_rigid_motion(st, geo, sample, units):
    """Remove the net momentum and the net angular momentum (about the centre of mass).

    A free lattice that spins as a whole turns by more than π within 1e6 steps; the chord
    rotation β is wrapped to (−π, π] (docs/model.md §3), so φ = θ − β then jumps by 2π and the
    bond energy explodes — the model is not meant for finite rigid rotations."""
    p = Params(beam=BEAM, de_density=sample.de_density, dt=1.0)
    coef = coefficients(p, geo, units, st.u.dtype)
    m, J = coef.mass, coef.inertia
    x = geo.x0 + st.u
    xc = jnp.sum(m[:, None] * x, axis=0) / jnp.sum(m)
    v = st.v - jnp.sum(m[:, None] * st.v, axis=0) / jnp.sum(m)
    r = x - xc
    L = jnp.sum(m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) + J * st.omega)
    spin = L / jnp.sum(m * jnp.sum(r * r, axis=1) + J)
    v = v - spin * jnp.stack([-r[:, 1], r[:, 0]], axis=1)
    return dataclasses.replace(st, v=v, omega=st.omega - spin)


def energy_run(sample, fraction, steps, precision="float64", records=1000, spin=False):
    units, geo, st, dtc = free_system(sample, precision, spin=spin)
    stride = max(1, steps // records)
    cfg = driver.Config(units=units, stride=stride, records=min(records, 100),
                           breaking=False, precision=precision)
    p = Params(beam=BEAM, de_density=sample.de_density, dt=fraction * dtc)
    st = driver.initial_state(st, geo, p, cfg)
    coef = coefficients(driver.as_params(p), geo, units, cfg.dtype)
    m0 = driver.measure(st, geo, coef, free(geo.n_particles), cfg, jnp.asarray(geo.n_bonds, cfg.dtype))
    e0 = float(m0["kinetic_energy"] + m0["strain_energy"])
    t0 = time.perf_counter()
    try:
        tr = driver.simulate(st, geo, p, free(geo.n_particles), cfg, steps)
    except driver.NonFiniteError as err:
        return dict(fraction=fraction, precision=precision, spin=spin, steps=steps,
                    wall_s=time.perf_counter() - t0, drift=float("nan"),
                    fluctuation=float("nan"), max_error=float("inf"), max_abs_theta=float("nan"),
                    error=str(err), series=[])
    wall = time.perf_counter() - t0
    h = tr.history
    e = (h["kinetic_energy"] + h["strain_energy"]) / e0 - 1.0
    t = h["time"] / h["time"][-1]
    fit = np.polyfit(t, e, 1)
    return dict(fraction=fraction, precision=precision, spin=spin, steps=tr.n_steps, wall_s=wall,
                max_abs_theta=float(jnp.abs(tr.state.rot).max()),
                drift=float(fit[0]), fluctuation=float(np.abs(e - np.polyval(fit, t)).max()),
                max_error=float(np.abs(e).max()), series=e[:: max(1, e.size // 400)].tolist())


def stays_bounded(units, geo, st, sample, dt, steps=20_000):
    """Energy below 10 × E(0) for `steps` steps (near the limit a bounded run's true
    energy swings away from E(0) — Verlet keeps a shadow energy — but by far less)."""
    cfg = driver.Config(units=units, stride=steps // 100, records=100, breaking=False)
    p = Params(beam=BEAM, de_density=sample.de_density, dt=dt)
    s0 = driver.initial_state(st, geo, p, cfg)
    try:
        tr = driver.simulate(s0, geo, p, free(geo.n_particles), cfg, steps)
    except driver.NonFiniteError:
        return False
    e = tr.history["kinetic_energy"] + tr.history["strain_energy"]
    return bool(np.all(np.isfinite(e)) and e.max() < 10.0 * e[0])


def blowup(sample, name, scale=1.0, tol=1e-3):
    """Largest bounded Δt by bisection, initial motion (u 0.003 r̄, v, ω 0.01) × scale."""
    units, geo, st, dtc = free_system(sample, amp=0.003)
    st = dataclasses.replace(st, u=scale * st.u, v=scale * st.v, omega=scale * st.omega)
    limit = stability.stability_limit(sample, BEAM.young, BEAM.radius_ratio, sample.de_density)
    lo, hi = 0.8 * limit, 1.05 * limit
    while not stays_bounded(units, geo, st, sample, lo):
        lo, hi = 0.8 * lo, lo
    assert not stays_bounded(units, geo, st, sample, hi)
    while hi / lo - 1 > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stays_bounded(units, geo, st, sample, mid) else (lo, mid)
    refused = None
    for f in np.arange(0.500, 1.000, 0.001):  # the smallest fraction time_step refuses
        try:
            stability.time_step(sample, BEAM.young, BEAM.radius_ratio, sample.de_density, f)
        except stability.TimeStepError:
            refused = float(f)
            break
    return dict(sample=name, amplitude=scale, n_de=sample.n_particles, n_bonds=sample.n_bonds,
                exact_limit_over_dtc=limit / dtc, empirical_over_dtc=0.5 * (lo + hi) / dtc,
                empirical_over_exact=0.5 * (lo + hi) / limit, first_refused_fraction=refused)


def edge(sample, fractions=(0.9, 0.95, 0.98, 0.99, 0.999, 1.001), steps=20_000):
    """max E/E0 over `steps` at fixed fractions of 2/ω_max, linear (× 1e-6) and finite motion."""
    rows = []
    limit = stability.stability_limit(sample, BEAM.young, BEAM.radius_ratio, sample.de_density)
    for scale in (1e-6, 1.0):
        units, geo, st, _ = free_system(sample, amp=0.003)
        st = dataclasses.replace(st, u=scale * st.u, v=scale * st.v, omega=scale * st.omega)
        for f in fractions:
            cfg = driver.Config(units=units, stride=steps // 200, records=200, breaking=False)
            p = Params(beam=BEAM, de_density=sample.de_density, dt=f * limit)
            try:
                tr = driver.simulate(driver.initial_state(st, geo, p, cfg), geo, p, free(geo.n_particles), cfg, steps)
                e = tr.history["kinetic_energy"] + tr.history["strain_energy"]
                rows.append(dict(amplitude=scale, of_limit=f, max_growth=float(e.max() / e[0]),
                                 non_finite_step=None))
            except driver.NonFiniteError as err:
                step = int(str(err).split("by step ")[1].split()[0])
                rows.append(dict(amplitude=scale, of_limit=f, max_growth=float("inf"),
                                 non_finite_step=step))
    return rows


def gradient(sample, steps=10_000):
    units, geo, st0, dtc = free_system(sample, amp=0.003)
    cfg = driver.Config(units=units, breaking=False)
    dt = 0.15 * dtc

    def energy(young, rho, checkpoint=False):
        p = Params(beam=BeamParams(young=young), de_density=rho, dt=dt)
        coef = coefficients(p, geo, units, jnp.float64)
        s = refresh_forces(st0, geo, coef, cfg)
        body = lambda c, _: (jax_step(c, geo, coef, free(geo.n_particles), cfg), None)  # noqa: E731
        s, _ = jax.lax.scan(jax.checkpoint(body) if checkpoint else body, s, None, length=steps)
        return forces.strain_energy(s.u, s.rot, s.intact, geo, coef)

    y, r = jnp.float64(BEAM.young), jnp.float64(sample.de_density)
    f = jax.jit(energy)
    t0 = time.perf_counter()
    jv_y = float(jax.jit(lambda a, b: jax.jvp(lambda q: energy(q, b), (a,), (1.0,))[1])(y, r))
    jv_r = float(jax.jit(lambda a, b: jax.jvp(lambda q: energy(a, q), (b,), (1.0,))[1])(y, r))
    t_jvp = time.perf_counter() - t0
    t0 = time.perf_counter()
    rev = jax.jit(jax.grad(lambda a, b: energy(a, b, True), argnums=(0, 1)))(y, r)
    t_rev = time.perf_counter() - t0
    out = dict(steps=steps, value=float(f(y, r)), jvp_s=t_jvp, checkpointed_grad_s=t_rev)
    for name, g_f, g_r, x, fn in (("young", jv_y, rev[0], y, lambda q: f(q, r)),
                                  ("de_density", jv_r, rev[1], r, lambda q: f(y, q))):
        h = 1e-6 * float(x)
        fd = float((fn(x + h) - fn(x - h)) / (2 * h))
        out[name] = dict(jvp=g_f, reverse_checkpointed=float(g_r), central_fd=fd,
                         finite=bool(np.isfinite(g_f) and np.isfinite(float(g_r))),
                         rel_err_jvp=abs(g_f / fd - 1), rel_err_reverse=abs(float(g_r) / fd - 1))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", default=["energy", "blowup", "edge", "gradient"])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--fractions", nargs="+", type=float, default=[0.05, 0.1, 0.2, 0.4])
    ap.add_argument("--grad-steps", type=int, default=10_000)
    ap.add_argument("--out", default="docs/figures/stability")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    res = {}
    small = triangular_lattice(8, 7)
    if "energy" in a.parts:
        rows = [energy_run(small, f, a.steps) for f in a.fractions]
        rows.append(energy_run(small, 0.15, a.steps, "float32"))
        rows.append(energy_run(small, 0.15, a.steps, "float64"))
        rows.append(energy_run(small, 0.2, a.steps, "float64", spin=True))  # rigid spin kept
        f64 = [r for r in rows if r["precision"] == "float64" and r["fraction"] in a.fractions
               and not r["spin"]]
        lf = np.log([r["fraction"] for r in f64])
        slope = float(np.polyfit(lf, np.log([r["fluctuation"] for r in f64]), 1)[0])
        res["energy"] = dict(rows=rows, fluctuation_slope=slope)
        print(f"energy, {small.n_particles} DE, {small.n_bonds} bonds, {a.steps} steps each:")
        print(f"{'precision':9} {'fraction':>8} {'spin':>5} {'wall s':>7} {'drift':>10} "
              f"{'fluct':>10} {'max':>10} {'max |θ|':>8}")
        for r in rows:
            print(f"{r['precision']:9} {r['fraction']:8.3f} {str(r['spin']):>5} {r['wall_s']:7.1f} "
                  f"{r['drift']:10.2e} {r['fluctuation']:10.2e} {r['max_error']:10.2e} "
                  f"{r['max_abs_theta']:8.3g} {r.get('error', '')[:60]}")
        print(f"  log-log slope of the fluctuation against Δt (float64): {slope:.2f}", flush=True)
        plot_energy(rows, out)
    if "blowup" in a.parts:
        rows = [blowup(smp, name, scale) for smp, name in
                ((triangular_lattice(10, 9), "lattice 10x9"),
                 (io.read_sample(sample_path("porous")), "embedded porous"))
                for scale in (1e-6, 1.0)]
        res["blowup"] = rows
        print(f"{'sample':16} {'DE':>5} {'amplitude':>9} {'exact/Δt_c':>10} {'empirical/Δt_c':>14} "
              f"{'empirical/exact':>15} {'first refused':>13}")
        for r in rows:
            print(f"{r['sample']:16} {r['n_de']:5d} {r['amplitude']:9.0e} {r['exact_limit_over_dtc']:10.4f} "
                  f"{r['empirical_over_dtc']:14.4f} {r['empirical_over_exact']:15.4f} "
                  f"{r['first_refused_fraction']:13.3f}", flush=True)
    if "edge" in a.parts:
        rows = edge(triangular_lattice(10, 9))
        res["edge"] = rows
        print("10×9 lattice, 20 000 steps at fixed fractions of 2/ω_max: max E/E0")
        for r in rows:
            nf = f"non-finite by step {r['non_finite_step']}" if r["non_finite_step"] else ""
            print(f"  motion × {r['amplitude']:g}  {r['of_limit']:.3f}  {r['max_growth']:.3g} {nf}",
                  flush=True)
    if "gradient" in a.parts:
        g = gradient(triangular_lattice(10, 9), a.grad_steps)
        res["gradient"] = g
        print(f"gradient of the strain energy after {g['steps']} steps (10×9 lattice), "
              f"jvp {g['jvp_s']:.1f} s, checkpointed reverse {g['checkpointed_grad_s']:.1f} s:")
        for k in ("young", "de_density"):
            d = g[k]
            print(f"  d/d{k}: jvp {d['jvp']:.10e}  reverse {d['reverse_checkpointed']:.10e}  "
                  f"FD {d['central_fd']:.10e}  rel err {d['rel_err_jvp']:.1e} / "
                  f"{d['rel_err_reverse']:.1e}", flush=True)
    prev = json.loads(Path(f"{out}.json").read_text()) if Path(f"{out}.json").exists() else {}
    prev.update(res)
    Path(f"{out}.json").write_text(json.dumps(prev, indent=1))
    print("reproduce: python bench/stability.py " + " ".join(sys.argv[1:] if argv is None else argv))


def plot_energy(rows, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for r in rows:
        if r["spin"] or not r["series"]:
            continue
        s = np.asarray(r["series"])
        a1.plot(np.linspace(0, r["steps"], s.size), s, lw=0.7,
                label=f"{r['precision']} {r['fraction']:g}")
    a1.set(xlabel="step", ylabel="E/E0 − 1", yscale="symlog", title="free vibration")
    a1.set_yscale("symlog", linthresh=1e-9)
    a1.legend(fontsize=7)
    f64 = sorted((r for r in rows if r["precision"] == "float64" and not r["spin"]), key=lambda r: r["fraction"])
    fr = np.array([r["fraction"] for r in f64])
    a2.loglog(fr, [r["fluctuation"] for r in f64], "o-", label="fluctuation (f64)")
    a2.loglog(fr, [max(abs(r["drift"]), 1e-18) for r in f64], "s-", label="|drift| (f64)")
    a2.loglog(fr, f64[0]["fluctuation"] * (fr / fr[0]) ** 2, "k--", lw=0.8, label="slope 2")
    for r in rows:
        if r["precision"] == "float32":
            a2.loglog([r["fraction"]], [r["fluctuation"]], "v", label="fluctuation f32")
            a2.loglog([r["fraction"]], [max(abs(r["drift"]), 1e-18)], "^", label="|drift| f32")
    a2.set(xlabel="Δt / Δt_c", ylabel="relative energy error")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{out}_energy.png", dpi=110)


if __name__ == "__main__":
    main()
