"""The `jaxdem` command line (`main`), its shared arguments (`common`) and subcommands."""

from jaxdem.cli.main import main

__all__ = ["main"]
