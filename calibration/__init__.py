"""Gradient-based calibration of the beam parameters (E_B, σ_B^f, λ) on macroscopic
targets (E, σ_f, ν), with a derivative-free baseline. See docs/calibration.md."""

from calibration import objectives
from calibration.beamfile import load_beam
from calibration.driver import (CalibrationError, CalibrationResult, StrengthProtocol, Targets,
                                calibrate, gauss_newton)

__all__ = ["calibrate", "load_beam", "objectives", "Targets", "StrengthProtocol",
           "CalibrationResult", "CalibrationError", "gauss_newton"]
