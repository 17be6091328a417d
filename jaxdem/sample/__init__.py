"""Samples: the reference geometry (host side) and the generators that build it."""

from jaxdem.sample.base import Sample, SampleError, bond_lengths, de_density_for, validate
from jaxdem.sample.dense import dense, dense_with_report
from jaxdem.sample.lattice import chain, cubic_lattice, fcc_lattice, triangular_lattice
from jaxdem.sample.pores import STUDY_POPULATIONS, carve_pores, carve_pores_with_report
from jaxdem.sample.replicate import bond_ratio, replicate, seam_pairs

__all__ = ["STUDY_POPULATIONS", "Sample", "SampleError", "bond_lengths", "bond_ratio",
           "carve_pores", "carve_pores_with_report", "chain", "cubic_lattice", "de_density_for", "dense",
           "dense_with_report", "fcc_lattice", "replicate", "seam_pairs", "triangular_lattice", "validate"]
