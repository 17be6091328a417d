"""The dimension seam: everything that knows whether a sample is 2D or 3D.

Each dimension is a module with the same functions (`jaxdem.dims.two`, `jaxdem.dims.three`): the
rotation's representation and its drift, the bond law (loads, energy, the moments the
failure criterion reads), the DOF layout of the static solver, the mass of each DOF.
Engine, statics, protocols and analysis call through `of(dim)` and never test the
dimension themselves.
"""

from __future__ import annotations

from types import ModuleType

from jaxdem.dims import three, two

DIMS: dict[int, ModuleType] = {2: two, 3: three}


def of(dim: int) -> ModuleType:
    """The module implementing dimension `dim`; a clear error for one not implemented."""
    try:
        return DIMS[int(dim)]
    except (KeyError, TypeError, ValueError):
        have = ", ".join(f"{d}D" for d in DIMS)
        raise NotImplementedError(
            f"{dim}D samples are not supported yet (this version implements {have})") from None
