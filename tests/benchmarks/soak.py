"""Soak runs: many main jobs (or many runs of the process-level tests) in a row, and what
they lost.

``jobs``: N tiny main jobs one after the other (the optimiser keeps both cores busy while
the recorder records); per job the exit code and wall time, and per topic what the
publishers reported sending against what the bag holds (from the recorder's account in the
bag, checked against the bag's own message counts). Optionally one default-size job too.

``tests``: N consecutive runs of the process-level tests (``tests/process``); prints each
run's result and the tests that failed.

    ros2_ws/hp-twin exec python tests/benchmarks/soak.py jobs --runs 20 [--default]
    ros2_ws/hp-twin exec python tests/benchmarks/soak.py tests --runs 20

Exit code 0 only when every job exited 0 with nothing lost (or every test run passed).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
TINY = ["--population-size", "6", "--generations", "3", "--duration-s", "4", "--robustness-seeds", "0"]


def run_job(out: Path, args: list[str]) -> dict:
    from hp_bag.accounting import read_summary
    from hp_bag.reader import BagReader

    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # each job leases a free domain of its own
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "hp_bringup.main_job", "--out", str(out), *args], env=env,
                          capture_output=True, text=True, timeout=3600)
    wall = time.monotonic() - t0
    row: dict[str, Any] = {"code": proc.returncode, "wall_s": wall, "topics": {}, "tail": (proc.stdout + proc.stderr)[-1500:]}
    bag = out / "bag"
    if (bag / "metadata.yaml").is_file():
        with BagReader(bag) as reader:
            summary = read_summary(reader.custom_data)
            counts = {t: i.message_count for t, i in reader.topics.items()}
        for topic, a in summary.items():
            row["topics"][topic] = (a.published, a.recorded, counts.get(topic, 0), a.lost, a.before_subscription)
    return row


def soak_jobs(runs: int, default: bool, keep: Path) -> int:
    bad = 0
    totals: dict[str, list[int]] = {}
    with tempfile.TemporaryDirectory(prefix="soak_") as tmp:
        plan = [("tiny", TINY)] * runs + ([("default", [])] if default else [])
        for k, (kind, args) in enumerate(plan, start=1):
            row = run_job(Path(tmp) / f"job{k}", args)
            lost = {t: v[3] for t, v in row["topics"].items() if v[3]}
            early = {t: v[4] for t, v in row["topics"].items() if v[4]}
            mismatch = {t: v for t, v in row["topics"].items() if v[1] != v[2] or v[0] is None or v[0] != v[1]}
            ok = row["code"] == 0 and not lost and not early and not mismatch and row["topics"]
            bad += not ok
            print(f"job {k:2d} ({kind}): exit {row['code']}, {row['wall_s']:.0f} s, "
                  f"{sum(v[2] for v in row['topics'].values())} messages on {len(row['topics'])} topics, "
                  + ("nothing lost" if ok else f"LOST {lost} early {early} mismatch {mismatch}"), flush=True)
            if not ok:
                print(row["tail"], flush=True)
                kept = keep / f"job{k}"
                shutil.copytree(Path(tmp) / f"job{k}", kept, dirs_exist_ok=True)
                print(f"  (its run folder, logs included: {kept})", flush=True)
            for topic, v in row["topics"].items():
                acc = totals.setdefault(topic, [0, 0])
                acc[0] += v[0] or 0
                acc[1] += v[2]
    print("\nper topic over all jobs: published (as the publishers reported) / in the bags")
    for topic, (published, recorded) in sorted(totals.items()):
        print(f"  {topic:32s} {published:9d} / {recorded:9d}" + ("" if published == recorded else "   <- MISSING"))
    print(f"{len(plan) - bad} of {len(plan)} jobs exited 0 with nothing lost")
    return 0 if bad == 0 else 1


def soak_tests(runs: int) -> int:
    failed_runs = 0
    for k in range(1, runs + 1):
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/process"],
                              cwd=REPO, capture_output=True, text=True, timeout=3600)
        summary = (proc.stdout.strip().splitlines() or ["(no output)"])[-1]
        failures = re.findall(r"^FAILED (\S+)", proc.stdout, re.M)
        failed_runs += proc.returncode != 0
        print(f"run {k:2d}: exit {proc.returncode}, {time.monotonic() - t0:.0f} s: {summary}"
              + (f"; failed: {', '.join(failures)}" if failures else ""), flush=True)
        if proc.returncode != 0:  # what failed and why, kept
            kept = Path(tempfile.mkdtemp(prefix=f"soak-run{k:02d}-")) / "pytest.log"
            kept.write_text(proc.stdout + proc.stderr)
            for line in re.findall(r"^E .*$", proc.stdout, re.M)[:20]:
                print(f"  {line}", flush=True)
            print(f"  (the run's whole output: {kept})", flush=True)
    print(f"{runs - failed_runs} of {runs} runs of tests/process passed")
    return 0 if failed_runs == 0 else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    jobs = sub.add_parser("jobs", help="tiny main jobs in a row")
    jobs.add_argument("--runs", type=int, default=20)
    jobs.add_argument("--default", action="store_true", help="and one main job on its built-in defaults")
    jobs.add_argument("--keep", type=Path, default=Path(tempfile.gettempdir()) / "hp-soak-failed",
                      help="where the run folders of failed jobs are kept")
    tests = sub.add_parser("tests", help="the process-level tests in a row")
    tests.add_argument("--runs", type=int, default=20)
    args = ap.parse_args()
    return soak_jobs(args.runs, args.default, args.keep) if args.what == "jobs" else soak_tests(args.runs)


if __name__ == "__main__":
    sys.exit(main())
