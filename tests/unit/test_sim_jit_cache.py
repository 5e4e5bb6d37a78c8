"""The JIT cache that the bootstrap's ``[jit]`` step fills (``python -m hp_sim.jit_cache``): every
kernel a run reaches is in it, so no process of the suite (or a user's first job) compiles one;
``--clear`` removes numba's files and nothing else."""

from __future__ import annotations

from pathlib import Path

import pytest

from hp_sim import jit_cache


def _snapshot() -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in jit_cache.cache_files()}


def test_the_bootstrap_compiled_every_kernel_a_run_reaches() -> None:
    before = _snapshot()
    index = {n for n in before if n.endswith(".nbi")}
    assert {n.split("-")[0] for n in index} >= {"integrator._advance_batch", "integrator._telemetry_at", "model.rhs",
                                                "model.evaluate", "metrics._moments", "road._ou_recursion"}, sorted(index)
    assert all(any(d.startswith(n.removesuffix(".nbi")) and d.endswith(".nbc") for d in before) for n in index)
    jit_cache.compile_all()  # loads every kernel from the cache: nothing compiled, nothing written
    assert _snapshot() == before


def test_clear_removes_numbas_files_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    for name in ("model.rhs-406.py311.nbi", "model.rhs-406.py311.1.nbc", "model.cpython-311.pyc"):
        (cache / name).write_bytes(b"")
    monkeypatch.setattr(jit_cache, "PACKAGE", tmp_path)
    assert [p.name for p in jit_cache.cache_files()] == ["model.rhs-406.py311.1.nbc", "model.rhs-406.py311.nbi"]
    assert jit_cache.main(["--clear"]) == 0
    assert capsys.readouterr().out == "hp_sim.jit_cache: removed 2 cache files\n"
    assert sorted(p.name for p in cache.iterdir()) == ["model.cpython-311.pyc"] and jit_cache.cache_files() == []
    monkeypatch.setattr(jit_cache, "PACKAGE", tmp_path / "elsewhere")
    assert jit_cache.cache_files() == [] and jit_cache.clear() == 0  # no cache folder at all


def test_the_cache_holds_both_run_paths() -> None:
    """One block of lanes (an episode, a live run) and several in parallel (every optimiser's
    batch), the metrics over a contiguous and over a sliced window: what compile_all reaches,
    in a process of its own (this one may have loaded them for other tests)."""
    import subprocess
    import sys

    code = ("from hp_sim import jit_cache, integrator, metrics; jit_cache.compile_all(); "
            "print(len(integrator._advance_block.signatures), len(integrator._advance_batch.signatures), "
            "sorted({s[0].layout for s in metrics._moments.signatures}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300).stdout
    assert out.split() == ["1", "1", "['A',", "'C']"], out
