"""`python -m jaxdem.cli`: the `jaxdem` command."""

import sys

from jaxdem.cli.app import main

sys.exit(main())
