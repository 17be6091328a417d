"""Time step: the critical Δt_c of eq. 8 and the refusal of unstable fractions.

Δt_c = min( sqrt(min m / max(E A/L0)), sqrt(min m / max(12 E I/L0³)),
            sqrt(min J / max(4 E I/L0)) )   (docs/model.md §4), Δt = c · Δt_c.
Eq. 8 is only an estimate (for a triangular lattice at λ = 0.3 the true limit is
≈ 0.8 Δt_c), so a fraction is checked against the exact explicit limit 2/ω_max of the
linearised lattice as well, and refused (with both numbers) beyond 0.95 of it: at
finite amplitude the lattice went unstable 2 % below 2/ω_max.
"""

from __future__ import annotations

import numpy as np

from jaxdem import defaults
from jaxdem.engine.beam import section
from jaxdem.sample.base import Sample, bond_lengths, fingerprint
from jaxdem.statics.linear import max_frequency

LIMIT_MARGIN = defaults.LIMIT_MARGIN  # finite-amplitude motion went unstable 2 % below 2/ω_max


class TimeStepError(ValueError):
    """A time step beyond the stability limit."""


def critical_dt(sample: Sample, young: float, radius_ratio: float, de_density: float) -> float:
    """Δt_c of eq. 8 [s]."""
    _, A, I = (float(x) for x in section(radius_ratio, sample.mean_radius))
    L0 = bond_lengths(sample)
    m = de_density * sample.de_volume
    J = defaults.INERTIA_FACTOR * m * sample.radius**2
    return float(min(np.sqrt(m.min() / np.max(young * A / L0)),
                     np.sqrt(m.min() / np.max(12 * young * I / L0**3)),
                     np.sqrt(J.min() / np.max(4 * young * I / L0))))


def check_fraction(fraction: float) -> float:
    if not np.isfinite(fraction) or fraction <= 0:
        raise TimeStepError(f"dt fraction must be positive, got {fraction!r}")
    if fraction >= 1.0:
        raise TimeStepError(f"dt fraction {fraction:g} is >= 1: the time step would exceed the "
                            "critical time step Δt_c (eq. 8); use a fraction below 1 (default 0.15)")
    return float(fraction)


_OMEGA_CACHE: dict = {}


def stability_limit(sample: Sample, young: float, radius_ratio: float, de_density: float,
                    poisson: float = defaults.BEAM_POISSON) -> float:
    """Exact explicit limit 2/ω_max [s] of the linearised free lattice (cached: ω_max
    scales as sqrt(E_B/ρ_DE) for a given geometry, λ and ν_B)."""
    key = (fingerprint(sample), float(radius_ratio), float(poisson))
    if key not in _OMEGA_CACHE:
        _OMEGA_CACHE[key] = max_frequency(sample, 1.0, radius_ratio, 1.0, poisson)
    return 2.0 / (_OMEGA_CACHE[key] * np.sqrt(young / de_density))


def time_step(sample: Sample, young: float, radius_ratio: float, de_density: float,
              fraction: float = defaults.DT_FRACTION,
              poisson: float = defaults.BEAM_POISSON) -> tuple[float, float]:
    """(Δt, Δt_c) [s] for `fraction` of Δt_c; refuses fractions beyond the stability limit."""
    check_fraction(fraction)
    dtc = critical_dt(sample, young, radius_ratio, de_density)
    dt = fraction * dtc
    limit = stability_limit(sample, young, radius_ratio, de_density, poisson)
    if dt >= LIMIT_MARGIN * limit:
        raise TimeStepError(
            f"time step Δt = {dt:.4g} s ({fraction:g} Δt_c, Δt_c = {dtc:.4g} s) exceeds the "
            f"stability limit: {LIMIT_MARGIN:g} × 2/ω_max = {LIMIT_MARGIN * limit:.4g} s "
            f"({LIMIT_MARGIN * limit / dtc:.3g} Δt_c) for this sample")
    return dt, dtc
