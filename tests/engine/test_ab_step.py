"""bench/ab_step.py (kernel sources through XLA in one process, alternating) still runs,
and each source runs its own kernel: the same source twice gives the same outputs bit for
bit, a copy whose groups all take the exact law (no series path) differs at round-off —
not by zero, which is what jit's reuse of the first source's trace once gave."""

import importlib.util
import re
from pathlib import Path

import pytest

from jaxdem.engine import native

pytestmark = pytest.mark.native
BENCH = Path(__file__).resolve().parents[2] / "bench" / "ab_step.py"


def _rows(argv, capsys):
    spec = importlib.util.spec_from_file_location("ab_step", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(argv + ["--rounds", "2", "--steps", "2"])
    rows = [line for line in capsys.readouterr().out.splitlines()
            if ".cc " in line and not line.startswith("reproduce")]
    out = []
    for row in rows:
        best, median, ratio, diff = (float(x) for x in re.findall(r"[0-9.]+(?:e[-+][0-9]+)?",
                                                                  row.split(".cc", 1)[1]))
        assert 0 < best <= median and ratio > 0
        out.append(diff)
    return out


def test_each_source_runs_its_own_kernel(tmp_path, capsys):
    exact = tmp_path / "exact_law.cc"
    src = native.SOURCE.read_text()
    assert "constexpr double kSmallRot = 1e-2;" in src
    exact.write_text(src.replace("constexpr double kSmallRot = 1e-2;", "constexpr double kSmallRot = 0.0;"))
    diffs = _rows(["--side", "6", "--sources", str(native.SOURCE), str(native.SOURCE), str(exact)], capsys)
    assert diffs[0] == 0.0 and diffs[1] == 0.0
    assert 0.0 < diffs[2] < 1e-12


def test_ab_step_runs_in_2d(capsys):
    assert _rows(["--dim", "2", "--sample", "2k", "--sources", str(native.SOURCE), str(native.SOURCE)],
                 capsys) == [0.0, 0.0]
