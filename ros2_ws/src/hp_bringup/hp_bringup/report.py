"""The study report: the paper's Table 3 and Figures 6-9 from our runs, and more.

Inputs are plain arrays (telemetry as :class:`hp_sim.signals.RideSignals`, convergence
curves as best-so-far arrays), so the same report comes from a live run, a replayed
log or an externally recorded one.  :func:`write_report` writes ``report.md`` (readable
on a repository page), ``report.json`` (every number the tables show) and PNG figures.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hp_optimizer.problem import PAPER_KOA, PAPER_TABLE3, describe_design
from hp_optimizer.study import plot_convergence
from hp_sim.config import AnyDesign, RoadConfig, TwinConfig
from hp_sim.metrics import RideMetrics, comfort_reading, evaluate_designs, ride_metrics, wk_weighting
from hp_sim.road import iso8608_road
from hp_sim.scoring import fitness
from hp_sim.signals import RideSignals

CORNER_LABELS = ("left front", "right front", "left rear", "right rear")


@dataclass(frozen=True)
class RunRecord:
    """One run's design and its full telemetry (one design: data shape (1, n, C))."""

    design: AnyDesign
    signals: RideSignals


@dataclass(frozen=True)
class ReportInputs:
    config: TwinConfig
    before: RunRecord
    after: RunRecord
    #: algorithm -> best-so-far fitness (seeds, generations); optional (Figure 6)
    curves: Mapping[str, np.ndarray] = field(default_factory=dict)
    #: algorithm -> {"x": design vector, "fitness": float}; optional (designs table)
    best: Mapping[str, Mapping] = field(default_factory=dict)
    #: road seeds for the robustness re-check (empty: skipped)
    robustness_seeds: Sequence[int] = ()
    wall_time_s: float | None = None


def _improvement(before: float, after: float) -> float:
    return 100.0 * (before - after) / before


def table3(before: RideMetrics, after: RideMetrics) -> list[dict]:
    """Rows of Table 3: quantity, unit, ours before/after/improvement and the paper's."""
    rows = []

    def add(name, unit, ours_b, ours_a, paper_b, paper_a):
        rows.append({
            "quantity": name, "unit": unit,
            "before": float(ours_b), "after": float(ours_a), "improvement_pct": _improvement(ours_b, ours_a),
            "paper_before": paper_b, "paper_after": paper_a, "paper_improvement_pct": _improvement(paper_b, paper_a),
        })

    pa = PAPER_TABLE3["accel_cg_rms_m_s2"]
    add("body acceleration (CG)", "m/s^2", before.accel_cg_rms_m_s2[0], after.accel_cg_rms_m_s2[0], pa[0], pa[1])
    pd, pl = PAPER_TABLE3["deflection_rms_m"], PAPER_TABLE3["wheel_load_rms_n"]
    for i, c in enumerate(CORNER_LABELS):
        add(f"deflection, {c} suspension", "m", before.deflection_rms_m[0, i], after.deflection_rms_m[0, i], pd[0][i], pd[1][i])
    for i, c in enumerate(CORNER_LABELS):
        add(f"dynamic load, {c} wheel", "N", before.wheel_load_rms_n[0, i], after.wheel_load_rms_n[0, i], pl[0][i], pl[1][i])
    return rows


def robustness(config: TwinConfig, before: AnyDesign, after: AnyDesign, seeds: Sequence[int]) -> dict:
    """Improvement of ``after`` over ``before`` on several road seeds: mean and sd (ddof=1)."""
    per: dict[str, list[float]] = {"objective": [], "accel_cg": [], "deflection_pooled": [], "wheel_load_pooled": [],
                                   "accel_wk": []}
    for seed in seeds:
        road = iso8608_road(RoadConfig(**{**config.road.to_dict(), "road_seed": int(seed)}), config.vehicle, config.run)
        m = evaluate_designs([before, after], road.elevation_m, config.vehicle, config.strut, config.run)
        b, a = m.select([0]), m.select([1])
        per["objective"].append(float(fitness(a, b)[0]))
        per["accel_cg"].append(_improvement(b.accel_cg_rms_m_s2[0], a.accel_cg_rms_m_s2[0]))
        per["deflection_pooled"].append(_improvement(b.deflection_rms_pooled_m[0], a.deflection_rms_pooled_m[0]))
        per["wheel_load_pooled"].append(_improvement(b.wheel_load_rms_pooled_n[0], a.wheel_load_rms_pooled_n[0]))
        per["accel_wk"].append(_improvement(b.accel_cg_wk_rms_m_s2[0], a.accel_cg_wk_rms_m_s2[0]))
    out: dict[str, Any] = {"seeds": [int(s) for s in seeds]}
    for k, v in per.items():
        arr = np.array(v)
        out[k] = {"per_seed": v, "mean": float(arr.mean()), "sd": float(arr.std(ddof=1)) if arr.size > 1 else 0.0}
    return out


# ---------------------------------------------------------------------------- figures


def _figure(width=7.5, height=4.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path)
    return path


def figure_convergence(curves: Mapping[str, np.ndarray], path: Path) -> Path:
    return plot_convergence(curves, path, "Figure 6: convergence (band: min..max over seeds)",
                            "best-so-far fitness (eq. 19)", log_y=False)


def figure_time(before: RideSignals, after: RideSignals, channels: Sequence[tuple[str, str, float]], title: str, path: Path,
                window_s: tuple[float, float]) -> Path:
    fig = _figure(7.5, 2.6 * len(channels))
    for k, (name, label, scale) in enumerate(channels):
        ax = fig.add_subplot(len(channels), 1, k + 1)
        for sig, lab, style in ((before, "before", "-"), (after, "after", "-")):
            t = sig.time_s
            sel = (t >= window_s[0]) & (t <= window_s[1])
            ax.plot(t[sel], sig.channel(name)[0, sel] * scale, style, lw=0.8, label=lab, alpha=0.85)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def welch_psd(x: np.ndarray, fs_hz: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies [Hz], one-sided power spectral density [unit^2/Hz]) of ``x`` by Welch's
    method as scipy.signal.welch gives it by default: periodic Hann segments of ``nperseg``
    samples overlapping by half, each less its mean, the periodograms averaged. (scipy.signal
    takes more than a second to import, a third of the report's time.)"""
    x = np.asarray(x, dtype=float)
    nperseg = min(int(nperseg), x.size)
    step = nperseg - nperseg // 2
    starts = np.arange(0, x.size - nperseg + 1, step)
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)
    segments = x[starts[:, None] + np.arange(nperseg)]
    spectra = np.fft.rfft((segments - segments.mean(axis=1, keepdims=True)) * window, axis=1)
    psd = np.mean(np.abs(spectra) ** 2, axis=0) / (fs_hz * np.sum(window**2))
    psd[1:(nperseg + 1) // 2] *= 2.0  # one-sided: the negative frequencies folded in (not DC, not Nyquist)
    return np.fft.rfftfreq(nperseg, 1.0 / fs_hz), psd


def figure_psd(before: RideSignals, after: RideSignals, step_s: float, warmup_s: float, path: Path) -> Path:
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    for sig, lab in ((before, "before"), (after, "after")):
        a = sig.channel("accel_cg_m_s2")[0, sig.time_s >= warmup_s]
        f, p = welch_psd(a, 1.0 / step_s, 8192)
        ax.loglog(f[1:], p[1:], lw=1.0, label=lab)
    fw = np.geomspace(0.5, 80, 200)
    ax2 = ax.twinx()
    ax2.semilogx(fw, wk_weighting(fw), "k--", lw=0.8, label="ISO 2631-1 W_k (right axis)")
    ax2.set_ylabel("W_k gain")
    ax.set_xlim(0.3, 100)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD of CG acceleration ((m/s^2)^2/Hz)")
    ax.set_title("Body acceleration spectrum before and after")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower left")
    ax2.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


# ---------------------------------------------------------------------------- report


def _fmt(v: float, unit: str) -> str:
    if unit == "m":
        return f"{v:.5f}"
    if unit == "N":
        return f"{v:.0f}"
    return f"{v:.4f}"


def build_report(inp: ReportInputs) -> dict:
    """Every number of the report (what report.json holds)."""
    c = inp.config
    mb = ride_metrics(inp.before.signals, c.vehicle, c.strut, c.run)
    ma = ride_metrics(inp.after.signals, c.vehicle, c.strut, c.run)
    data: dict[str, Any] = {
        "config": c.to_dict(),
        "before_design": describe_design(inp.before.design.to_vector()),
        "after_design": describe_design(inp.after.design.to_vector()),
        "before_metrics": mb.row(0),
        "after_metrics": ma.row(0),
        "objective_after": float(fitness(ma, mb)[0]),
        "table3": table3(mb, ma),
        "comfort": {
            "before": comfort_reading(mb.accel_cg_wk_rms_m_s2[0]),
            "after": comfort_reading(ma.accel_cg_wk_rms_m_s2[0]),
        },
        "best": {k: {"fitness": float(v["fitness"]), "design": describe_design(v["x"])} for k, v in inp.best.items()},
        "paper": {"koa_fitness": PAPER_KOA["fitness"], "koa_design": describe_design(PAPER_KOA["design"].to_vector())},
        "wall_time_s": inp.wall_time_s,
    }
    # the paper's optimum re-scored on our model, on the configured ISO road
    began = time.perf_counter()
    road = iso8608_road(c.road, c.vehicle, c.run)
    mp = evaluate_designs([inp.before.design, PAPER_KOA["design"]], road.elevation_m, c.vehicle, c.strut, c.run)
    data["paper"]["koa_design_on_our_model"] = float(fitness(mp.select([1]), mp.select([0]))[0])
    if inp.robustness_seeds:
        data["robustness"] = robustness(c, inp.before.design, inp.after.design, inp.robustness_seeds)
    data["simulation_s"] = time.perf_counter() - began  # the roads and the runs above (the job's phase table)
    return data


def render_markdown(data: dict, figures: Mapping[str, str]) -> str:
    L = ["# hp-twin study report", ""]
    cfg = data["config"]
    L.append(
        f"Vehicle preset inertias I_p = {cfg['vehicle']['pitch_inertia_kg_m2']:g} kg m^2, "
        f"I_r = {cfg['vehicle']['roll_inertia_kg_m2']:g} kg m^2; ISO 8608 class {cfg['road']['road_class']} road "
        f"(seed {cfg['road']['road_seed']}) at {cfg['road']['speed_m_s']:g} m/s; {cfg['run']['duration_s']:g} s runs at "
        f"{cfg['run']['step_s'] * 1e3:g} ms, first {cfg['run']['warmup_s']:g} s discarded."
        + (f" Wall time of the whole run: {data['wall_time_s']:.0f} s." if data.get("wall_time_s") else "")
    )
    L += ["", f"Objective (eq. 19) of the optimum against the baseline: **{data['objective_after']:.4f}** "
          f"(paper: {data['paper']['koa_fitness']}).", ""]
    L += ["## Table 3: RMS values before and after", "",
          "| index | before | after | improvement % | paper before | paper after | paper improvement % |",
          "|---|---|---|---|---|---|---|"]
    for r in data["table3"]:
        u = r["unit"]
        L.append(f"| {r['quantity']} ({u}) | {_fmt(r['before'], u)} | {_fmt(r['after'], u)} | {r['improvement_pct']:.2f} | "
                 f"{r['paper_before']:g} | {r['paper_after']:g} | {r['paper_improvement_pct']:.2f} |")
    mb, ma = data["before_metrics"], data["after_metrics"]
    L += ["", "## Comfort (ISO 2631-1) and constraints (eq. 20)", "",
          "| | before | after |", "|---|---|---|",
          f"| W_k-weighted RMS acceleration (m/s^2) | {mb['accel_cg_wk_rms_m_s2']:.4f} | {ma['accel_cg_wk_rms_m_s2']:.4f} |",
          f"| comfort reading | {data['comfort']['before']} | {data['comfort']['after']} |",
          f"| deflection margin (1 - worst RMS / (f_d/3)) | {mb['deflection_margin']:.3f} | {ma['deflection_margin']:.3f} |",
          f"| wheel load margin (1 - worst RMS / (static/3)) | {mb['wheel_load_margin']:.3f} | {ma['wheel_load_margin']:.3f} |",
          f"| roll margin (1 - max abs roll / 6 deg) | {mb['roll_margin']:.3f} | {ma['roll_margin']:.3f} |",
          f"| pitch margin (1 - max abs pitch / 3 deg) | {mb['pitch_margin']:.3f} | {ma['pitch_margin']:.3f} |",
          f"| bump-stop contact time, sum of corners (s) | {sum(mb['stop_contact_time_s']):.3f} | {sum(ma['stop_contact_time_s']):.3f} |",
          f"| feasible | {mb['feasible']} | {ma['feasible']} |"]
    L += ["", "## Designs", "",
          "| design | fitness | front p_a (MPa) | V_a (L) | D_d (mm) | p_a V_a (J) | rear p_a (MPa) | V_a (L) | D_d (mm) | p_a V_a (J) |",
          "|---|---|---|---|---|---|---|---|---|---|"]

    def design_row(name, fit, d):
        return (f"| {name} | {fit} | {d['front_charge_pressure_mpa']:.3f} | {d['front_gas_volume_l']:.3f} | "
                f"{d['front_orifice_diameter_mm']:.3f} | {d['front_pa_va_product_j']:.0f} | {d['rear_charge_pressure_mpa']:.3f} | "
                f"{d['rear_gas_volume_l']:.3f} | {d['rear_orifice_diameter_mm']:.3f} | {d['rear_pa_va_product_j']:.0f} |")

    L.append(design_row("baseline (Table 2 level 2)", "1.0000", data["before_design"]))
    for k, v in data["best"].items():
        L.append(design_row(f"best {k.upper()}", f"{v['fitness']:.4f}", v["design"]))
    L.append(design_row("paper's KOA optimum", f"{data['paper']['koa_design_on_our_model']:.4f} here, "
                        f"{data['paper']['koa_fitness']} in the paper", data["paper"]["koa_design"]))
    if "robustness" in data:
        rb = data["robustness"]
        L += ["", f"## Robustness over {len(rb['seeds'])} road seeds {rb['seeds']}", "",
              "Baseline and optimum re-run on fresh roads of the same class; mean ± sd (ddof = 1).", "",
              "| quantity | mean | sd |", "|---|---|---|",
              f"| objective J (eq. 19) | {rb['objective']['mean']:.4f} | {rb['objective']['sd']:.4f} |",
              f"| CG acceleration improvement % | {rb['accel_cg']['mean']:.2f} | {rb['accel_cg']['sd']:.2f} |",
              f"| pooled deflection improvement % | {rb['deflection_pooled']['mean']:.2f} | {rb['deflection_pooled']['sd']:.2f} |",
              f"| pooled wheel load improvement % | {rb['wheel_load_pooled']['mean']:.2f} | {rb['wheel_load_pooled']['sd']:.2f} |",
              f"| W_k acceleration improvement % | {rb['accel_wk']['mean']:.2f} | {rb['accel_wk']['sd']:.2f} |"]
    L += ["", "## Figures", ""]
    for key, caption in (("convergence", "Figure 6: convergence of the algorithms"),
                         ("accel", "Figure 7: body acceleration before and after"),
                         ("deflection", "Figure 8: left-front and right-rear suspension deflection"),
                         ("load", "Figure 9: left-front and right-rear wheel dynamic load"),
                         ("psd", "Body acceleration PSD with the W_k weighting")):
        if key in figures:
            L += [f"![{caption}]({figures[key]})", "", f"*{caption}.*", ""]
    L += ["## Where we agree with the paper and where we do not", ""] + discussion(data)
    return "\n".join(L) + "\n"


def discussion(data: dict) -> list[str]:
    """Short, number-driven discussion (every claim computed from ``data``)."""
    t = {r["quantity"]: r for r in data["table3"]}
    acc = t["body acceleration (CG)"]
    defl = [r for r in data["table3"] if r["quantity"].startswith("deflection")]
    load = [r for r in data["table3"] if r["quantity"].startswith("dynamic load")]
    d_imp = np.mean([r["improvement_pct"] for r in defl])
    l_imp = np.mean([r["improvement_pct"] for r in load])
    out = [
        f"- Baseline body acceleration RMS: ours {acc['before']:.3f} m/s^2, the paper's {acc['paper_before']} m/s^2; "
        f"baseline deflection RMS {min(r['before'] for r in defl) * 1e3:.1f}-{max(r['before'] for r in defl) * 1e3:.1f} mm "
        f"(paper 10-13 mm); baseline wheel load RMS {min(r['before'] for r in load) / 1e3:.1f}-"
        f"{max(r['before'] for r in load) / 1e3:.1f} kN (paper 8.9-10.5 kN).",
        f"- After optimisation: acceleration {acc['improvement_pct']:+.1f} % (paper {acc['paper_improvement_pct']:+.1f} %), "
        f"deflection {d_imp:+.1f} % on average over corners (paper +55 %), wheel load {l_imp:+.1f} % (paper about +10 %).",
        f"- Fitness: ours {data['objective_after']:.4f}. The paper's 0.4131 cannot come from eq. 19 with its own Table 3: "
        "the acceleration term alone is 0.5 x 0.55/0.63 = 0.437, and the whole table gives about 0.75.",
    ]
    if "robustness" in data:
        rb = data["robustness"]
        out.append(
            f"- On {len(rb['seeds'])} other roads the optimum keeps J = {rb['objective']['mean']:.3f} ± {rb['objective']['sd']:.3f} "
            f"and improves CG acceleration by {rb['accel_cg']['mean']:.1f} ± {rb['accel_cg']['sd']:.1f} %: "
            + ("the gain is not an artefact of one road." if rb["objective"]["mean"] + 2 * rb["objective"]["sd"] < 1.0
               else "the gain is within road-to-road scatter, so one road does not settle it.")
        )
    out.append(f"- The paper's optimum scores J = {data['paper']['koa_design_on_our_model']:.3f} on our model (on the "
               "configured ISO road). Strut constants the paper does not give (areas, check valve, stops; hp_sim/MODEL.md) "
               "shape the optimum, so we compare trends, not digits.")
    return out


def write_report(inp: ReportInputs, out_dir: str | Path) -> dict[str, Path]:
    """Write report.md, report.json and figures/*.png into ``out_dir``; return their paths."""
    out = Path(out_dir)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    data = build_report(inp)
    c = inp.config
    t_end = float(inp.before.signals.time_s[-1])
    window = (max(c.run.warmup_s, t_end - 5.0), t_end)
    paths: dict[str, Path] = {}
    if inp.curves:
        paths["convergence"] = figure_convergence(inp.curves, figs / "fig6_convergence.png")
    paths["accel"] = figure_time(inp.before.signals, inp.after.signals, [("accel_cg_m_s2", "CG accel (m/s^2)", 1.0)],
                                 "Figure 7: body vertical acceleration", figs / "fig7_body_acceleration.png", window)
    paths["deflection"] = figure_time(inp.before.signals, inp.after.signals,
                                      [("deflection_fl_m", "LF deflection (mm)", 1e3), ("deflection_rr_m", "RR deflection (mm)", 1e3)],
                                      "Figure 8: suspension dynamic deflection", figs / "fig8_deflection.png", window)
    paths["load"] = figure_time(inp.before.signals, inp.after.signals,
                                [("wheel_load_fl_n", "LF load (kN)", 1e-3), ("wheel_load_rr_n", "RR load (kN)", 1e-3)],
                                "Figure 9: wheel dynamic load", figs / "fig9_wheel_load.png", window)
    paths["psd"] = figure_psd(inp.before.signals, inp.after.signals, c.run.step_s, c.run.warmup_s, figs / "psd_body_acceleration.png")
    rel = {k: str(p.relative_to(out)) for k, p in paths.items()}
    (out / "report.json").write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(render_markdown(data, rel))
    paths["json"] = out / "report.json"
    paths["markdown"] = out / "report.md"
    return paths


__all__ = ["RunRecord", "ReportInputs", "table3", "robustness", "build_report", "render_markdown", "write_report"]
