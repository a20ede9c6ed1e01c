"""The size limits of ``tools/check_size.py`` hold on the tree, and the check finds a breach."""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "tools" / "check_size.py"


@pytest.mark.slow
def test_no_module_or_function_is_over_its_limit() -> None:
    run = subprocess.run(
        [sys.executable, str(CHECK), "--json"], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert json.loads(run.stdout) == []


def test_the_check_finds_an_oversized_module_and_function(tmp_path: Path) -> None:
    check = runpy.run_path(str(CHECK))
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    doc = '    """' + "\n".join(["a docstring line"] * 30) + '"""'
    src = tmp_path / "dg_env" / "big.py"
    src.parent.mkdir()
    src.write_text(
        f"def long():\n{doc}\n{body}\n\n\ndef short():\n{doc}\n    return 1\n" + "#\n" * 300
    )
    found = {(f.kind, f.name, f.lines) for f in check["check_file"](src, tmp_path)}
    # the module: 446 lines; the function long: def + 81 lines of code (its 30 docstring lines
    # not counted); short: 2 lines of code
    assert found == {("module", "dg_env.big", 446), ("function", "long", 82)}
