"""Every command-line entry point refuses bad input in one line with exit code 2: no
traceback, nothing started, nothing written.

Each case calls the console script's ``main`` in this process, as its script does, in a
scratch directory: the refusal comes before any of them starts ROS spinning (a node's
``run_node`` returns 2 from the node's constructor, or before it initialises rclpy), so no
process is needed. Output is read at the file descriptors (rcl's logger writes there).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

BAD_YAML = "vehicle: [1, 2\n"
BAD_PARAMS = "simulator:\n  ros__parameters:\n    duration_s: [1\n"
GOOD_ROAD = "time_s,z_fl_m,z_fr_m,z_rl_m,z_rr_m\n0,0,0,0,0\n20,0,0,0,0\n"
SEMICOLON_ROAD = GOOD_ROAD.replace(",", ";")

#: (id, command, expected text in the one error line)
RETUNE = ["--road-class", "C", "--empty-sprung-mass-kg", "30000", "--out", "o"]
CASES = [
    ("sim_run_missing_config", ["hp-sim-run", "--config", "missing.yaml"], "missing.yaml"),
    ("sim_run_malformed_config", ["hp-sim-run", "--config", "bad.yaml"], "bad.yaml:2"),
    ("sim_run_pa_in_mpa_typed_as_pa", ["hp-sim-run", "--config", "slip.yaml"], "did you mean 5 MPa"),
    ("sim_run_missing_road_csv", ["hp-sim-run", "--road-csv", "missing.csv"], "--road-csv = 'missing.csv'"),
    ("sim_run_semicolon_road_csv", ["hp-sim-run", "--road-csv", "semi.csv"], "semi.csv:1 delimiter"),
    ("sim_run_json_into_missing_dir", ["hp-sim-run", "--duration-s", "3", "--json", "no/such/dir.json"], "--json"),
    ("sim_run_bad_step", ["hp-sim-run", "--step-s", "0"], "step_s = 0.0"),
    ("main_road_class_z", ["main", "--road-class", "Z"], "--road-class"),
    ("main_duration_1_s", ["main", "--duration-s", "1"], "--duration-s"),
    ("main_existing_out", ["main", "--out", "existing"], "already exists"),
    ("main_empty_algorithms", ["main", "--algorithms", ","], "--algorithms"),
    ("study_empty_algorithms", ["hp-study", "--algorithms", ","], "algorithm"),
    ("score_missing_bag", ["hp-score", "missing.mcap"], "missing.mcap"),
    ("score_not_mcap", ["hp-score", "semi.csv"], "not an MCAP file"),
    ("report_missing_bag", ["hp-report", "missing"], "missing"),
    ("play_missing_bag", ["hp-play", "missing"], "missing"),
    ("record_existing_out", ["hp-record", "--out", "existing"], "already exists"),
    ("retune_missing_config", ["hp-retune", "--config", "missing.yaml", *RETUNE], "missing.yaml"),
    ("retune_empty_mass_in_tonnes", ["hp-retune", "--config", "truck.yaml", "--road-class", "C",
                                     "--empty-sprung-mass-kg", "30", "--out", "o"], "did you mean 30 t"),
    ("retune_negative_roughness", ["hp-retune", "--config", "truck.yaml", "--roughness-m3", "-1",
                                   "--empty-sprung-mass-kg", "30000", "--out", "o"], "roughness_m3 = -1.0"),
    ("retune_existing_out", ["hp-retune", "--config", "truck.yaml", "--road-class", "C", "--empty-sprung-mass-kg",
                             "30000", "--out", "existing"], "--out"),
    ("identify_missing_log", ["hp-identify", "missing.mcap", "--out", "out"], "missing.mcap: no such log"),
    ("identify_malformed_map", ["hp-identify", "semi.csv", "--map", "bad.yaml", "--out", "out"], "bad.yaml:2"),
    ("identify_not_the_csv_form", ["hp-identify", "semi.csv", "--out", "out"], "semi.csv:1 delimiter"),
    ("virtual_truck_bad_corner", ["hp-virtual-truck", "--charge-loss", "xx=0.3", "--mcap", "a.mcap"], "--charge-loss"),
    ("node_unknown_argument", ["simulator", "--bogus"], "unknown argument '--bogus'"),
    ("node_missing_params_file", ["simulator", "--ros-args", "--params-file", "missing.yaml"], "missing.yaml"),
    ("node_malformed_params_file", ["road", "--ros-args", "--params-file", "badp.yaml"], "not YAML"),
    ("node_malformed_remap", ["optimizer", "--ros-args", "-r"], "-r"),
    ("node_parameter_typo", ["simulator", "--ros-args", "-p", "duraton_s:=20"], "did you mean 'duration_s'"),
    ("node_parameter_out_of_range", ["road", "--ros-args", "-p", "duration_s:=-1"], "duration_s = -1"),
    ("node_parameter_wrong_type", ["optimizer", "--ros-args", "-p", "generations:=many"], "generations = 'many'"),
    ("node_parameters_that_clash", ["simulator", "--ros-args", "-p", "duration_s:=1.0"], "warmup_s"),
]

#: The ``main`` of each command (module, function); nodes take their program name first.
MAINS = {
    "hp-sim-run": ("hp_sim.cli", "main"),
    "main": ("hp_bringup.main_job", "main"),
    "hp-study": ("hp_optimizer.study", "main"),
    "hp-score": ("hp_ros.telemetry.score", "main"),
    "hp-report": ("hp_bringup.analysis", "main"),
    "hp-play": ("hp_bag.player", "main"),
    "hp-record": ("hp_bag.recorder", "main"),
    "hp-retune": ("hp_optimizer.retune", "main"),
    "hp-identify": ("hp_ident.cli", "identify_main"),
    "hp-virtual-truck": ("hp_ident.cli", "virtual_truck_main"),
}
NODES = ("simulator", "road", "optimizer")


@pytest.fixture
def scratch(tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Path:
    """A scratch working directory with the files the cases refer to (and this module's ROS domain)."""
    (tmp_path / "bad.yaml").write_text(BAD_YAML)
    (tmp_path / "badp.yaml").write_text(BAD_PARAMS)
    (tmp_path / "slip.yaml").write_text("design:\n  front:\n    charge_pressure_pa: 5.0\n")
    (tmp_path / "semi.csv").write_text(SEMICOLON_ROAD)
    (tmp_path / "truck.yaml").write_text("vehicle:\n  sprung_mass_kg: 51200.0\n")
    (tmp_path / "existing").mkdir()  # an earlier run's folder (an empty folder would be taken)
    (tmp_path / "existing" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def command(argv: list[str]) -> Callable[[], int]:
    """The call of the console script ``argv[0]`` with the rest of ``argv``, as its script makes it."""
    head, rest = argv[0], argv[1:]
    if head in NODES:
        main = importlib.import_module(f"hp_ros.nodes.{head}_node").main
        return lambda: int(main([head, *rest]))
    module, name = MAINS[head]
    main = getattr(importlib.import_module(module), name)
    return lambda: int(main(rest))


def exit_code(call: Callable[[], int]) -> int:
    try:
        return call()
    except SystemExit as exc:  # argparse's refusals
        return int(exc.code or 0)


@pytest.mark.parametrize("argv, expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(scratch: Path, argv: list[str], expected: str,
                                          capfd: pytest.CaptureFixture[str]) -> None:
    import rclpy

    before = sorted(p.name for p in scratch.rglob("*"))
    code = exit_code(command(argv))
    captured = capfd.readouterr()
    out = captured.out + captured.err
    errors = [line for line in out.splitlines() if "error" in line.lower() or "cannot start" in line]
    assert code == 2, out
    assert "Traceback" not in out, out
    assert len(errors) == 1 and expected in errors[0], out
    assert sorted(p.name for p in scratch.rglob("*")) == before  # nothing written
    assert not rclpy.ok()  # nothing left running


@pytest.mark.parametrize("node", NODES)
def test_node_help_lists_every_parameter_and_starts_nothing(node: str, capfd: pytest.CaptureFixture[str]) -> None:
    """``--help`` prints the node's parameters and exits 0 before ROS starts (a node that started
    instead, the optimiser, would wait for simulators)."""
    import rclpy

    module = importlib.import_module(f"hp_ros.nodes.{node}_node")
    specs = module.COMMON + module.design_specs(True) if node == "simulator" else module.PARAMETERS
    assert module.main([node, "--help"]) == 0
    out = capfd.readouterr().out
    assert out.startswith(f"usage: {node} ") and "ready" not in out
    assert not rclpy.ok()  # ROS not started
    listed = [line.split(" = ")[0].strip() for line in out.splitlines() if line.startswith("  ") and " = " in line
              and not line.startswith("      ")]
    assert listed == [s.name for s in specs]
    for spec in specs:  # each with its description, unit and allowed values
        assert spec.description() in out
