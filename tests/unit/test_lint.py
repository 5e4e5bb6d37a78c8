"""The linter and the type checker, as configured in pyproject.toml, are clean on the whole tree."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from nodes_support import REPO


@pytest.mark.parametrize("tool, args", [("ruff", ["check", "."]), ("mypy", [])])
def test_the_tree_is_clean(tool: str, args: list[str]) -> None:
    exe = shutil.which(tool, path=str(REPO / "ros2_ws" / ".venv" / "bin")) or shutil.which(tool)
    if exe is None:
        pytest.fail(f"{tool} is not installed: it is pinned in ros2_ws/requirements.txt (run ros2_ws/bootstrap.sh)")
    proc = subprocess.run([exe, *args], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{tool} {' '.join(args)}:\n{proc.stdout[-6000:]}{proc.stderr[-2000:]}"
    assert sys.version_info[:2] == (3, 11)  # what pyproject.toml's target is written for
