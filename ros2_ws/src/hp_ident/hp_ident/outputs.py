"""What ``hp-identify`` writes: ``identified.yaml`` (a simulator ``--params-file``),
``identified_config.yaml`` (the identified truck as a TwinConfig), ``identification.json`` and
``report.md`` with its figures; of a log in which no strut moves (the static loads only: no
struts to simulate) ``identification.json`` and ``report.md`` alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hp_sim.config import CORNER_KEYS, dump_yaml
from hp_sim.config import params_file_text as design_params_file

from .identify import Identification, summary_dict
from .output_error import CHANNELS

__all__ = ["write_outputs", "params_file_text"]


def params_file_text(ident: Identification, config_path: Path) -> str:
    """A ROS 2 params file for the simulator node: the twelve per-corner design parameters, the
    identified truck's TwinConfig (``config``) and ``enforce_table2: false`` (an identified
    strut may lie outside the paper's optimisation box)."""
    return design_params_file(
        ident.identified_config().design, {"config": str(config_path.resolve()), "enforce_table2": False},
        comment=f"Identified by hp-identify from {ident.log_path}\n"
                "p_a V_a is what the data identify; V_a is the configured one and p_a = (p_a V_a) / V_a.\n"
                "Use: ros2_ws/hp-twin run hp_ros simulator --ros-args --params-file identified.yaml")


def _figures(ident: Identification, fig_dir: Path) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    al, cfg = ident.aligned, ident.config
    out = []
    oe = ident.output_error
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    for i, (c, ax) in enumerate(zip(CORNER_KEYS, axes.ravel())):
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        y, p = al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok]
        step = max(1, y.size // 4000)
        ax.plot(y[::step] * 1e3, p[::step] * 1e-6, ".", ms=1.5, alpha=0.4, label="measured")
        yy = np.linspace(np.percentile(y, 0.5), np.percentile(y, 99.5), 200)
        ax.plot(yy * 1e3, ident.struts[i].model(yy, cfg.strut.piston_area_m2) * 1e-6, "k-", label="strut-level fit")
        if oe is not None:
            k = min(oe.times_s.size, int(5 * al.rate_hz))
            ax.plot(oe.modelled[:k, 4 + i] * 1e3, oe.modelled[:k, i] * 1e-6, "r-", lw=0.6, alpha=0.7,
                    label="twin (output error), 5 s")
        ax.set_title(f"{c.upper()}: gas pressure vs stroke")
        ax.set_xlabel("stroke (compression) [mm]")
        ax.set_ylabel("pressure [MPa]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(fig_dir / "pressure_stroke.png", dpi=110)
    plt.close(fig)
    out.append(("Pressure against stroke per corner, measured and modelled", "figures/pressure_stroke.png"))
    if oe is not None:
        k0 = 0
        k1 = min(oe.times_s.size, int(5 * al.rate_hz))
        t = oe.times_s[k0:k1]
        fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
        for ax, j, name, sc in ((axes[0], 0, "FL pressure [MPa]", 1e-6), (axes[1], 4, "FL stroke [mm]", 1e3),
                                (axes[2], 8, "body specific force [m/s^2]", 1.0)):
            ax.plot(t, oe.measured[k0:k1, j] * sc, lw=0.6, label="measured")
            ax.plot(t, oe.modelled[k0:k1, j] * sc, lw=0.8, label="twin")
            ax.set_ylabel(name)
            ax.legend(fontsize=7)
        axes[-1].set_xlabel("time from the log's start [s]")
        fig.tight_layout()
        fig.savefig(fig_dir / "traces.png", dpi=110)
        plt.close(fig)
        out.append(("Time traces, measured and twin (first 5 s after settling)", "figures/traces.png"))
        fig, axes = plt.subplots(3, 4, figsize=(13, 8))
        for ax in axes.ravel()[len(CHANNELS):]:
            ax.axis("off")
        for j, (ch, ax) in enumerate(zip(CHANNELS, axes.ravel())):
            r = oe.modelled[:, j] - oe.measured[:, j]
            ax.hist(r, bins=80)
            ax.set_title(f"{ch}: RMS {oe.rms[ch]:.3g}", fontsize=8)
        fig.suptitle("residuals, twin minus measured (SI)")
        fig.tight_layout()
        fig.savefig(fig_dir / "residuals.png", dpi=110)
        plt.close(fig)
        out.append(("Residual distributions of the output-error fit", "figures/residuals.png"))
    return out


def _static_report(ident: Identification, summary: dict) -> str:
    d, v = summary["data"], summary["vehicle"]
    lines = ["# Strut identification: static loads only", "", f"Log `{ident.log_path}` ({ident.telemetry_source}), "
             f"{d['duration_s']:.1f} s at {d['rate_hz']:.1f} Hz.", "", f"**{ident.no_motion}.** The gas charge p_a V_a and "
             "the orifice D_d are not identifiable from it; no verdicts.", "", "Data quality:", ""]
    lines += [f"- {i.line()}" for i in ident.aligned.issues] or ["- no issues"]
    lines += ["", "| corner | static pressure [MPa] | static load [kN] |", "|---|---|---|"]
    for c, e in summary["corners"].items():
        pb, load = e["static_pressure_pa"], e["static_load_n"]
        lines.append(f"| {c} | {pb['value'] * 1e-6:.4f} ± {1.96 * pb['std'] * 1e-6:.4f} | "
                     f"{load['value'] * 1e-3:.2f} ± {1.96 * load['std'] * 1e-3:.2f} |")
    lines += ["", f"- sprung mass {v['sprung_mass_kg']['value']:.1f} kg ± {1.96 * v['sprung_mass_kg']['std']:.1f} (95 %); "
              f"configured {v['configured_sprung_mass_kg']:.1f} kg, payload change {v['payload_change_kg']['value']:+.1f} kg",
              f"- CG to front axle {v['cg_to_front_axle_m']['value']:.4f} m ± {1.96 * v['cg_to_front_axle_m']['std']:.4f}", ""]
    lines += [f"- {n}" for n in ident.notes[1:]] + [""]
    return "\n".join(lines)


def _report(ident: Identification, summary: dict, figures: list[tuple[str, str]]) -> str:
    lines = ["# Strut identification", "", f"Log `{ident.log_path}` ({ident.telemetry_source}); road: "
             f"{'`' + ident.road_path + '`' if ident.road_path else 'not given (road-free methods only)'}.", ""]
    d = summary["data"]
    lines += [f"{d['duration_s']:.1f} s at {d['rate_hz']:.1f} Hz. Data quality:", ""]
    lines += [f"- {i.line()}" for i in ident.aligned.issues] or ["- no issues"]
    lines += ["", "## Verdicts", ""] + [f"- {v.line()}" for v in ident.verdicts]
    v = summary["vehicle"]
    lines += ["", "## Truck", "",
              f"- sprung mass {v['sprung_mass_kg']['value']:.1f} kg ± {1.96 * v['sprung_mass_kg']['std']:.1f} (95 %); "
              f"configured {v['configured_sprung_mass_kg']:.1f} kg, payload change {v['payload_change_kg']['value']:+.1f} kg",
              f"- CG to front axle {v['cg_to_front_axle_m']['value']:.4f} m ± {1.96 * v['cg_to_front_axle_m']['std']:.4f}"]
    skew = v.get("diagonal_load_skew")
    if skew is not None:
        given = skew["from_identified_charges"]
        lines.append(f"- diagonal load skew (L_FL + L_RR - L_FR - L_RL) / total {100 * skew['value']:+.2f} % ± "
                     f"{196 * skew['std']:.2f}" + ("" if given is None else f"; the identified charges give {100 * given:+.2f} %"))
    ref = summary["reference_temperature_c"]
    zero = "the calibration ride height" if summary["stroke_zero"] == "calibration" else "each strut's static point"
    lines += ["", f"Strokes read zero at {zero} (stroke_zero: {summary['stroke_zero']}); the charges at {ref:g} C are what "
              "the verdicts compare with the nominal design.", "",
              f"| corner | p_b [MPa] | static load [kN] | p_a V_a at {ref:g} C [J] | as measured [J] | gas [C] | method | "
              "sag [mm] | D_d [mm] | method | seal friction [kN] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c, e in summary["corners"].items():
        pb, load, pv, pv20 = e["static_pressure_pa"], e["static_load_n"], e["charge_pv_j"], e["charge_pv_20c_j"]
        dd = e.get("orifice_diameter_m")
        dtxt = f"{dd['value'] * 1e3:.3f} ± {1.96 * dd['std'] * 1e3:.3f}" if dd else "-"
        sag = e.get("static_stroke_m")
        stxt = f"{sag['value'] * 1e3:+.1f} ± {1.96 * sag['std'] * 1e3:.1f}" if sag else "-"
        ff = e.get("seal_friction_n")
        ftxt = f"{ff['value'] * 1e-3:.2f} ± {1.96 * ff['std'] * 1e-3:.2f}" if ff else "-"
        gas = f"{e['gas_temperature_c']:.1f}" if e["gas_temperature_c"] is not None else f"({ref:g}: assumed)"
        lines.append(f"| {c} | {pb['value'] * 1e-6:.4f} ± {1.96 * pb['std'] * 1e-6:.4f} | {load['value'] * 1e-3:.2f} | "
                     f"{pv20['value']:.1f} ± {1.96 * pv20['std']:.1f} | {pv['value']:.1f} | {gas} | {pv['method']} | {stxt} | "
                     f"{dtxt} | {dd['method'] if dd else '-'} | {ftxt} |")
    lines += ["", "Intervals are 95 % (± 1.96 standard errors from the fit's sandwich covariance).", ""]
    lines += [f"- {n}" for n in ident.notes]
    q = summary["fit_quality"]
    lines += ["", "## Fit quality", "", "Strut level, pressure RMS [kPa]: " +
              ", ".join(f"{c} {r * 1e-3:.2f}" for c, r in q["strut_level_pressure_rms_pa"].items())]
    if "body_level_heave_rms_n" in q:
        lines.append(f"Body level, heave-equation RMS: {q['body_level_heave_rms_n']:.0f} N")
    if "output_error_rms" in q:
        lines.append("Output error, RMS per channel (SI): " + ", ".join(f"{k} {r:.4g}" for k, r in q["output_error_rms"].items()))
    lines += ["", "## Model assumptions", "", "What the model takes for granted that a real truck may break, and "
              "whether this log allowed a check:", "", "| assumption | assumed | checked | how | found |", "|---|---|---|---|---|"]
    lines += [f"| {a['assumption']} | {a['assumed']} | {'yes' if a['checked'] else 'no'} | {a['how']} | {a['finding']} |"
              for a in summary["assumptions"]]
    lines += [""]
    for title, path in figures:
        lines += [f"![{title}]({path})", "", f"*{title}.*", ""]
    return "\n".join(lines)


def write_outputs(ident: Identification, out_dir: str | Path, figures: bool = True) -> dict[str, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if ident.no_motion is not None:
        summary = summary_dict(ident)
        js = out / "identification.json"
        js.write_text(json.dumps(summary, indent=2, default=float) + "\n")
        report = out / "report.md"
        report.write_text(_static_report(ident, summary))
        return {"json": js, "report": report}
    cfg_path = out / "identified_config.yaml"
    dump_yaml(ident.identified_config(), cfg_path)
    params = out / "identified.yaml"
    params.write_text(params_file_text(ident, cfg_path))
    summary = summary_dict(ident)
    js = out / "identification.json"
    js.write_text(json.dumps(summary, indent=2, default=float) + "\n")
    figs = _figures(ident, out / "figures") if figures else []
    report = out / "report.md"
    report.write_text(_report(ident, summary, figs))
    return {"params": params, "config": cfg_path, "json": js, "report": report}
