"""Four strut parameter sets (FL, FR, RL, RR): the per-corner design, its mapping from the
axle form, per-corner physics and errors, and bit-for-bit agreement of the two forms."""

import dataclasses

import numpy as np
import pytest

from hp_sim.config import (
    CORNER_KEYS,
    STRUT_FIELDS,
    ConfigError,
    CornerDesign,
    RoadConfig,
    RunConfig,
    StrutDesign,
    StrutGeometry,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
    as_corner_design,
    dump_yaml,
    load_yaml,
)
from hp_sim.constraints import CONSTRAINT_NAMES, PRECHARGE_NAMES, constraint_rows, precharge_rows, topped_out_fitness
from hp_sim.episode import Episode
from hp_sim.integrator import simulate
from hp_sim.live import LiveTwin, strut_statuses
from hp_sim.metrics import evaluate_designs, ride_metrics
from hp_sim.model import (
    InfeasibleDesignError,
    check_design,
    corner_designs,
    design_matrix,
    pack_parameters,
    static_stiffness_n_m,
    strut_forces,
    topped_out,
    validate_designs,
)
from hp_sim.road import iso8608_road
from hp_sim.scoring import BASELINE, Scorer, assess, baseline_metrics, evaluate_batch
from hp_sim.status import ERROR, OK

PAPER = VehicleParams.preset("paper")
GEOM = StrutGeometry()
SMALL_PISTON = StrutGeometry(piston_area_m2=0.02)  # p_b = 6.05 MPa front, 6.51 MPa rear
SHORT = RunConfig(duration_s=4.0, warmup_s=1.0)
FRONT, REAR = StrutDesign(7e6, 2.85e-3, 3e-3), StrutDesign(7.2e6, 2.31e-3, 3.69e-3)
AXLE = SuspensionDesign(FRONT, REAR)
#: The rear-left strut has lost 35 % of its gas charge (p_a V_a x 0.65); the others are intact.
LEAK = CornerDesign(StrutDesign(), StrutDesign(), StrutDesign(0.65 * 5e6, 4.5e-3, 5e-3), StrutDesign())


# ----------------------------------------------------------------------------- the type


def test_axle_form_maps_front_onto_fl_fr_and_rear_onto_rl_rr():
    c = AXLE.corners()
    assert c == CornerDesign(FRONT, FRONT, REAR, REAR) and c.struts == (FRONT, FRONT, REAR, REAR)
    assert c.axle_symmetric() and c.axles() == AXLE
    assert c.to_vector() == AXLE.to_vector()[:3] * 2 + AXLE.to_vector()[3:] * 2
    assert CornerDesign.VECTOR_NAMES[:4] == ("fl.charge_pressure_pa", "fl.gas_volume_m3", "fl.orifice_diameter_m",
                                             "fr.charge_pressure_pa")
    assert len(CornerDesign.VECTOR_NAMES) == 12 and CornerDesign.VECTOR_NAMES[6] == "rl.charge_pressure_pa"
    assert CornerDesign.from_vector(LEAK.to_vector()) == LEAK
    assert as_corner_design(AXLE) == c and as_corner_design(LEAK) is LEAK
    np.testing.assert_array_equal(design_matrix(AXLE), design_matrix(np.array(AXLE.to_vector())))
    np.testing.assert_array_equal(corner_designs(AXLE)[0], [[getattr(FRONT, n) for n in STRUT_FIELDS]] * 2
                                  + [[getattr(REAR, n) for n in STRUT_FIELDS]] * 2)


@pytest.mark.parametrize(
    "make, field, value",
    [
        (lambda: CornerDesign.from_vector([5e6, 4.5e-3, 5e-3] * 2 + [5e6, -1.0, 5e-3] + [5e6, 4.5e-3, 5e-3]),
         "rl.gas_volume_m3", -1.0),
        (lambda: CornerDesign.from_vector([5e6] * 11), "corner design vector", "5000000.0"),
        (lambda: CornerDesign(rr=StrutDesign(orifice_diameter_m=2e-3)).check_table2(), "rr.orifice_diameter_m", 2e-3),
        (lambda: LEAK.axles(), "rr.charge_pressure_pa", 5e6),
        (lambda: CornerDesign(fr=StrutDesign(gas_volume_m3=3e-3)).axles(), "fr.gas_volume_m3", 0.003),
        (lambda: CornerDesign.from_dict({"fl": {}, "rl": {"charge_pressure_pa": 5.0}}), "rl.charge_pressure_pa", 5.0),
        (lambda: CornerDesign.from_dict({"fl": {}, "front": {}}), "front", "{}"),
        (lambda: TwinConfig.from_dict({"design": {"rr": {"gas_volume_m3": 0.0}}}), "design.rr.gas_volume_m3", 0.0),
        (lambda: TwinConfig.from_dict({"design": {"rear": {"gas_volume_m3": 0.0}}}), "design.rear.gas_volume_m3", 0.0),
        (lambda: validate_designs(np.array([LEAK.to_vector()[:7] + (np.nan,) + LEAK.to_vector()[8:]])),
         "designs[0].rl.gas_volume_m3", "nan"),
    ],
)
def test_errors_name_the_corner(make, field, value):
    with pytest.raises(ConfigError) as err:
        make()
    assert err.value.field == field
    assert str(value) in str(err.value) and err.value.allowed


def test_a_mixed_batch_names_each_row_in_the_form_it_was_given():
    bad_axle = np.array(AXLE.to_vector())
    bad_axle[4] = 0.0  # rear.gas_volume_m3
    with pytest.raises(ConfigError, match=r"designs\[1\]\.rear\.gas_volume_m3"):
        validate_designs(np.array([AXLE.to_vector(), bad_axle]))
    bad_corner = np.array(LEAK.to_vector())
    bad_corner[11] = 1.0  # rr.orifice_diameter_m: 1 m
    with pytest.raises(ConfigError, match=r"designs\[0\]\.rr\.orifice_diameter_m = 1\.0.*did you mean"):
        validate_designs(bad_corner)
    with pytest.raises(ConfigError, match=r"shape \(N, 6\).*or \(N, 12\)"):
        validate_designs(np.zeros((2, 7)))
    # forms mix in one batch; rows keep their order
    x = validate_designs([AXLE, LEAK, SuspensionDesign()])
    np.testing.assert_array_equal(x, [AXLE.corners().to_vector(), LEAK.to_vector(), CornerDesign().to_vector()])


def test_yaml_round_trip_of_both_forms(tmp_path):
    cfg = TwinConfig(vehicle=PAPER, design=LEAK, run=SHORT)
    path = tmp_path / "corner.yaml"
    dump_yaml(cfg, path)
    text = path.read_text()
    assert "rl:" in text and "front:" not in text
    assert load_yaml(path) == cfg
    # an axle-form file of earlier releases reads as the axle design's corners
    old = tmp_path / "axle.yaml"
    old.write_text("design:\n  front:\n    charge_pressure_pa: 7.0e6\n    gas_volume_m3: 2.85e-3\n    orifice_diameter_m: 3.0e-3\n"
                   "  rear:\n    charge_pressure_pa: 7.2e6\n    gas_volume_m3: 2.31e-3\n    orifice_diameter_m: 3.69e-3\n")
    assert load_yaml(old).design == AXLE.corners()
    # the dict forms: an axle-form section, a partial per-corner one, and the constructor
    assert CornerDesign.from_dict(AXLE.to_dict()) == AXLE.corners()
    assert CornerDesign.from_dict({"front": FRONT.to_dict()}) == CornerDesign(FRONT, FRONT)
    assert CornerDesign.from_dict({"rl": LEAK.rl.to_dict()}) == LEAK
    assert CornerDesign.from_dict(LEAK.to_dict()) == LEAK and SuspensionDesign.from_dict(AXLE.to_dict()) == AXLE
    assert TwinConfig(design=AXLE) == TwinConfig(design=AXLE.corners())  # the constructor takes the axle form too
    assert TwinConfig.from_dict(TwinConfig(design=LEAK).to_dict()).design == LEAK
    assert isinstance(TwinConfig().design, CornerDesign) and TwinConfig().design == BASELINE.corners()


# ----------------------------------------------------------------------------- physics per corner


def test_a_leaking_strut_is_stiffer_on_its_own_corner_as_the_closed_form_says():
    k0 = static_stiffness_n_m([SuspensionDesign(), LEAK], PAPER, GEOM)
    mg = np.asarray(PAPER.static_strut_load_n())
    pv = corner_designs(LEAK)[0, :, 0] * corner_designs(LEAK)[0, :, 1]
    np.testing.assert_allclose(k0[1], 1.4 * mg**2 / pv, rtol=1e-12)
    np.testing.assert_array_equal(k0[1, [0, 1, 3]], k0[0, [0, 1, 3]])
    assert k0[1, 2] / k0[0, 2] == pytest.approx(1 / 0.65, rel=1e-12)
    for corner in range(4):  # the kernel's strut of each corner has that corner's K0
        h = 1e-7
        f = strut_forces(np.array([-h, h]), 0.0, LEAK, PAPER, GEOM, corner)["force_n"]
        assert (f[1] - f[0]) / (2 * h) == pytest.approx(k0[1, corner], rel=1e-6)


def test_a_leaking_strut_changes_the_ride_on_its_corner_physically():
    run = RunConfig(duration_s=8.0, warmup_s=1.0)
    road = iso8608_road(RoadConfig(road_seed=2), PAPER, run).elevation_m
    sig = simulate([SuspensionDesign(), LEAK], road, PAPER, GEOM, run, full=True)
    # the run used each corner's own gas charge: the gas pressure follows eq. 7 with it
    mg = np.asarray(PAPER.static_strut_load_n())
    pv = corner_designs(LEAK)[0, :, 0] * corner_designs(LEAK)[0, :, 1]
    y = sig.group("deflection")[1]
    assert np.all(y < 0.8 * pv / mg) and not sig.group("contact").any()  # no stop: eq. 7 throughout
    expected = mg * (pv / (pv - mg * y)) ** 1.4 / GEOM.piston_area_m2
    np.testing.assert_allclose(sig.group("gas_pressure")[1], expected, rtol=1e-12)
    # stiffer rear-left: it deflects less and loads its tyre more; the diagonal (FR) takes up the warp
    m = ride_metrics(sig, PAPER, GEOM, run)
    intact, leak = m.select([0]), m.select([1])
    assert leak.deflection_rms_m[0, 2] < 0.9 * intact.deflection_rms_m[0, 2]
    assert leak.wheel_load_rms_n[0, 2] > intact.wheel_load_rms_n[0, 2]
    assert leak.deflection_rms_m[0, 1] > 1.1 * intact.deflection_rms_m[0, 1]
    # a stiffer rear-left means less gas travel before its bump stop (0.8 of the collapse travel)
    p = pack_parameters([SuspensionDesign(), LEAK], PAPER, GEOM)
    assert p[1].tolist() != p[0].tolist()
    np.testing.assert_array_equal(static_stiffness_n_m(LEAK, PAPER, GEOM)[0, [0, 1, 3]],
                                  static_stiffness_n_m(SuspensionDesign(), PAPER, GEOM)[0, [0, 1, 3]])


def test_topped_out_is_per_corner_and_names_the_corner():
    over = CornerDesign(rl=StrutDesign(charge_pressure_pa=7e6))  # above p_b = 6.51 MPa of RL only
    assert topped_out(over, PAPER, SMALL_PISTON).tolist() == [[False, False, True, False]]
    assert topped_out(AXLE, PAPER, SMALL_PISTON).tolist() == [[True, True, True, True]]
    with pytest.raises(InfeasibleDesignError, match=r"designs\[1\]\.rl\.charge_pressure_pa = 7000000\.0.*p_b = 6\.511e\+06"):
        pack_parameters([CornerDesign(), over], PAPER, SMALL_PISTON)
    with pytest.raises(InfeasibleDesignError, match=r"designs\[0\]\.front\.charge_pressure_pa"):
        pack_parameters(AXLE, PAPER, SMALL_PISTON)  # the axle form is named as it was given
    with pytest.raises(InfeasibleDesignError, match=r"params\.rl\.charge_pressure_pa"):
        check_design(over, PAPER, SMALL_PISTON, table2=True, prefix="params.")
    with pytest.raises(ConfigError, match=r"designs\[2\]\.fr\.gas_volume_m3"):
        check_design(CornerDesign(fr=StrutDesign(gas_volume_m3=1e-3)), PAPER, GEOM, table2=True, prefix="designs[2].")
    assert check_design(over, PAPER, SMALL_PISTON, table2=True, topped_out_ok=True) is over
    assert check_design(AXLE, PAPER, GEOM, table2=True) is AXLE
    # the fitness of a topped-out design ranks by its worst corner, whatever the form
    pb = PAPER.static_strut_load_n()[2] / SMALL_PISTON.piston_area_m2
    fit = topped_out_fitness([over, AXLE], PAPER, SMALL_PISTON)
    assert fit[0] == topped_out_fitness(np.array(over.to_vector()), PAPER, SMALL_PISTON)[0] >= 2e6
    assert fit[1] == topped_out_fitness(np.array(AXLE.to_vector()), PAPER, SMALL_PISTON)[0] > fit[0]
    # precharge rows: one per corner, a leaking or over-charged strut on its own row
    rows = precharge_rows(over, PAPER, SMALL_PISTON)
    assert tuple(r.name for r in rows) == PRECHARGE_NAMES == tuple(f"precharge_{k}" for k in CORNER_KEYS)
    assert [r.satisfied for r in rows] == [True, True, False, True] and rows[2].value == 7e6
    assert rows[2].limit == pb and rows[0].limit == PAPER.static_strut_load_n()[0] / SMALL_PISTON.piston_area_m2
    assert [r.satisfied for r in precharge_rows(SuspensionDesign(), PAPER, SMALL_PISTON)] == [True] * 4
    # the live diagnostics show each strut against its own static pressure
    s = strut_statuses("hp_twin/twin/simulator", over, TwinConfig(strut=SMALL_PISTON))
    assert [x.name for x in s] == [f"hp_twin/twin/simulator/struts/{k}" for k in CORNER_KEYS]
    assert [x.hardware_id for x in s] == [f"strut_{k}" for k in CORNER_KEYS]
    assert [x.level for x in s] == [OK, OK, ERROR, OK] and s[2].message.startswith("topped out: precharge 7 MPa")
    assert s[2].values["charge_pressure_pa"] == 7e6 and s[0].values["charge_pressure_pa"] == 5e6
    assert s[2].values["static_pressure_pa"] == rows[2].limit
    assert {x.level for x in strut_statuses("sim", AXLE, TwinConfig())} == {OK}


def test_scoring_accepts_either_form_and_tops_out_per_corner():
    cfg = TwinConfig(strut=SMALL_PISTON, run=SHORT)
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    base = baseline_metrics(road, cfg)
    ok = CornerDesign(rl=StrutDesign(3.25e6))
    over = CornerDesign(rr=StrutDesign(6.6e6))
    a = evaluate_batch([ok, over, BASELINE], road, cfg, base)
    assert a.simulated.tolist() == [True, False, True] and a.fitness[2] == 1.0
    assert a.fitness[1] == topped_out_fitness(over, cfg.vehicle, cfg.strut)[0] >= 2e6
    b = evaluate_batch(np.array([ok.to_vector(), over.to_vector(), BASELINE.corners().to_vector()]), road, cfg, base)
    np.testing.assert_array_equal(a.fitness, b.fitness)
    assert assess([ok, over, BASELINE], a.metrics, base, cfg).fitness.tolist() == a.fitness.tolist()


# ----------------------------------------------------------------------------- bit for bit


def test_axle_design_equals_its_corner_design_bit_for_bit():
    cfg = TwinConfig(run=SHORT)
    road = iso8608_road(RoadConfig(road_seed=5), cfg.vehicle, cfg.run)
    rng = np.random.default_rng(7)
    lo, hi = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2), np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    x6 = lo + (hi - lo) * rng.random((5, 6))
    x12 = np.array([SuspensionDesign.from_vector(x).corners().to_vector() for x in x6])
    np.testing.assert_array_equal(pack_parameters(x6, cfg.vehicle, cfg.strut), pack_parameters(x12, cfg.vehicle, cfg.strut))
    # full telemetry
    s6 = simulate(x6, road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    s12 = simulate(x12, road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    assert s6.data.tobytes() == s12.data.tobytes()
    # metrics and fitness, arrays and objects
    m6 = evaluate_designs(x6, road.elevation_m, cfg.vehicle, cfg.strut, cfg.run)
    m12 = evaluate_designs([CornerDesign.from_vector(x) for x in x12], road.elevation_m, cfg.vehicle, cfg.strut, cfg.run)
    assert [m6.row(i) for i in range(5)] == [m12.row(i) for i in range(5)]
    base = baseline_metrics(road, cfg)
    f6, f12 = evaluate_batch(x6, road, cfg, base).fitness, evaluate_batch(x12, road, cfg, base).fitness
    assert f6.tobytes() == f12.tobytes()
    # constraint tables: the same rows, both corners of an axle equal
    d6, d12 = SuspensionDesign.from_vector(x6[0]), CornerDesign.from_vector(x12[0])
    assert constraint_rows(m6, 0, d6, cfg.vehicle, cfg.strut) == constraint_rows(m12, 0, d12, cfg.vehicle, cfg.strut)
    assert tuple(r.name for r in constraint_rows(m6, 0, d6, cfg.vehicle, cfg.strut)) == CONSTRAINT_NAMES
    # an episode in chunks, and the live twin, of the two forms
    c6, c12 = dataclasses.replace(cfg, design=d6.corners()), dataclasses.replace(cfg, design=d12)
    e6, e12 = Episode(d6, c6, road, 777, full=True), Episode(d12, c12, road, 777, full=True)
    rows6 = np.concatenate([c.rows for c in e6])
    rows12 = np.concatenate([c.rows for c in e12])
    assert rows6.tobytes() == rows12.tobytes() == s6.data[0].tobytes()
    assert e6.metrics().row(0) == e12.metrics().row(0) == m6.row(0)
    scores = []
    for d in (d6, d12):
        twin = LiveTwin(cfg, d, Scorer())
        out = [twin.feed(k, cfg.run.step_s, z) for k, z in enumerate(road.elevation_m)]
        live_rows = np.array([o.sample.row for o in out if o.sample is not None])
        assert live_rows.tobytes() == s6.data[0].tobytes()
        scores.append(next(o.score for o in out if o.score is not None))
    assert scores[0].metrics.row(0) == scores[1].metrics.row(0) and scores[0].objective == scores[1].objective
    assert scores[0].constraints == scores[1].constraints
    assert strut_statuses("s", d6, cfg) == strut_statuses("s", d12, cfg)
