"""Reproducible comparison study: several algorithms x several seeds on one problem.

A *problem* is any object with

* ``bounds``: (D, 2) array of [lower, upper] in SI units,
* ``names``: tuple of D variable names,
* ``evaluate(X)``: fitness (n,) of a batch X (n, D) (minimised),
* optionally ``describe(x) -> dict`` (presentation of a design, e.g. MPa / L / mm),
* optionally ``name`` (used in reports).

:func:`run_study` runs every algorithm with every seed, with ``pop_size`` and
``iterations`` generations after the initial population, i.e.
``budget = pop_size * (iterations + 1)`` evaluations per run (20, 50 -> 1020).
Seed s gives every algorithm ``np.random.default_rng(s)``, so for one seed all
algorithms start from the same initial population.

Writers: :func:`write_summary_json`, :func:`write_convergence_png`,
:func:`write_markdown` (all three: :func:`write_report`).

Convergence generation of a run: the first generation g (0 = initial population)
whose best-so-far fitness f_g satisfies f_g - f_final <= 1e-6 * |f_final|, f_final
being the run's final best. (f_final = 0 requires f_g = 0; a run whose final best
is not finite has no convergence generation.)

Command line::

    python -m hp_optimizer.study --seeds 10 --out runs/study-suspension   # the paper's problem
    python -m hp_optimizer.study --problem ackley --seeds 10 --out runs/study-ackley
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from .base import Optimizer, OptimizeResult, OptimizerInputError, validate_bounds
from .optimize import PAPER_ALGORITHMS, Progress, get_algorithm, run
from .testfunctions import TEST_FUNCTIONS

__all__ = [
    "Problem",
    "StudyProgress",
    "StudyResult",
    "CONVERGENCE_REL_TOL",
    "convergence_generation",
    "run_study",
    "summarize",
    "write_summary_json",
    "write_convergence_png",
    "write_markdown",
    "write_report",
    "print_progress",
    "PROBLEM_CHOICES",
    "build_problem",
    "main",
]

CONVERGENCE_REL_TOL = 1e-6
DEFAULT_ALGORITHMS = PAPER_ALGORITHMS


@runtime_checkable
class Problem(Protocol):
    """What :func:`run_study` needs from a problem (``describe``/``name`` optional)."""

    @property
    def bounds(self) -> np.ndarray: ...

    @property
    def names(self) -> tuple[str, ...]: ...

    def evaluate(self, X: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class StudyProgress:
    """Progress record passed to the ``progress`` callable after every generation."""

    algorithm: str
    seed: int
    generation: int
    iterations: int
    evaluations: int
    budget: int
    f_best: float


@dataclass(frozen=True, eq=False)
class StudyResult:
    """All runs of a study.

    Attributes:
        problem: problem name.
        names: variable names.
        bounds: (D, 2) bounds in SI units.
        algorithms: algorithm names, in run order.
        seeds: seeds, in run order.
        pop_size, iterations, budget: the run configuration (budget per run).
        params: per algorithm, the algorithm parameters used.
        runs: per algorithm, one OptimizeResult per seed (same order as ``seeds``).
        seconds: per algorithm, wall time of each run [s].
        designs: per algorithm, the presentation (``problem.describe`` or
            name -> value) of the best design over all seeds.
    """

    problem: str
    names: tuple[str, ...]
    bounds: np.ndarray
    algorithms: tuple[str, ...]
    seeds: tuple[int, ...]
    pop_size: int
    iterations: int
    budget: int
    params: Mapping[str, Mapping[str, Any]]
    runs: Mapping[str, tuple[OptimizeResult, ...]]
    seconds: Mapping[str, tuple[float, ...]]
    designs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def final_best(self, algorithm: str) -> np.ndarray:
        """(n_seeds,) final best fitness of each run of ``algorithm``."""
        return np.array([r.f_best for r in self.runs[algorithm]])

    def best_run(self, algorithm: str) -> tuple[int, OptimizeResult]:
        """(seed, result) of the run with the lowest final fitness (first on a tie)."""
        k = int(np.argmin(self.final_best(algorithm)))
        return self.seeds[k], self.runs[algorithm][k]

    def curves(self, algorithm: str) -> np.ndarray:
        """(n_seeds, iterations + 1) best-so-far fitness per generation."""
        return np.array([r.history.best_fitness for r in self.runs[algorithm]])


def convergence_generation(best_so_far: ArrayLike, rel_tol: float = CONVERGENCE_REL_TOL) -> int | None:
    """First generation whose best-so-far is within ``rel_tol`` (relative) of the final best."""
    b = np.asarray(best_so_far, dtype=float)
    if b.size == 0 or not math.isfinite(b[-1]):
        return None
    final = b[-1]
    ok = np.flatnonzero(b - final <= rel_tol * abs(final))
    return int(ok[0])


def _seed_list(seeds: Iterable[int]) -> tuple[int, ...]:
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise OptimizerInputError(f"seeds: each seed must be an integer >= 0, got {s!r}")
        out.append(int(s))
    if not out:
        raise OptimizerInputError("seeds: at least one seed is required")
    return tuple(out)


def _presentation(problem: Any, x: np.ndarray) -> dict[str, Any]:
    describe = getattr(problem, "describe", None)
    if callable(describe):
        return dict(describe(np.array(x)))
    return {n: float(v) for n, v in zip(problem.names, x)}


def run_study(
    problem: Problem,
    algorithms: Sequence[str | type[Optimizer]] = DEFAULT_ALGORITHMS,
    seeds: Iterable[int] = range(10),
    pop_size: int = 20,
    iterations: int = 50,
    progress: Callable[[StudyProgress], Any] | None = None,
    algo_params: Mapping[str, Mapping[str, Any]] | None = None,
) -> StudyResult:
    """Run every algorithm with every seed on ``problem``; see the module docstring.

    ``algo_params`` maps an algorithm name to its parameters (e.g.
    ``{'koa': {'variant': 'paper'}}``). ``progress`` receives a
    :class:`StudyProgress` after every generation of every run.
    """
    for attr in ("bounds", "names", "evaluate"):
        if not hasattr(problem, attr):
            raise OptimizerInputError(f"problem: missing attribute {attr!r} (needs bounds, names, evaluate)")
    bounds = validate_bounds(problem.bounds)
    names = tuple(problem.names)
    if len(names) != bounds.shape[0]:
        raise OptimizerInputError(f"problem.names: {len(names)} names for {bounds.shape[0]} variables")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 0:
        raise OptimizerInputError(f"iterations: must be an integer >= 0, got {iterations!r}")
    seed_t = _seed_list(seeds)
    classes = [get_algorithm(a) for a in algorithms]
    if not classes:
        raise OptimizerInputError("algorithms: at least one algorithm is required")
    algo_names = tuple(c.name for c in classes)
    if len(set(algo_names)) != len(algo_names):
        raise OptimizerInputError(f"algorithms: duplicates in {algo_names}")
    params_in = dict(algo_params or {})
    unknown = sorted(set(params_in) - set(algo_names))
    if unknown:
        raise OptimizerInputError(f"algo_params: {unknown} are not among the algorithms {algo_names}")
    budget = int(pop_size) * (int(iterations) + 1)

    runs: dict[str, tuple[OptimizeResult, ...]] = {}
    seconds: dict[str, tuple[float, ...]] = {}
    params_used: dict[str, dict[str, Any]] = {}
    designs: dict[str, dict[str, Any]] = {}
    for cls in classes:
        results, times = [], []
        kw = dict(params_in.get(cls.name, {}))
        for seed in seed_t:
            opt = cls(bounds, pop_size=pop_size, rng=np.random.default_rng(seed), budget=budget, **kw)
            params_used[cls.name] = _jsonable(dataclasses.asdict(opt.params))
            cb = None
            if progress is not None:
                def cb(p: Progress, _seed: int = seed) -> None:
                    progress(StudyProgress(p.algorithm, _seed, p.generation, int(iterations), p.evaluations,
                                           p.budget, p.f_best))
            t0 = time.perf_counter()
            results.append(run(opt, problem.evaluate, cb))
            times.append(time.perf_counter() - t0)
        runs[cls.name] = tuple(results)
        seconds[cls.name] = tuple(times)
        best = results[int(np.argmin([r.f_best for r in results]))]
        designs[cls.name] = _presentation(problem, best.x_best)
    return StudyResult(
        problem=str(getattr(problem, "name", type(problem).__name__)),
        names=names,
        bounds=bounds,
        algorithms=algo_names,
        seeds=seed_t,
        pop_size=int(pop_size),
        iterations=int(iterations),
        budget=budget,
        params=params_used,
        runs=runs,
        seconds=seconds,
        designs=designs,
    )


# ---------------------------------------------------------------------------
# summary and writers
# ---------------------------------------------------------------------------


def _num(v: Any) -> float | None:
    """JSON-safe float: non-finite -> None."""
    v = float(v)
    return v if math.isfinite(v) else None


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return _num(v)
    return v


def summarize(study: StudyResult) -> dict[str, Any]:
    """JSON-ready summary: per algorithm mean ± sd (sample, ddof=1), median, best,
    worst final fitness, convergence generation per run, best design, timing."""
    out: dict[str, Any] = {
        "problem": study.problem,
        "variables": list(study.names),
        "bounds": study.bounds.tolist(),
        "pop_size": study.pop_size,
        "iterations": study.iterations,
        "budget_per_run": study.budget,
        "seeds": list(study.seeds),
        "convergence_rule": (
            "first generation g (0 = initial population) whose best-so-far f_g satisfies "
            f"f_g - f_final <= {CONVERGENCE_REL_TOL:g} * |f_final|"
        ),
        "sd": "sample standard deviation over seeds (ddof=1; 0 for one seed)",
        "algorithms": {},
    }
    for a in study.algorithms:
        f = study.final_best(a)
        finite = f[np.isfinite(f)]
        conv = [convergence_generation(r.history.best_fitness) for r in study.runs[a]]
        conv_ok = [c for c in conv if c is not None]
        seed, best = study.best_run(a)
        out["algorithms"][a] = {
            "params": _jsonable(study.params.get(a, {})),
            "n_runs": int(f.size),
            "n_finite": int(finite.size),
            "mean": _num(finite.mean()) if finite.size else None,
            "sd": _num(finite.std(ddof=1)) if finite.size > 1 else (0.0 if finite.size else None),
            "median": _num(np.median(finite)) if finite.size else None,
            "best": _num(f.min()),
            "worst": _num(f.max()),
            "final_best_per_seed": [_num(v) for v in f],
            "convergence_generation_per_seed": conv,
            "convergence_generation_mean": float(np.mean(conv_ok)) if conv_ok else None,
            "best_seed": seed,
            "best_x": [_num(v) for v in best.x_best],
            "best_design": _jsonable(dict(study.designs.get(a, {}))),
            "seconds_per_run_mean": float(np.mean(study.seconds[a])),
            "best_so_far_per_seed": [[_num(v) for v in c] for c in study.curves(a)],
        }
    return out


def write_summary_json(study: StudyResult, path: str | Path) -> Path:
    """Write :func:`summarize` as strict JSON (non-finite numbers as null)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(summarize(study), indent=2, allow_nan=False) + "\n")
    return p


def plot_convergence(curves: Mapping[str, np.ndarray], path: str | Path, title: str,
                     ylabel: str = "best-so-far fitness", log_y: bool | None = None) -> Path:
    """Convergence curves of several algorithms as a PNG: per algorithm the mean
    best-so-far (rows = seeds, columns = generations) and, over several seeds, a shaded
    min..max band. ``log_y`` None -> log scale when every value is positive and they span
    more than two decades."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7.0, 4.5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    arrays = {name: np.atleast_2d(np.asarray(c, dtype=float)) for name, c in curves.items()}
    allv = np.concatenate([c.ravel() for c in arrays.values()]) if arrays else np.empty(0)
    allv = allv[np.isfinite(allv)]
    if log_y is None:
        log_y = bool(allv.size and allv.min() > 0 and allv.max() / allv.min() > 100)
    for name, c in arrays.items():
        c = np.where(np.isfinite(c), c, np.nan)
        g = np.arange(c.shape[1])
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(c, axis=0) if np.isfinite(c).any() else np.full(g.size, np.nan)
        label = f"{name.upper()} (mean of {c.shape[0]})" if c.shape[0] > 1 else name.upper()
        (line,) = ax.plot(g, mean, label=label, lw=1.8)
        if c.shape[0] > 1:
            ax.fill_between(g, np.nanmin(c, axis=0), np.nanmax(c, axis=0), color=line.get_color(), alpha=0.18, lw=0)
    if log_y:
        ax.set_yscale("log")
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.title.set_fontsize(9)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(p)
    return p


def write_convergence_png(study: StudyResult, path: str | Path, log_y: bool | None = None) -> Path:
    """The study's convergence curves (:func:`plot_convergence`, one band per algorithm over seeds)."""
    return plot_convergence({a: study.curves(a) for a in study.algorithms}, path,
                            f"{study.problem}: population {study.pop_size}, {study.budget} evaluations per run; "
                            "band = min..max", log_y=log_y)


def _fmt(v: float | None) -> str:
    if v is None:
        return "n/a"
    return f"{v:.4g}"


def write_markdown(study: StudyResult, path: str | Path | None = None) -> str:
    """Markdown report (results table and best designs); written to ``path`` if given."""
    s = summarize(study)
    lines = [
        f"# Study: {study.problem}",
        "",
        f"Population {study.pop_size}, {study.iterations} iterations ({study.budget} evaluations per run), "
        f"seeds {list(study.seeds)}. Fitness is minimised; sd over seeds (ddof=1). "
        f"Converged at: first generation within {CONVERGENCE_REL_TOL:g} (relative) of the run's final best.",
        "",
        "| algorithm | mean ± sd | median | best | worst | converged at gen (mean; per seed) | s/run |",
        "|---|---|---|---|---|---|---|",
    ]
    for a in study.algorithms:
        r = s["algorithms"][a]
        conv = r["convergence_generation_per_seed"]
        cm = r["convergence_generation_mean"]
        lines.append(
            f"| {a.upper()} | {_fmt(r['mean'])} ± {_fmt(r['sd'])} | {_fmt(r['median'])} | {_fmt(r['best'])} | "
            f"{_fmt(r['worst'])} | {'n/a' if cm is None else f'{cm:.1f}'}; {conv} | {r['seconds_per_run_mean']:.3g} |"
        )
    keys: list[str] = []
    for a in study.algorithms:
        for k in s["algorithms"][a]["best_design"]:
            if k not in keys:
                keys.append(k)
    lines += ["", "## Best design per algorithm", "",
              "| quantity | " + " | ".join(a.upper() for a in study.algorithms) + " |",
              "|---|" + "---|" * len(study.algorithms)]
    for k in keys:
        vals = []
        for a in study.algorithms:
            v = s["algorithms"][a]["best_design"].get(k)
            vals.append(_fmt(v) if isinstance(v, (int, float)) or v is None else str(v))
        lines.append(f"| {k} | " + " | ".join(vals) + " |")
    lines.append("| fitness | " + " | ".join(_fmt(s["algorithms"][a]["best"]) for a in study.algorithms) + " |")
    lines.append("| seed | " + " | ".join(str(s["algorithms"][a]["best_seed"]) for a in study.algorithms) + " |")
    text = "\n".join(lines) + "\n"
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return text


def write_report(study: StudyResult, out_dir: str | Path) -> dict[str, Path]:
    """summary.json, convergence.png and summary.md in ``out_dir``."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    md = d / "summary.md"
    write_markdown(study, md)
    return {
        "json": write_summary_json(study, d / "summary.json"),
        "png": write_convergence_png(study, d / "convergence.png"),
        "markdown": md,
    }


def print_progress(p: StudyProgress, stream: TextIO | None = None) -> None:
    """One line per generation: algorithm, seed, generation, evaluations, best so far."""
    out = sys.stderr if stream is None else stream
    print(f"[{p.algorithm:>6} seed {p.seed:>3}] gen {p.generation:>4}/{p.iterations} "
          f"evals {p.evaluations:>6}/{p.budget}  best {p.f_best:.6g}", file=out, flush=True)


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------

PROBLEM_CHOICES = ("suspension",) + tuple(sorted(TEST_FUNCTIONS))


def build_problem(name: str, args: argparse.Namespace) -> Problem:
    """The problem object for a ``--problem`` choice (add new choices here)."""
    if name in TEST_FUNCTIONS:
        return TEST_FUNCTIONS[name](args.dim)
    if name == "suspension":
        from hp_sim.config import ConfigError, RoadConfig, RunConfig, TwinConfig, VehicleParams

        from .problem import SuspensionProblem

        try:
            cfg = TwinConfig(
                vehicle=VehicleParams.preset(args.preset),
                road=RoadConfig(road_class=args.road_class, road_seed=args.road_seed),
                run=RunConfig(duration_s=args.duration_s),
            )
        except ConfigError as exc:
            raise OptimizerInputError(str(exc)) from None
        return SuspensionProblem(cfg)
    raise OptimizerInputError(f"--problem: unknown {name!r}; choose one of {PROBLEM_CHOICES}")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m hp_optimizer.study", description=(
        "Compare KOA, GA, PSO and GWO (or any registered algorithms) over several seeds; "
        "writes summary.json, convergence.png and summary.md."))
    ap.add_argument("--problem", choices=PROBLEM_CHOICES, default="suspension", help="problem to optimise")
    ap.add_argument("--preset", default="paper", help="suspension: vehicle preset, paper or realistic")
    ap.add_argument("--road-class", default="C", help="suspension: ISO 8608 road class (default C)")
    ap.add_argument("--road-seed", type=int, default=0, help="suspension: road seed, fixed for every run (default 0)")
    ap.add_argument("--duration-s", type=float, default=20.0, help="suspension: simulated seconds per design (default 20)")
    ap.add_argument("--dim", type=int, default=30, help="dimension of the test functions (default 30)")
    ap.add_argument("--algorithms", default=",".join(DEFAULT_ALGORITHMS),
                    help="comma-separated: koa, ga, pso, gwo, random (default koa,ga,pso,gwo)")
    ap.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    ap.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    ap.add_argument("--pop-size", type=int, default=20, help="population size (default 20)")
    ap.add_argument("--iterations", type=int, default=50, help="generations after the initial one (default 50)")
    ap.add_argument("--koa-variant", choices=("code", "paper"), default="code",
                    help="KOA behaviour: the authors' code (default) or the paper's text")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default runs/study-<problem>)")
    ap.add_argument("--quiet", action="store_true", help="no per-generation progress lines")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    ap = _parser()
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error(f"--seeds: must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        ap.error(f"--first-seed: must be >= 0, got {args.first_seed}")
    if args.iterations < 0:
        ap.error(f"--iterations: must be >= 0, got {args.iterations}")
    if args.dim < 1:
        ap.error(f"--dim: must be >= 1, got {args.dim}")
    algos = tuple(a.strip().lower() for a in args.algorithms.split(",") if a.strip())
    try:
        problem = build_problem(args.problem, args)
        study = run_study(
            problem, algos, range(args.first_seed, args.first_seed + args.seeds), args.pop_size, args.iterations,
            progress=None if args.quiet else print_progress,
            algo_params={"koa": {"variant": args.koa_variant}} if "koa" in algos else None,
        )
    except OptimizerInputError as exc:
        ap.error(str(exc))
    out = args.out if args.out is not None else Path("runs") / f"study-{args.problem}"
    paths = write_report(study, out)
    text = write_markdown(study)
    extras = getattr(problem, "report_extras", None)
    if callable(extras):  # e.g. the suspension problem's comparison with the paper
        data, md = extras(summarize(study))
        (out / "extras.json").write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
        text += md
        paths["markdown"].write_text(text)
        paths["extras"] = out / "extras.json"
    print(text)
    for kind, p in paths.items():
        print(f"{kind}: {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
