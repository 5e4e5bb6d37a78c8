"""hp-virtual-truck's options: a fault out of its range and an output where no folder should be
made are refused in one line naming the option, the value and what is allowed (exit 2),
before anything is simulated or written."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest

from hp_ident.cli import virtual_truck_main


@pytest.mark.parametrize(("option", "value", "allowed"), [
    ("--charge-loss", "rl=1.5", "CORNER=FRACTION with CORNER one of fl, fr, rl, rr and FRACTION (the share of p_a V_a "
                                "lost) in [0, 1)"),
    ("--charge-loss", "rl=-0.5", "CORNER=FRACTION with CORNER one of fl, fr, rl, rr and FRACTION (the share of p_a V_a "
                                 "lost) in [0, 1)"),
    ("--charge-loss", "rl=1", "FRACTION (the share of p_a V_a lost) in [0, 1)"),
    ("--charge-loss", "rl=nan", "FRACTION (the share of p_a V_a lost) in [0, 1)"),
    ("--charge-loss", "xl=0.3", "CORNER one of fl, fr, rl, rr"),
    ("--orifice-mm", "fr=0", "CORNER=MM with CORNER one of fl, fr, rl, rr and MM (the orifice diameter in mm) in [0.1, 50]"),
    ("--orifice-mm", "fr=60", "MM (the orifice diameter in mm) in [0.1, 50]"),
    ("--orifice-mm", "fr=3.5mm", "MM (the orifice diameter in mm) in [0.1, 50]"),
])
def test_a_fault_out_of_its_range_is_refused_naming_the_option(option: str, value: str, allowed: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "truck.mcap"
    assert virtual_truck_main([option, value, "--mcap", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hp-virtual-truck: error: {option} = {value!r} is invalid; allowed: ") and allowed in err, err
    assert len(err.splitlines()) == 1 and not out.exists()


def test_a_corner_given_twice_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert virtual_truck_main(["--charge-loss", "rl=0.2", "rl=0.3", "--mcap", str(tmp_path / "t.mcap")]) == 2
    assert "each corner once (rl is given twice)" in capsys.readouterr().err


def test_an_output_folder_is_made_only_under_an_existing_one_and_never_in_the_root(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    deep = tmp_path / "no" / "such" / "x.csv"
    assert virtual_truck_main(["--csv", str(deep)]) == 2
    err = capsys.readouterr().err
    assert err == (f"hp-virtual-truck: error: --csv = '{deep}' is invalid; allowed: a path in an existing folder, or in a "
                   f"new folder directly under an existing one ({tmp_path / 'no'} does not exist)\n"), err
    assert not (tmp_path / "no").exists()
    top = Path("/") / f"hp-twin-test-{uuid.uuid4().hex[:8]}"
    try:
        assert virtual_truck_main(["--duration-s", "2", "--mcap", str(top / "x.mcap")]) == 2
        err = capsys.readouterr().err
        assert err == (f"hp-virtual-truck: error: --mcap = '{top / 'x.mcap'}' is invalid; allowed: a path in an existing "
                       f"folder, or in a new folder directly under an existing one ({top} does not exist, and no folder "
                       f"is made in the filesystem root)\n"), err
        assert not top.exists()
    finally:
        if top.exists():
            for p in top.iterdir():
                p.unlink()
            top.rmdir()
    new = tmp_path / "new" / "truck.csv"  # one new folder under an existing one: made
    assert virtual_truck_main(["--duration-s", "2", "--ideal", "--csv", str(new)]) == 0
    assert new.is_file() and "wrote " in capsys.readouterr().out
