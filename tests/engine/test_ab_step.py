"""bench/ab_step.py (kernel sources through XLA in one process, alternating) still runs:
the kernel registered under its own target names steps the lattice, in 3D and in 2D, and
every figure it prints is positive."""

import importlib.util
import re
from pathlib import Path

import pytest

from jaxdem.engine import native

pytestmark = pytest.mark.native
BENCH = Path(__file__).resolve().parents[2] / "bench" / "ab_step.py"


def _main(argv, capsys):
    spec = importlib.util.spec_from_file_location("ab_step", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(argv)
    return [line for line in capsys.readouterr().out.splitlines()
            if "beam_kernel.cc" in line and not line.startswith("reproduce")]


@pytest.mark.parametrize("argv", [["--side", "6"], ["--dim", "2", "--sample", "2k"]])
def test_ab_step_runs_two_registrations(argv, capsys):
    rows = _main(argv + ["--rounds", "2", "--steps", "2",
                         "--sources", str(native.SOURCE), str(native.SOURCE)], capsys)
    assert len(rows) == 2
    for row in rows:
        best, median, ratio = (float(x) for x in re.findall(r"[0-9.]+", row.split("beam_kernel.cc", 1)[1]))
        assert 0 < best <= median and ratio > 0
