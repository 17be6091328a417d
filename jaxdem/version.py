"""The package version (one place; recorded in every file jaxdem writes)."""

__version__ = "0.1.0"
