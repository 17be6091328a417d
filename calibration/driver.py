"""`calibrate(sample, targets)`: beam parameters from macroscopic targets, two ways.

Two exact stages (E and ν do not depend on σ_B^f):
1. elastic — (E_B[, λ]) so that the static E (and ν) hit the targets;
2. strength — σ_B^f so that the UTS of the masked tensile test (`StrengthProtocol`)
   hits σ_f, with E_B and λ from stage 1.

method="gradient": Gauss–Newton steps in log-parameter space, as an optax transform
(`gauss_newton`, chained with `optax.clip` on the log step). The residuals
r = log(achieved/target) are square and smooth in log θ (E ∝ E_B exactly, σ_f ∝ σ_B^f to
0.3 %), so Gauss–Newton is Newton here and converges in one to three steps; Adam needs
tens of gradient evaluations and L-BFGS spends evaluations on line searches. Stage 1 takes
values and Jacobians from the implicit static model; stage 2 steps on the first-failure
surrogate anchored on the last masked run (the surrogate is rescaled to pass through the
masked UTS, keeping its slopes), and every step is checked by a masked run.

method="derivative-free": the same forward models, scipy only — a secant iteration in
log space for one parameter, Nelder–Mead for two.

Both stop at the first evaluated point whose outputs are all within `tol` of the targets,
and count their cost in forward-run equivalents (FE): a forward is one static solve
(stage 1) or one masked tensile run (stage 2); a gradient counts as its measured time
divided by the mean forward time of its stage.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
import scipy.optimize as so

from calibration.objectives import StaticModel
from jaxdem import defaults
from jaxdem.engine.state import BeamParams
from jaxdem.sample.base import Sample
from jaxdem.tensile import run as tensile

METHODS = ("gradient", "derivative-free")
RADIUS_RATIO_RANGE = (0.05, 1.0)  # λ searched for a Poisson target
MAX_FAILURE_STRAIN = 1e-2  # σ_f/E beyond this is outside the small-strain model


class CalibrationError(ValueError):
    """Targets that cannot be met (or a calibration that did not converge)."""


@dataclasses.dataclass(frozen=True)
class Targets:
    """young: E [Pa]; strength: σ_f [Pa]; poisson: ν [-] or None (λ kept)."""

    young: float = 220e9
    strength: float = 200e6
    poisson: float | None = None


@dataclasses.dataclass(frozen=True)
class StrengthProtocol:
    """How σ_f is measured: UTS of `jaxdem.tensile.tensile_test` with these arguments.

    strain_rate None: rate_fraction × the equilibrium limit σ_f/(n L_x sqrt(ρ E)) of
    docs/model.md §5 at the targets (0.25: the embedded sample's UTS is the same to 0.05 % from
    0.25 to 0.5 of the limit and 2.8 % higher at 0.9). max_strain = overshoot × the
    surrogate's failure strain (the run must pass the peak; it is extended if not).
    """

    protocol: str = "quasistatic"
    strain_rate: float | None = None
    rate_fraction: float = 0.25
    record_every: int = 4
    dt_fraction: float = defaults.DT_FRACTION
    overshoot: float = 1.25

    def rate(self, sample: Sample, targets: Targets) -> float:
        if self.strain_rate is not None:
            return float(self.strain_rate)
        lx = float(sample.extent()[0])
        rho = sample.de_density * sample.de_volume.sum() / sample.volume
        limit = targets.strength / (defaults.EQUILIBRIUM_TRANSITS * lx * math.sqrt(rho * targets.young))
        return float(f"{self.rate_fraction * limit:.3g}")

    def run(self, sample: Sample, beam: BeamParams, rate: float, failure_strain: float):
        """Masked tensile run passing the peak: (TensileResult, runs used)."""
        max_strain = self.overshoot * failure_strain
        for tries in range(1, 5):
            res = tensile.tensile_test(sample, strain_rate=rate, protocol=self.protocol, beam=beam,
                                       max_strain=max_strain, record_every=self.record_every,
                                       dt_fraction=self.dt_fraction)
            sig = res.history["stress"]
            if sig[-1] < 0.9 * sig.max():
                return res, tries
            max_strain *= 2.0
        raise CalibrationError(f"no stress peak up to strain {max_strain:.3g}")


@dataclasses.dataclass
class CalibrationResult:
    beam: BeamParams
    targets: Targets
    achieved: dict  # young, poisson (static), strength (masked UTS), apparent_modulus
    iterates: list  # every evaluation: stage, kind, parameters, outputs, time
    cost: dict  # per stage: forwards, gradients, forward_equivalents, wall_time_s
    method: str
    converged: bool
    strength_protocol: dict
    wall_time_s: float

    @property
    def iterations(self) -> int:
        return sum(c["iterations"] for c in self.cost.values())

    @property
    def forward_equivalents(self) -> float:
        return sum(c["forward_equivalents"] for c in self.cost.values())

    def summary(self) -> dict:
        return dict(beam_young=float(self.beam.young), beam_poisson=float(self.beam.poisson),
                    beam_radius_ratio=float(self.beam.radius_ratio),
                    beam_strength=float(self.beam.strength), young=self.achieved["young"],
                    strength=self.achieved["strength"], poisson=self.achieved["poisson"],
                    apparent_modulus=self.achieved["apparent_modulus"], iterations=self.iterations,
                    forward_equivalents=self.forward_equivalents, wall_time_s=self.wall_time_s,
                    converged=self.converged, method=self.method)

    def to_file_dict(self) -> dict:
        d = self.summary()
        d.update(targets=dataclasses.asdict(self.targets), achieved=self.achieved,
                 strength_protocol=self.strength_protocol, cost=self.cost, iterates=self.iterates)
        return d


def gauss_newton(damping: float = 1e-10) -> optax.GradientTransformationExtraArgs:
    """Optax transform: the Gauss–Newton step −(JᵀJ + μ diag(JᵀJ))⁻¹ Jᵀr from the extra
    args `jacobian` (m × n) and `residual` (m,); the incoming gradient is ignored."""

    def init(params):
        del params
        return optax.EmptyState()

    def update(updates, state, params=None, *, jacobian, residual, **extra):
        del updates, params, extra
        J, r = jnp.asarray(jacobian), jnp.asarray(residual)
        H = J.T @ J
        H = H + damping * jnp.diag(jnp.diag(H))
        return -jnp.linalg.solve(H, J.T @ r), state

    return optax.GradientTransformationExtraArgs(init, update)


def check_targets(t: Targets) -> Targets:
    for name, v in (("target Young's modulus", t.young), ("target strength", t.strength)):
        if v is None or not math.isfinite(float(v)) or float(v) <= 0:
            raise CalibrationError(f"{name} must be a positive finite number [Pa], got {v!r}")
    if t.strength / t.young > MAX_FAILURE_STRAIN:
        raise CalibrationError(
            f"unreachable targets: failure strain σ_f/E = {t.strength / t.young:.3g} exceeds "
            f"{MAX_FAILURE_STRAIN:g}, beyond the small-strain beam model")
    if t.poisson is not None and not (math.isfinite(float(t.poisson)) and -1 < t.poisson < 0.5):
        raise CalibrationError(f"target Poisson ratio must lie in (-1, 0.5), got {t.poisson!r}")
    return t


class _Done(Exception):
    pass


class _Stage:
    """Bookkeeping of one stage: iterates, forward/gradient counts and times."""

    def __init__(self, name, keys, targets, log, tol):
        self.name, self.keys, self.targets, self.log, self.tol = name, keys, targets, log, tol
        self.t0 = time.perf_counter()
        self.forward_times, self.gradient_times, self.other = [], [], []
        self.iterations, self.best, self.t1 = 0, None, None

    def rel(self, out):
        return {k: out[k] / self.targets[k] - 1.0 for k in self.keys}

    def record(self, kind, params, out, seconds, **extra):
        rel = self.rel(out) if all(k in out for k in self.keys) else {}
        it = dict(stage=self.name, kind=kind, iteration=self.iterations, seconds=seconds,
                  **{k: float(v) for k, v in params.items()}, **{k: float(v) for k, v in out.items()},
                  **{f"rel_{k}": float(v) for k, v in rel.items()}, **extra)
        self.log.append(it)
        return rel

    def converged(self, rel):
        return bool(rel) and all(abs(v) <= self.tol for v in rel.values())

    def stop(self):
        self.t1 = time.perf_counter()

    def cost(self):
        fwd = float(np.mean(self.forward_times)) if self.forward_times else float("nan")
        grads = [t / fwd for t in self.gradient_times]
        return dict(forwards=len(self.forward_times), gradients=len(self.gradient_times),
                    gradient_cost_fe=[round(g, 3) for g in grads],
                    surrogate_cost_fe=round(sum(self.other) / fwd, 4) if self.other else 0.0,
                    forward_equivalents=len(self.forward_times) + sum(grads) + sum(self.other) / fwd,
                    forward_time_s=fwd, iterations=self.iterations,
                    wall_time_s=(self.t1 or time.perf_counter()) - self.t0)


def _timed(f, *a):
    t = time.perf_counter()
    out = jax.block_until_ready(f(*a))
    return out, time.perf_counter() - t


def calibrate(sample: Sample, targets: Targets = Targets(), *, beam: BeamParams = BeamParams(),
              method: str = "gradient", tol: float = 5e-3, max_iter: int = 12,
              protocol: StrengthProtocol = StrengthProtocol(), max_log_step: float = 1.5,
              optimizer: str = "gauss-newton", verbose: bool = False) -> CalibrationResult:
    """Calibrate E_B, σ_B^f (and λ if `targets.poisson`) of `sample` (see module doc).

    beam: starting point (its ν_B is kept); tol: relative tolerance on every target;
    max_iter: iterations per stage; optimizer: "gauss-newton" (default) or "adam" (the
    gradient method's step rule, for comparison). Raises CalibrationError for bad or
    unreachable targets; returns converged=False if max_iter ran out.
    """
    wall0 = time.perf_counter()
    if method not in METHODS:
        raise CalibrationError(f"unknown method {method!r}; choose {' or '.join(METHODS)}")
    if not (math.isfinite(tol) and 0 < tol < 1):
        raise CalibrationError(f"tolerance must lie in (0, 1), got {tol!r}")
    targets = check_targets(targets)
    tensile.check_beam(beam)
    model = StaticModel(sample, poisson=float(beam.poisson))
    fit_lambda = targets.poisson is not None
    if fit_lambda:  # ν depends on λ only: refuse what no λ in range reaches
        lo, hi = (model.evaluate(1.0, lam)["poisson"] for lam in RADIUS_RATIO_RANGE)
        if not min(lo, hi) <= targets.poisson <= max(lo, hi):
            raise CalibrationError(
                f"unreachable Poisson ratio {targets.poisson:g}: this sample gives ν from "
                f"{min(lo, hi):.4g} to {max(lo, hi):.4g} for λ in {RADIUS_RATIO_RANGE}")
    log = []
    say = print if verbose else (lambda *a, **k: None)

    # ---- stage 1: elastic ------------------------------------------------------------
    keys = ("young", "poisson") if fit_lambda else ("young",)
    tgt = {"young": targets.young, "poisson": targets.poisson}
    st1 = _Stage("elastic", keys, tgt, log, tol)
    nu_b, lam0 = float(beam.poisson), float(beam.radius_ratio)
    n_p = 2 if fit_lambda else 1

    lam_arg = jnp.asarray(lam0)  # traced, so XLA does not constant-fold the assembly

    def unpack(x, lam=lam0):
        return jnp.exp(x[0]), (jnp.exp(x[1]) if fit_lambda else lam)

    def outputs(x, lam):
        r = model.response(*unpack(x, lam))
        return jnp.stack([r[k] for k in keys]), r

    t_star = jnp.asarray([tgt[k] for k in keys])
    x0 = jnp.log(jnp.asarray([float(beam.young), lam0][:n_p]))
    # compiled outside the timed evaluations
    value_c = jax.jit(lambda x, lam: outputs(x, lam)[1]).lower(x0, lam_arg).compile()
    jac_c = jax.jit(jax.jacfwd(lambda x, lam: jnp.log(outputs(x, lam)[0] / t_star))).lower(x0, lam_arg).compile()
    value_fn = lambda x: value_c(x, lam_arg)  # noqa: E731
    jac_fn = lambda x: jac_c(x, lam_arg)  # noqa: E731

    def forward1(x):
        out, dt = _timed(value_fn, x)
        out = {k: float(v) for k, v in out.items()}
        st1.forward_times.append(dt)
        young, lam = (float(v) for v in unpack(x))
        rel = st1.record("forward", dict(beam_young=young, beam_radius_ratio=lam), out, dt)
        say(f"[elastic] E_B={young:.5g} λ={lam:.4g} -> E={out['young']:.5g} ν={out['poisson']:.4g}")
        if st1.converged(rel):
            st1.best = (x, out)
            raise _Done
        return out

    try:
        if method == "gradient":
            _descend(x0, forward1, jac_fn, st1, keys, tgt, max_iter, max_log_step, optimizer)
        else:
            _derivative_free(x0, forward1, st1, keys, tgt, max_iter)
    except _Done:
        pass
    st1.stop()
    elastic_ok = st1.best is not None
    if not elastic_ok:
        raise CalibrationError(f"elastic stage did not reach {tol:g} in {max_iter} iterations")
    x_el, out_el = st1.best
    young_b, lam = (float(v) for v in unpack(x_el))
    ratio = out_el["strength_ratio"]

    # ---- stage 2: strength -----------------------------------------------------------
    st2 = _Stage("strength", ("strength",), {"strength": targets.strength}, log, tol)
    rate = protocol.rate(sample, targets)
    mk = lambda s: BeamParams(young=young_b, poisson=nu_b, radius_ratio=lam, strength=s)  # noqa: E731
    last = {}

    fixed = (jnp.asarray(young_b), jnp.asarray(lam))  # traced (no constant folding)

    def surrogate(xs, eb, lm):  # first-failure σ_1 [Pa] of log σ_B^f (E_B, λ fixed)
        return jnp.exp(xs[0]) * model.response(eb, lm)["strength_ratio"]

    sv = jax.jit(surrogate).lower(x0[:1], *fixed).compile()
    sj = jax.jit(jax.jacfwd(lambda xs, eb, lm: jnp.log(surrogate(xs, eb, lm))[None])).lower(x0[:1], *fixed).compile()
    sur_val = lambda xs: sv(xs, *fixed)  # noqa: E731
    sur_jac = lambda xs: sj(xs, *fixed)  # noqa: E731

    def forward2(xs):
        s_b = float(np.exp(xs[0]))
        t = time.perf_counter()
        res, runs = protocol.run(sample, mk(s_b), rate, s_b * ratio / out_el["young"])
        dt = time.perf_counter() - t
        st2.forward_times.append(dt / runs)  # the FE unit: one masked run
        st2.forward_times.extend([dt / runs] * (runs - 1))
        sc = res.scalars
        out = dict(strength=sc["uts"], apparent_modulus=sc["apparent_modulus"],
                   static_young=float(sc["static_young"]), surrogate=s_b * ratio)
        rel = st2.record("forward", dict(beam_strength=s_b), out, dt, runs=runs,
                         broken_ratio=sc["broken_ratio"], strain_at_uts=sc["strain_at_uts"])
        say(f"[strength] σ_B^f={s_b:.5g} -> UTS={sc['uts']:.5g} (surrogate {s_b * ratio:.5g})")
        last.update(out=out, xs=xs)
        if st2.converged(rel):
            st2.best = (xs, out)
            raise _Done
        return out

    xs0 = jnp.log(jnp.asarray([float(beam.strength)]))
    try:
        if method == "gradient":
            _strength_gradient(xs0, forward2, sur_val, sur_jac, st2, targets.strength,
                               max_iter, max_log_step)
        else:
            _derivative_free(xs0, forward2, st2, ("strength",), {"strength": targets.strength},
                             max_iter)
    except _Done:
        pass
    st2.stop()
    converged = st2.best is not None
    xs_fin, out_st = st2.best if converged else (last["xs"], last["out"])
    final = mk(float(np.exp(xs_fin[0])))
    achieved = dict(young=out_el["young"], poisson=out_el["poisson"], strength=out_st["strength"],
                    apparent_modulus=out_st["apparent_modulus"],
                    static_young=out_st["static_young"], surrogate_strength=out_st["surrogate"])
    proto = dict(dataclasses.asdict(protocol), strain_rate=rate)
    return CalibrationResult(beam=final, targets=targets, achieved=achieved, iterates=log,
                             cost=dict(elastic=st1.cost(), strength=st2.cost()), method=method,
                             converged=converged, strength_protocol=proto,
                             wall_time_s=time.perf_counter() - wall0)


def _descend(x, forward, jac_fn, st, keys, tgt, max_iter, max_log_step, optimizer):
    """Gradient stage 1: value → (converged?) → Jacobian → optax step, repeated."""
    if optimizer == "gauss-newton":
        opt = optax.chain(gauss_newton(), optax.clip(max_log_step))
    elif optimizer == "adam":
        opt = optax.chain(optax.adam(0.1), optax.clip(max_log_step))
    else:
        raise CalibrationError(f"unknown optimizer {optimizer!r}; choose gauss-newton or adam")
    state = opt.init(x)
    for k in range(max_iter):
        st.iterations = k + 1
        out = forward(x)  # raises _Done when within tolerance
        r = jnp.log(jnp.asarray([out[q] / tgt[q] for q in keys]))
        J, dt = _timed(jac_fn, x)
        st.gradient_times.append(dt)
        st.record("gradient", {}, {}, dt, jacobian=np.asarray(J).tolist())
        if optimizer == "gauss-newton":
            upd, state = opt.update(J.T @ r, state, x, jacobian=J, residual=r)
        else:
            upd, state = opt.update(J.T @ r, state, x)
        x = optax.apply_updates(x, upd)
    return x


def _strength_gradient(xs, forward, sur_val, sur_jac, st, target, max_iter, max_log_step):
    """Gradient stage 2: Gauss–Newton on the anchored surrogate c·σ_1(θ), c = UTS/σ_1 at
    the last masked run (1 before the first); each step is checked by a masked run."""
    opt = optax.chain(gauss_newton(), optax.clip(max_log_step))
    state, c = opt.init(xs), 1.0
    for k in range(max_iter):
        st.iterations = k + 1
        for _ in range(3):  # the surrogate is log-linear in σ_B^f: one step solves it
            (s1, t1), (J, t2) = _timed(sur_val, xs), _timed(sur_jac, xs)
            st.other.extend([t1, t2])
            r = jnp.log(c * s1 / target)[None]
            if abs(float(r[0])) < 1e-6:
                break
            upd, state = opt.update(J.T @ r, state, xs, jacobian=J, residual=r)
            xs = optax.apply_updates(xs, upd)
            st.record("surrogate-step", dict(beam_strength=float(np.exp(xs[0]))),
                      dict(surrogate=float(s1)), t1 + t2, anchor=c, jacobian=np.asarray(J).tolist())
        out = forward(xs)  # raises _Done when the masked UTS is within tolerance
        c = out["strength"] / out["surrogate"]
    return xs


def _derivative_free(x0, forward, st, keys, tgt, max_iter):
    """Baseline: secant in log space (one parameter) or Nelder–Mead (several)."""
    def resid(x):
        st.iterations += 1
        out = forward(np.asarray(x))
        return np.log(np.asarray([out[q] / tgt[q] for q in keys]))

    x0 = np.asarray(x0, float)
    if x0.size == 1:
        so.root_scalar(lambda z: float(resid(np.array([z]))[0]), x0=float(x0[0]),
                       x1=float(x0[0]) + 0.1, method="secant", maxiter=max_iter, xtol=1e-12)
    else:
        so.minimize(lambda z: float(np.sum(resid(z) ** 2)), x0, method="Nelder-Mead",
                    options=dict(maxfev=8 * max_iter, xatol=1e-8, fatol=1e-14))
