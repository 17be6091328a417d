"""Defaults: the study's beam values (Table 2) and the embedded sample files."""

from __future__ import annotations

from pathlib import Path

from jaxdem.state import BeamParams

BEAM = BeamParams(young=2865e9, poisson=0.30, radius_ratio=0.30, strength=4e9)
DENSITY = 6060.0  # ρ of the dense material, Table 1 [kg/m³]
DATA = Path(__file__).parent / "data"


def sample_path(kind: str = "dense") -> Path:
    """Path of an embedded sample: "dense" (≈ 2300 DE random packing) or "porous"."""
    path = DATA / f"{kind}.h5"
    if not path.exists():
        raise FileNotFoundError(f"no embedded sample {kind!r} (looked for {path})")
    return path
