"""Instruction budgets (benchmarks/instructions.py, table benchmarks/instructions.md): the
callgrind count of every runtime step and bundle of the bundled planar robots may not grow
by more than 10 % over the committed table. Counts are deterministic, unlike timings, so
this is asserted here; timings stay in benchmarks/."""
import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("instructions", ROOT / "benchmarks" / "instructions.py")
instructions = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(instructions)


def test_compare_flags_growth_beyond_ten_percent_and_missing_rows():
    table = {("r", "a"): 1000, ("r", "b"): 1000, ("r", "gone"): 5}
    assert instructions.compare({("r", "a"): 1100, ("r", "b"): 900, ("r", "gone"): 5}, table) == []
    bad = instructions.compare({("r", "a"): 1101, ("r", "b"): 1000, ("r", "new"): 1}, table)
    assert len(bad) == 3
    assert "r / a: 1101" in bad[0] and "+10.1%" in bad[0]
    assert "not in instructions.md" in bad[1] and "not measured" in bad[2]


def test_table_parses_and_covers_every_robot():
    table, cc_id = instructions.read_table()
    assert cc_id
    for robot in instructions.ROBOTS:
        kinds = {k for (r, k) in table if r == robot}
        assert {"modified-tip full", "rigid inverse", "plant + PD loop", "inner-outer full",
                "SDRE solve", "model bundle"} <= kinds, robot


@pytest.mark.skipif(shutil.which("valgrind") is None,
                    reason="valgrind not installed (.ci/run installs it)")
def test_instruction_counts_within_budget():
    from modelgen.native.build import compiler
    table, cc_id = instructions.read_table()
    here = instructions.compiler_id(compiler())
    if here != cc_id:
        pytest.skip(f"the budgets were counted with `{cc_id}`, this compiler is `{here}`: "
                    "re-count with `python3 benchmarks/instructions.py --update`")
    measured = instructions.measure()
    bad = instructions.compare(measured, table)
    assert not bad, "\n".join(bad)
