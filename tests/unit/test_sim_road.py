"""ISO 8608 road generator and CSV road input."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from hp_sim.config import ConfigError, RoadConfig, RunConfig, StrutGeometry, SuspensionDesign, VehicleParams
from hp_sim.integrator import simulate
from hp_sim.road import coherence, iso8608_road, load_road_csv, ou_path, save_road_csv

PAPER = VehicleParams.preset("paper")


def test_class_c_spatial_psd_level_and_slope_match_iso8608():
    run = RunConfig(duration_s=400.0, warmup_s=0.0)
    spectra = []
    for seed in range(6):
        z = iso8608_road(RoadConfig(road_seed=seed), PAPER, run).elevation_m
        n, psd = welch(z[:, 0], fs=1.0 / (20.0 * run.step_s), nperseg=2**14)  # cycles/m, m^3
        spectra.append(psd)
    psd = np.mean(spectra, axis=0)
    edges = np.geomspace(0.03, 2.5, 25)
    nb = np.array([math.exp(np.mean(np.log(n[(n >= lo) & (n < hi)]))) for lo, hi in zip(edges[:-1], edges[1:])])
    pb = np.array([psd[(n >= lo) & (n < hi)].mean() for lo, hi in zip(edges[:-1], edges[1:])])
    slope, intercept = np.polyfit(np.log(nb / 0.1), np.log(pb), 1)
    assert slope == pytest.approx(-2.0, abs=0.05)
    assert math.exp(intercept) == pytest.approx(256e-6, rel=0.05)


def test_class_c_elevation_rms_is_20_mm():
    cfg = RoadConfig()
    assert cfg.std_m == pytest.approx(0.020, rel=0.01)  # pi n0^2 Gq / (2 n1)
    run = RunConfig(duration_s=2000.0, warmup_s=0.0)
    z = iso8608_road(cfg, PAPER, run).elevation_m
    assert np.std(z) == pytest.approx(0.020, rel=0.05)


def test_rear_wheel_sees_front_track_delayed_exactly():
    run = RunConfig(duration_s=5.0, warmup_s=0.0)
    z = iso8608_road(RoadConfig(road_seed=3), PAPER, run).elevation_m
    lag = round(PAPER.wheelbase_m / 20.0 / run.step_s)
    assert lag == 270
    np.testing.assert_array_equal(z[lag:, 2], z[:-lag, 0])
    np.testing.assert_array_equal(z[lag:, 3], z[:-lag, 1])
    # a delay that is not a whole number of steps is still exact: the rear samples are
    # the same track at t - delay, so they sit on the OU bridge between the two
    # neighbouring front samples, whose spread is sigma sqrt(2 alpha h s (1 - s))
    run2 = RunConfig(step_s=7e-4, duration_s=7.0, warmup_s=0.0)
    z2 = iso8608_road(RoadConfig(road_seed=3), PAPER, run2).elevation_m
    t = np.arange(run2.n_steps + 1) * run2.step_s
    delay = PAPER.wheelbase_m / 20.0
    ok = t - delay >= 0
    resid = z2[ok, 2] - np.interp(t[ok] - delay, t, z2[:, 0])
    s = (delay / run2.step_s) % 1.0
    alpha, sigma = 2 * math.pi * 0.01 * 20.0, RoadConfig().std_m
    bridge = sigma * math.sqrt(2 * alpha * run2.step_s * s * (1 - s))
    assert np.sqrt(np.mean(resid**2)) == pytest.approx(bridge, rel=0.1)


def test_same_seed_same_road_and_different_seed_different_road():
    run = RunConfig(duration_s=3.0, warmup_s=0.0)
    a = iso8608_road(RoadConfig(road_seed=5), PAPER, run).elevation_m
    b = iso8608_road(RoadConfig(road_seed=5), PAPER, run).elevation_m
    c = iso8608_road(RoadConfig(road_seed=6), PAPER, run).elevation_m
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    assert np.abs(a[:, 0] - a[:, 1]).max() > 1e-3  # independent left and right tracks


def test_identical_left_and_right_tracks_give_zero_roll():
    run = RunConfig(duration_s=4.0, warmup_s=0.0)
    z = iso8608_road(RoadConfig(road_seed=2), PAPER, run).elevation_m
    z[:, 1], z[:, 3] = z[:, 0], z[:, 2]
    sig = simulate(SuspensionDesign(), z, PAPER, StrutGeometry(), run)
    pitch = np.abs(sig.channel("pitch_rad")).max()
    assert pitch > 1e-4
    # left and right run the same arithmetic; only the kernels' fused multiply-adds (one
    # rounding of an exact product where a plain sum rounds twice) tell them apart: the roll
    # stays at rounding level, twelve orders of magnitude below the pitch (5e-18 rad here)
    assert np.abs(sig.channel("roll_rad")).max() <= 1e-12 * pitch


def test_ou_path_exact_variance_and_correlation_on_irregular_grid():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.01, 0.5, size=200_001))
    x = ou_path(t, 1.3, 0.7, rng)
    assert np.std(x) == pytest.approx(0.7, rel=0.03)
    dt = np.diff(t)
    lag1 = np.mean(x[1:] * x[:-1] / np.exp(-1.3 * dt)) / 0.49
    assert lag1 == pytest.approx(1.0, rel=0.05)


def test_correlated_tracks_follow_isotropic_coherence():
    assert coherence(np.array([0.0]), 2.3)[0] == 1.0
    coh = coherence(np.array([0.01, 0.1, 1.0]), 2.3)
    assert np.all(np.diff(coh) < 0) and 0 < coh[-1] < 0.05
    run = RunConfig(duration_s=200.0, warmup_s=0.0)
    z = iso8608_road(RoadConfig(road_seed=1, correlated_tracks=True), PAPER, run).elevation_m
    zi = iso8608_road(RoadConfig(road_seed=1), PAPER, run).elevation_m
    # low frequencies dominate the elevation, and there the tracks are nearly coherent
    assert np.corrcoef(z[:, 0], z[:, 1])[0, 1] > 0.8
    assert abs(np.corrcoef(zi[:, 0], zi[:, 1])[0, 1]) < 0.5
    assert np.std(z[:, 1]) == pytest.approx(np.std(z[:, 0]), rel=0.25)


def test_csv_round_trip_and_resampling(tmp_path):
    run = RunConfig(duration_s=2.0, warmup_s=0.0)
    road = iso8608_road(RoadConfig(road_seed=4), PAPER, run)
    path = tmp_path / "road.csv"
    save_road_csv(road, path)
    back = load_road_csv(path, run)
    np.testing.assert_array_equal(back.elevation_m, road.elevation_m)
    # a coarse CSV is interpolated linearly onto the integrator grid
    coarse = tmp_path / "coarse.csv"
    coarse.write_text("time_s,z_fl_m,z_fr_m,z_rl_m,z_rr_m\n0,0,0,0,0\n1,0.01,0.02,0.03,0.04\n2,0,0,0,0\n")
    r = load_road_csv(coarse, run)
    np.testing.assert_allclose(r.elevation_m[500], [0.005, 0.01, 0.015, 0.02], rtol=1e-12)
    np.testing.assert_allclose(r.elevation_m[1000], [0.01, 0.02, 0.03, 0.04], rtol=1e-12)


H = "time_s,z_fl_m,z_fr_m,z_rl_m,z_rr_m\n"


@pytest.mark.parametrize(
    "text, field",
    [
        (H + "0,0,0,0,0\n1,0,0,0\n", ":3"),  # a short row, named by its file line
        (H + "0,0,0,0,0\n0,0,0,0,0\n3,0,0,0,0\n", ":3 time_s"),
        (H + "0,0,0,0,0\n1,0,0,0,0\n", "time_s span"),
        (H + "0,0,0,0,0\n2,0,nan,0,0\n3,0,0,0,0\n", ":3 z_fr_m"),
        (H + "0,0,0,0,0\n", "data rows"),
        ("0,0,0,0,0\n1,0,0,0,0\n2,0,0,0,0\n", "header line naming the columns"),
        (H + "0,0,0,0,0\n1,0,0,0,0\n2,0,0,0,0.03\n", ""),  # the control: this one loads
    ],
)
def test_bad_csv_is_rejected_with_the_offending_field(tmp_path, text, field):
    path = tmp_path / "road.csv"
    path.write_text(text)
    run = RunConfig(duration_s=2.0, warmup_s=0.0)
    if not field:
        assert load_road_csv(path, run).elevation_m[-1, 3] == pytest.approx(0.03)
        return
    with pytest.raises(ConfigError) as err:
        load_road_csv(path, run)
    assert field in str(err.value)


def test_csv_road_is_read_by_header_name_not_by_position(tmp_path):
    """A reordered header does not swap corners."""
    path = tmp_path / "road.csv"
    path.write_text("z_rr_m,time_s,z_fl_m,note_m,z_rl_m,z_fr_m\n"
                    "0.04,0,0.01,9,0.03,0.02\n0.04,2,0.01,9,0.03,0.02\n")
    z = load_road_csv(path, RunConfig(duration_s=2.0, warmup_s=0.0)).elevation_m
    np.testing.assert_array_equal(z[0], [0.01, 0.02, 0.03, 0.04])  # extra column ignored


def test_csv_time_in_milliseconds_is_refused_with_the_unit_named(tmp_path):
    path = tmp_path / "road.csv"
    path.write_text("time_ms,z_fl_m,z_fr_m,z_rl_m,z_rr_m\n0,0,0,0,0\n2000,0,0,0,0\n")
    with pytest.raises(ConfigError, match="missing: time_s.*'time_ms'"):
        load_road_csv(path, RunConfig(duration_s=2.0, warmup_s=0.0))


def test_csv_garbage_line_is_refused_with_its_file_line(tmp_path):
    path = tmp_path / "road.csv"
    path.write_text("# profiled 2026-11-02\n" + H + "0,0,0,0,0\n\n1,0,oops,0,0\n2,0,0,0,0\n")
    with pytest.raises(ConfigError) as err:
        load_road_csv(path, RunConfig(duration_s=2.0, warmup_s=0.0))
    assert f"{path}:5 z_fr_m = 'oops'" in str(err.value)  # file line 5, counting comment and blank lines


def test_csv_semicolon_file_is_refused_naming_the_delimiter(tmp_path):
    path = tmp_path / "road.csv"
    path.write_text(H.replace(",", ";") + "0;0;0;0;0\n2;0;0;0;0\n")
    with pytest.raises(ConfigError, match="delimiter = \"';'\".*allowed: commas"):
        load_road_csv(path, RunConfig(duration_s=2.0, warmup_s=0.0))


def test_csv_elevation_in_millimetres_is_refused(tmp_path):
    path = tmp_path / "road.csv"
    path.write_text(H + "0,0,0,0,0\n1,25,0,0,0\n2,0,0,0,0\n")
    with pytest.raises(ConfigError, match=":3 z_fl_m = 25.0.*mm given as m"):
        load_road_csv(path, RunConfig(duration_s=2.0, warmup_s=0.0))


@pytest.mark.parametrize("make, allowed", [(lambda d: d / "absent.csv", "an existing CSV file"),
                                           (lambda d: d, "not a directory")])
def test_csv_missing_file_or_directory_is_a_config_error(tmp_path, make, allowed):
    with pytest.raises(ConfigError, match=allowed):
        load_road_csv(make(tmp_path), RunConfig(duration_s=2.0, warmup_s=0.0))


def _union_road(road, vehicle, run):
    """A reference generator written another way (np.union1d of the front and rear grids, one
    draw of all the noise, a Python recursion): the road must equal it bit for bit."""
    n = run.n_steps
    k = np.arange(n + 1, dtype=float)
    delay = vehicle.wheelbase_m / road.speed_m_s / run.step_s
    if abs(delay - round(delay)) < 1e-9:
        delay = float(round(delay))
    grid = np.union1d(k, k - delay)
    alpha = 2.0 * math.pi * road.lowest_frequency_1_m * road.speed_m_s * run.step_s
    rng = np.random.default_rng(road.road_seed)
    tracks = []
    for _ in range(2):
        dt = np.diff(grid)
        phi = np.exp(-alpha * dt)
        noise = road.std_m * np.sqrt(-np.expm1(-2.0 * alpha * dt)) * rng.standard_normal(dt.size)
        x = np.empty(grid.size)
        x[0] = road.std_m * rng.standard_normal()
        for j in range(dt.size):
            x[j + 1] = phi[j] * x[j] + noise[j]
        tracks.append(x)
    front, rear = np.searchsorted(grid, k), np.searchsorted(grid, k - delay)
    left, right = tracks
    return np.stack([left[front], right[front], left[rear], right[rear]], axis=1)


@pytest.mark.parametrize("road, run", [
    (RoadConfig(), RunConfig()),  # the paper's road: a whole-step delay (270 steps)
    (RoadConfig(road_class="H", speed_m_s=100.0, road_seed=4), RunConfig(duration_s=3.0)),  # 54.000000000000007
    (RoadConfig(speed_m_s=17.3, road_seed=5), RunConfig(duration_s=7.0, step_s=7e-4, warmup_s=0.5)),  # 445.91
])
def test_the_road_is_the_union1d_road_bit_for_bit(road, run):
    np.testing.assert_array_equal(iso8608_road(road, PAPER, run).elevation_m, _union_road(road, PAPER, run))


@pytest.mark.parametrize("speed_m_s, bound", [(20.0, 64.0), (17.3, 120.0)])
def test_a_long_road_is_generated_within_a_memory_bound(speed_m_s, bound):
    """2 000 000 samples (max_run_samples): the road itself holds 40 B per sample (time and four
    wheels); the two tracks add 2 x 8 B per grid time (n + d times for a whole-step delay d, 2 n
    otherwise), their grid 8 B, index arrays 16 B when the delay is fractional. The generator
    with np.union1d peaked at 112 and 136 B per sample."""
    import tracemalloc

    run = RunConfig(duration_s=2000.0, warmup_s=0.0)
    tracemalloc.start()
    try:
        road = iso8608_road(RoadConfig(speed_m_s=speed_m_s), PAPER, run)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert road.elevation_m.shape == (run.n_steps + 1, 4)
    assert peak / (run.n_steps + 1) < bound
