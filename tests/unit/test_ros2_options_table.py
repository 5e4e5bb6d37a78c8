"""docs/ros2-commands.md's table of ros2 options runs as it says: the example of every row is
parsed by the command it names (nothing is started), a supported, accepted or hp row is taken,
a refused row ends with one line on stderr naming the option and exit 2; and every option our
parsers take, and every ros2 option they refuse, has its row."""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
from nodes_support import REPO

pytestmark = pytest.mark.ros

PAGE = REPO / "docs" / "ros2-commands.md"
STATUSES = ("supported", "accepted", "hp", "refused")


def rows() -> list[tuple[str, str, str, str]]:
    """(ros2 cell, example, status, notes) of every table row."""
    out = []
    for line in PAGE.read_text().splitlines():
        if not line.startswith("| ") or line.startswith("| ros2 |") or line.startswith("|---"):
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        assert len(cells) == 4, line
        example = re.fullmatch(r"`(hp-twin [^`]+)`", cells[1])
        assert example, f"no example command: {line}"
        assert cells[2] in STATUSES, line
        out.append((cells[0], example.group(1), cells[2], cells[3]))
    return out


ROWS = rows()


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    import yaml

    from hp_bag.writer import BagWriter

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        t = w.add_topic("/twin/road", "std_msgs/msg/String", schema_text="string data\n", type_hash="")
        for k in range(5):
            w.write(t, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 10**9 + k)
    (tmp_path / "qos.yaml").write_text("/twin/road: {reliability: best_effort}\n")
    (tmp_path / "meta.yaml").write_text("name: pit 3\n")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"/twin/simulator": {"ros__parameters": {"duration_s": 6.0}}}))
    return {"BAG": str(bag), "QOS": str(tmp_path / "qos.yaml"), "META": str(tmp_path / "meta.yaml"),
            "PARAMS": str(tmp_path / "params.yaml")}


def run_example(argv: list[str]) -> int:
    """Parse (never run) one example; its exit code."""
    from hp_bag.cli import main as bag_main
    from hp_bag.player import play_options
    from hp_bag.recorder import record_settings
    from hp_bringup.launch import main as launch_main
    from hp_live import ros2cli

    try:
        if argv[1] == "launch":
            assert "--print" in argv or "-p" in argv or "--show-args" in argv or any(
                a in argv for a in ("-d", "--launch-prefix", "--launch-prefix-filter")), argv  # never started
            return launch_main(argv[2:])
        if argv[1:3] == ["bag", "record"]:
            record_settings(argv[3:])
            return 0
        if argv[1:3] == ["bag", "play"]:
            play_options(argv[3:])
            return 0
        if argv[1] == "bag":
            return bag_main(argv[2:])
        ros = argv[3:] if argv[1:3] == ["exec", "hp-ros2"] else argv[1:]
        args = ros2cli._parser().parse_args(ros)
        ros2cli.prepare(args)
        return 0
    except SystemExit as exc:
        return int(exc.code or 0)
    except ValueError as exc:
        import sys

        print(f"error: {exc}", file=sys.stderr)
        return 2


@pytest.mark.parametrize("ros2, example, status, notes", ROWS, ids=[r[1][8:60] for r in ROWS])
def test_a_row_of_the_table_runs_as_it_says(ros2: str, example: str, status: str, notes: str,
                                             files: dict[str, str], capsys: Any, monkeypatch: Any) -> None:
    monkeypatch.chdir(REPO)
    argv = [re.sub(r"\b(BAG|QOS|META|PARAMS)\b", lambda m: files[m.group(1)], a) for a in shlex.split(example)]
    code = run_example(argv)
    err = capsys.readouterr().err
    if status == "refused":
        assert code == 2, f"{example}: exit {code}"
        assert len(err.strip().splitlines()) == 1, err
        named = [a for a in argv if a.startswith("-") and a in ros2] or [w for w in ("convert", "list") if w in argv]
        assert named and named[0] in err, (named, err)
    else:
        assert code == 0, f"{example}: exit {code}: {err}"


def _options(parser: argparse.ArgumentParser) -> set[str]:
    found = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found |= _options(sub)
        found |= {s for s in action.option_strings if s not in ("-h", "--help")}
    return found


def test_every_option_of_our_parsers_and_every_refused_one_has_its_row() -> None:
    from hp_bag import player, recorder
    from hp_bringup import launch
    from hp_live import ros2cli

    text = PAGE.read_text()
    cells = " ".join(f"{r} {e} {n}" for r, e, _, n in ROWS)
    for parser in (recorder._parser(), player._parser(), launch._parser(), ros2cli._parser()):
        missing = sorted(o for o in _options(parser) if not re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", cells))
        assert not missing, f"{parser.prog}: no row for {missing}"
    refused = {o for r, _, s, _ in ROWS if s == "refused" for o in re.findall(r"`?(-{1,2}[\w-]+)", r)}
    for table in (recorder.REFUSED_OPTIONS, player.REFUSED_OPTIONS, launch.REFUSED_OPTIONS):
        for flags in table:
            assert set(flags) <= refused, f"{flags} has no refused row"
    assert "## ros2 launch" in text and "## ros2 bag" in text and "## ros2 topic" in text
