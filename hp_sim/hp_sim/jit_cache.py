"""Compile every numba kernel of hp_sim into its on-disk cache (``python -m hp_sim.jit_cache``).

The kernels are compiled with ``cache=True``: numba keeps the machine code in the
``__pycache__`` folder beside each source file, and every later process (a test, a node, the
main job's optimisers) loads it instead of compiling (tens of seconds). The bootstrap's
``[jit]`` step runs this once per change of hp_sim's sources, after removing the old cache
files: numba checks a cached function against its own source file only, not against the
kernels it calls in other files, so a stale cache must not outlive a change of any of them.

``--clear`` removes the cache files only. Prints what it compiled and how long it took.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def cache_files() -> list[Path]:
    """numba's index and data files of this package's kernels."""
    folder = PACKAGE / "__pycache__"
    return sorted(p for p in folder.glob("*") if p.suffix in (".nbi", ".nbc")) if folder.is_dir() else []


def clear() -> int:
    files = cache_files()
    for path in files:
        path.unlink(missing_ok=True)
    return len(files)


def compile_all() -> None:
    """Call every compiled kernel once with the argument types the package passes it."""
    import numpy as np

    from .config import RoadConfig, RunConfig, StrutGeometry, SuspensionDesign, VehicleParams
    from .integrator import BatchStepper, telemetry_at
    from .metrics import evaluate_designs
    from .model import LANES, N_STATE, pack_parameters, rhs, strut_forces
    from .road import iso8608_road
    from .signals import N_METRIC

    vehicle, strut = VehicleParams(), StrutGeometry()
    run = RunConfig(duration_s=0.2, warmup_s=0.1)
    road = iso8608_road(RoadConfig(), vehicle, run).elevation_m
    design = SuspensionDesign()
    evaluate_designs([design], road, vehicle, strut, run)  # one block of lanes (an episode) and the metrics
    evaluate_designs([design] * (LANES + 1), road, vehicle, strut, run)  # blocks in parallel (a batch), a sliced window
    BatchStepper(design, vehicle, strut, run.step_s, full=True).advance(road)  # full telemetry
    p = pack_parameters(design, vehicle, strut)[0]
    telemetry_at(np.zeros((3, N_STATE)), road[:3], p, N_METRIC)
    rhs(np.zeros(N_STATE), road[0], p)
    strut_forces(np.zeros(2), np.zeros(2), design, vehicle, strut)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clear", action="store_true", help="only remove the cache files")
    args = ap.parse_args(argv)
    removed = clear()
    if args.clear:
        print(f"hp_sim.jit_cache: removed {removed} cache files")
        return 0
    t0 = time.perf_counter()
    compile_all()
    print(f"hp_sim.jit_cache: compiled into {PACKAGE / '__pycache__'} in {time.perf_counter() - t0:.0f} s "
          f"({len(cache_files())} cache files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
