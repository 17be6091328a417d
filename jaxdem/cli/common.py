"""What every `jaxdem` subcommand shares: one-line errors, JSON output, the sample and
beam arguments. (calibration.cli uses these too, so they live apart from `app`.)"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from calibration.beamfile import load_beam
from jaxdem import defaults
from jaxdem.engine.backends import BACKENDS
from jaxdem.engine.forces import REDUCTIONS
from jaxdem.engine.state import BeamParams
from jaxdem.io import files as io


class CLIError(Exception):
    """A usage problem reported as one line."""


def _jsonable(v):
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def emit_json(obj: dict) -> None:
    print(json.dumps({k: _jsonable(v) for k, v in obj.items()}))


def sample_source(path) -> Path:
    """The absolute path of a sample argument: a file, or an embedded sample by name
    (`defaults.EMBEDDED`; none given: dense)."""
    if not path:
        return defaults.sample_path("dense")
    if path in defaults.EMBEDDED and not Path(path).exists():
        return defaults.sample_path(path)
    return Path(path).resolve()


def load_sample(path):
    """The sample of a sample argument (`sample_source`)."""
    return io.read_sample(sample_source(path))


def add_beam_args(p, strength=True, poisson=True):
    b = BeamParams()
    p.add_argument("--beam-young", type=float, default=b.young, metavar="PA",
                   help=f"beam Young's modulus E_B [Pa] (default {b.young:g}, Table 2)")
    if poisson:
        p.add_argument("--beam-poisson", type=float, default=b.poisson, metavar="NU",
                       help=f"beam Poisson ratio ν_B (default {b.poisson:g})")
    p.add_argument("--beam-radius-ratio", type=float, default=b.radius_ratio, metavar="R",
                   help=f"beam radius ratio λ = R_B/r̄ (default {b.radius_ratio:g})")
    if strength:
        p.add_argument("--beam-strength", type=float, default=b.strength, metavar="PA",
                       help=f"beam failure stress σ_B^f [Pa] (default {b.strength:g})")
    p.add_argument("--beam", metavar="CALIB.json",
                   help="beam parameters from a calibration file (`jaxdem calibrate --out`); "
                        "explicit --beam-* flags override it")


BEAM_FIELDS = ("young", "poisson", "radius_ratio", "strength")


def beam_from_args(args):
    """Beam parameters: the flags, where `--beam FILE` (a calibration result) supplies
    every value not given explicitly on the command line."""
    values = {f: getattr(args, f"beam_{f}", getattr(BeamParams(), f)) for f in BEAM_FIELDS}
    path = getattr(args, "beam", None)
    if path:
        calibrated = load_beam(path)
        argv = getattr(args, "argv", ())
        for f in BEAM_FIELDS:
            flag = "--beam-" + f.replace("_", "-")
            if not any(a == flag or a.startswith(flag + "=") for a in argv):
                values[f] = getattr(calibrated, f)
    return BeamParams(**values)


def add_engine_args(p):
    """--backend and --reduction (tensile, sweep)."""
    p.add_argument("--backend", choices=BACKENDS, default=defaults.BACKEND,
                   help="native = the compiled CPU step, jax = the JAX step (default "
                        f"{defaults.BACKEND}: native where it builds, else jax)")
    p.add_argument("--reduction", choices=REDUCTIONS, default=defaults.REDUCTION,
                   help=f"how the JAX step sums bond loads onto the DEs (default {defaults.REDUCTION})")
