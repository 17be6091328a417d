"""The `jaxdem` command line (`app.main`), its shared arguments (`common`) and subcommands."""

from jaxdem.cli.app import main

__all__ = ["main"]
