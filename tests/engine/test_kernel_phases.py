"""bench/kernel_phases.py (the 3D kernel's phases timed outside XLA) still builds against
the kernel and runs: two runs of the same build give the same loads bit for bit (the pool
pass does not depend on timing), and the pass breaks bonds at a low strength."""

import importlib.util
import re
from pathlib import Path

import pytest

from jaxdem.engine import native

pytestmark = pytest.mark.native
BENCH = Path(__file__).resolve().parents[2] / "bench" / "kernel_phases.py"


def test_kernel_phases_runs_and_builds_agree(capsys):
    spec = importlib.util.spec_from_file_location("kernel_phases", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--side", "6", "--pairs", "1", "--reps", "1", "--strength", "3e-4",
              "--sources", str(native.SOURCE), str(native.SOURCE)])
    rows = [line for line in capsys.readouterr().out.splitlines()
            if "beam_kernel.cc" in line and not line.startswith("reproduce")]
    assert len(rows) == 2
    for row in rows:
        *times, broken, diff = re.findall(r"[0-9.]+(?:e[-+][0-9]+)?", row.split("beam_kernel.cc", 1)[1])
        assert all(float(t) > 0 for t in times)
        assert 0 < int(broken) < 540  # 6³ lattice: 540 bonds, some of them break
        assert float(diff) == 0.0 and "masks differ" not in row
