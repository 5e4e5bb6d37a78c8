"""The study report: Table 3 numbers, figures, robustness, markdown equal to JSON."""

import json
import re

import numpy as np
import pytest

from hp_bringup.report import ReportInputs, RunRecord, robustness, write_report
from hp_optimizer.problem import PAPER_TABLE3
from hp_sim.cli import road_for
from hp_sim.config import RunConfig, SuspensionDesign, TwinConfig
from hp_sim.integrator import simulate
from hp_sim.metrics import evaluate_designs

CFG = TwinConfig(run=RunConfig(duration_s=6.0, warmup_s=1.0))
OPT = SuspensionDesign.from_vector([6.27e6, 6.13e-3, 4.53e-3, 7.29e6, 6.84e-3, 2.81e-3])


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    road = road_for(CFG).elevation_m
    sig = [simulate(d, road, CFG.vehicle, CFG.strut, CFG.run, full=True) for d in (CFG.design, OPT)]
    inp = ReportInputs(CFG, RunRecord(CFG.design, sig[0]), RunRecord(OPT, sig[1]),
                       curves={"koa": np.array([[1.0, 0.9, 0.8], [1.0, 0.85, 0.82]])},
                       best={"koa": {"x": OPT.to_vector(), "fitness": 0.8}}, robustness_seeds=(1, 2, 3))
    return write_report(inp, out), road


def test_table3_numbers_in_markdown_equal_json_and_the_core(report):
    paths, road = report
    data = json.loads(paths["json"].read_text())
    md = paths["markdown"].read_text()
    m = evaluate_designs([CFG.design, OPT], road, CFG.vehicle, CFG.strut, CFG.run)
    rows = {r["quantity"]: r for r in data["table3"]}
    assert rows["body acceleration (CG)"]["before"] == m.accel_cg_rms_m_s2[0]
    assert rows["dynamic load, right rear wheel"]["after"] == m.wheel_load_rms_n[1, 3]
    assert rows["deflection, left front suspension"]["paper_before"] == PAPER_TABLE3["deflection_rms_m"][0][0]
    for r in data["table3"]:
        line = next(li for li in md.splitlines() if li.startswith(f"| {r['quantity']} ("))
        cells = [c.strip() for c in line.strip("|").split("|")]
        prec = {"m": 5, "N": 0}.get(r["unit"], 4)
        assert float(cells[1]) == pytest.approx(round(r["before"], prec), abs=10 ** -prec / 2)
        assert float(cells[2]) == pytest.approx(round(r["after"], prec), abs=10 ** -prec / 2)
        assert float(cells[3]) == pytest.approx(r["improvement_pct"], abs=0.005)
        assert r["improvement_pct"] == pytest.approx(100 * (r["before"] - r["after"]) / r["before"])


def test_figures_are_valid_pngs_referenced_by_the_markdown(report):
    paths, _ = report
    md = paths["markdown"].read_text()
    for key in ("convergence", "accel", "deflection", "load", "psd"):
        p = paths[key]
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        assert f"]({p.relative_to(paths['markdown'].parent)})" in md
    assert re.search(r"0\.4131", md)


def test_robustness_recomputes_each_seed_independently():
    rb = robustness(CFG, CFG.design, OPT, seeds=(4, 5))
    for k, seed in enumerate((4, 5)):
        cfg = TwinConfig(road=CFG.road.__class__(road_seed=seed), run=CFG.run)
        m = evaluate_designs([CFG.design, OPT], road_for(cfg).elevation_m, CFG.vehicle, CFG.strut, CFG.run)
        imp = 100 * (1 - m.accel_cg_rms_m_s2[1] / m.accel_cg_rms_m_s2[0])
        assert rb["accel_cg"]["per_seed"][k] == pytest.approx(imp, rel=1e-12)
    v = rb["objective"]["per_seed"]
    assert rb["objective"]["mean"] == pytest.approx(np.mean(v)) and rb["objective"]["sd"] == pytest.approx(np.std(v, ddof=1))


@pytest.mark.parametrize("n, nperseg", [(20_000, 8192), (8192, 8192), (5000, 8192), (10_001, 1001)])
def test_the_reports_welch_psd_equals_scipys(n, nperseg):
    """The spectrum of the report's figure is scipy.signal.welch's default (periodic Hann, half
    overlap, constant detrend, density, one-sided), to rounding; and its integral over frequency
    is the signal's variance (Parseval) within the window's leakage."""
    from scipy.signal import welch

    from hp_bringup.report import welch_psd

    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    x = 0.3 + np.sin(2 * np.pi * 7.3 * t) + 0.5 * rng.standard_normal(n)  # an offset, a tone, noise
    f, p = welch_psd(x, 1000.0, nperseg)
    fs, ps = welch(x, fs=1000.0, nperseg=min(nperseg, n))
    np.testing.assert_allclose(f, fs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p, ps, rtol=1e-10, atol=1e-15)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.05)
