"""Samples: the reference geometry (host side) and the generators that build it."""

from jaxdem.sample.base import Sample, SampleError, bond_lengths, de_density_for, validate
from jaxdem.sample.lattice import chain, triangular_lattice

__all__ = ["Sample", "SampleError", "bond_lengths", "chain", "de_density_for",
           "triangular_lattice", "validate"]
