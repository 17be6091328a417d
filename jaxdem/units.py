"""Internal units: SI at every public boundary, O(1) numbers inside the engine.

In SI a DE's rotational inertia is ~1e-39 kg·m², below float32's normal range, and a bond
stiffness ~1e3 N/m meets masses ~1e-21 kg. The engine works in units of length r̄ (the
dense sample's mean radius), mass m̄ = ρ_DE (4/3)π r̄³ and pressure 1e11 Pa, which fixes
the time unit. The scales are plain floats (static): they depend on the sample only.
"""

from __future__ import annotations

import dataclasses
import math

PRESSURE_UNIT = 1e11  # [Pa]


@dataclasses.dataclass(frozen=True)
class Units:
    length: float  # [m]
    mass: float  # [kg]
    time: float  # [s]

    @classmethod
    def for_sample(cls, mean_radius: float, de_density: float) -> "Units":
        length = float(mean_radius)
        mass = float(de_density) * 4.0 / 3.0 * math.pi * length**3
        time = math.sqrt(mass / (PRESSURE_UNIT * length))
        return cls(length=length, mass=mass, time=time)

    @property
    def velocity(self) -> float:
        return self.length / self.time

    @property
    def force(self) -> float:
        return self.mass * self.length / self.time**2

    @property
    def pressure(self) -> float:
        return self.force / self.length**2

    @property
    def energy(self) -> float:
        return self.force * self.length

    @property
    def density(self) -> float:
        return self.mass / self.length**3
