"""The suite's own scheduling (tests/conftest.py): under ``-n 2 --dist worksteal`` the modules
with slow tests start first, longest first, each module's tests together and in their order."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nodes_support import REPO

CONFTEST = REPO / "tests" / "conftest.py"


def _suite_conftest() -> Any:
    """tests/conftest.py as a module of its own (pytest holds it under the name "conftest")."""
    spec = importlib.util.spec_from_file_location("hp_twin_suite_conftest", CONFTEST)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # (its dataclasses look their module up there)
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


@dataclass
class _Mark:
    kwargs: dict[str, float] = field(default_factory=dict)


@dataclass
class _Item:
    path: Path
    name: str
    slow_s: float | None = None

    def get_closest_marker(self, name: str) -> _Mark | None:
        return _Mark({"seconds": self.slow_s}) if name == "slow" and self.slow_s is not None else None


def test_slow_modules_lead_the_shares_longest_first_and_keep_their_tests_together() -> None:
    items = [_Item(Path(f"{m}.py"), f"{m}{i}", s if i == 1 else None)
             for m, s in (("a", None), ("b", 5.0), ("c", None), ("d", 30.0), ("e", 20.0), ("f", None)) for i in range(3)]
    _suite_conftest()._longest_first(items, 2)
    names = [i.name for i in items]
    # shares of 9: d (30 s) leads the first, then e (20 s) and b (5 s) the second, each whole and in order
    assert names[:9] == ["d0", "d1", "d2", "a0", "a1", "a2", "c0", "c1", "c2"], names
    assert names[9:] == ["e0", "e1", "e2", "b0", "b1", "b2", "f0", "f1", "f2"], names
    unchanged = [_Item(Path("a.py"), "a0"), _Item(Path("b.py"), "b0")]
    _suite_conftest()._longest_first(unchanged, 2)
    assert [i.name for i in unchanged] == ["a0", "b0"], "no slow test: the collection order"


def test_under_xdist_each_worker_starts_with_a_slow_module(tmp_path: Path) -> None:
    """The hook runs in the workers (they collect what the controller schedules), where xdist
    has set the dist and numprocesses options to "no" and None."""
    (tmp_path / "conftest.py").write_text(textwrap.dedent(f"""
        import importlib.util, sys
        spec = importlib.util.spec_from_file_location("hp_twin_suite_conftest", {str(CONFTEST)!r})
        suite = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(suite)
        pytest_collection_modifyitems = suite.pytest_collection_modifyitems

        def pytest_configure(config):
            config.addinivalue_line("markers", "slow(seconds): long")
        """))
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    for name, slow_s in (("a_fast", None), ("b_fast", None), ("c_slow", 5), ("d_fast", None), ("e_slower", 9)):
        mark = f"@pytest.mark.slow(seconds={slow_s})\n" if slow_s else ""
        (tmp_path / f"test_{name}.py").write_text("import pytest\n\n" + "".join(
            f"{mark if i == 3 else ''}def test_{i}():\n    pass\n\n" for i in range(4)))
    proc = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--dist", "worksteal", "-v", "-p", "no:cacheprovider",
                           str(tmp_path)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    runs: dict[str, list[str]] = {}
    for worker, test in re.findall(r"^\[(gw\d)\] \[\s*\d+%\] PASSED \S*?(test_\w+\.py::test_\d)", proc.stdout, re.M):
        runs.setdefault(worker, []).append(test)
    assert sum(map(len, runs.values())) == 20, proc.stdout[-3000:]
    # (in collection order the slow modules would come third and last)
    assert sorted(tests[0] for tests in runs.values()) == ["test_c_slow.py::test_0", "test_e_slower.py::test_0"], runs
