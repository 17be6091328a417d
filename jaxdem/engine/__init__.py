"""The engine: state pytrees, the bond pass, the pure velocity-Verlet step and its
compiled sibling, the chunk driver, batches and the bond-sharded runner. It knows no
experiment (a `Boundary` says what is prescribed and recorded) and no dimension (the
law and the rotations come from `jaxdem.dims`). The pure step is `jaxdem.engine.step.step`
(not re-exported here: the name would hide its module)."""

from jaxdem.engine.backends import BACKENDS, resolve
from jaxdem.engine.beam import Coef, coefficients, equivalent_stress, section
from jaxdem.engine.boundary import Boundary
from jaxdem.engine.driver import Config, NonFiniteError, Trajectory, chunk, initial_state, simulate
from jaxdem.engine.state import BeamParams, Geometry, Params, State, make_geometry, rest_state

__all__ = ["BACKENDS", "BeamParams", "Boundary", "Coef", "Config", "Geometry", "NonFiniteError",
           "Params", "State", "Trajectory", "chunk", "coefficients", "equivalent_stress",
           "initial_state", "make_geometry", "resolve", "rest_state", "section", "simulate"]
