"""Figures: samples (`sample`) and runs and sweeps (`run`)."""
