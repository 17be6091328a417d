"""Linear statics of the lattice (`linear`) and the time-step limits (`stability`)."""

from jaxdem.statics.linear import (element_dofs, local_stiffness, max_frequency, rigid_pins, solve,
                                  stiffness)

__all__ = ["element_dofs", "local_stiffness", "max_frequency", "rigid_pins", "solve", "stiffness"]
