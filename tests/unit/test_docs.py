"""The reference pages of docs/reference/ are what the code says now: regenerated
(``python -m hp_bringup.docs``), each is the file on disk, byte for byte; and they cover every
node, every hp_msgs interface and every command. The README starts with its two commands and
stays short; every link of the pages leads to a file (their commands run in
tests/process/test_readme.py)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from docs_support import PAGES, README, page_commands
from nodes_support import REPO

pytestmark = pytest.mark.ros


def test_the_reference_pages_are_generated_from_the_code_and_up_to_date() -> None:
    from hp_bringup.docs import REFERENCE_DIR, main, pages

    generated = pages()
    assert sorted(generated) == sorted(p.name for p in REFERENCE_DIR.glob("*.md"))
    stale = [name for name, text in generated.items() if (REFERENCE_DIR / name).read_text() != text]
    assert not stale, f"docs/reference/{stale}: out of date; run ros2_ws/hp-twin exec python -m hp_bringup.docs"
    assert main(["--check"]) == 0
    parameters, messages, cli = generated["parameters.md"], generated["messages.md"], generated["cli.md"]
    for package, node in (("hp_ros", "road"), ("hp_ros", "simulator"), ("hp_ros", "optimizer"),
                          ("hp_ros", "virtual_truck"), ("hp_ros", "strut_monitor"), ("hp_live", "foxglove_bridge"),
                          ("hp_live", "strut_health_page")):
        assert f"### `{node}` ({package})" in parameters and f"## `hp-twin run {package} {node}`" in cli
    assert "| `fl.charge_pressure_pa` | `5e+06` | Pa |" in parameters
    for kind in ("msg", "srv", "action"):
        for path in (REPO / "hp_msgs" / kind).glob(f"*.{kind}"):
            assert f"## `hp_msgs/{kind}/{path.stem}`" in messages
    for command in ("hp-twin main", "hp-twin launch", "hp-twin bag record", "hp-twin topic pub", "hp-identify"):
        assert f"## `{command}" in cli


def test_a_stale_page_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hp_bringup.docs import main

    assert main(["--out", str(tmp_path)]) == 0
    (tmp_path / "messages.md").write_text("old\n")
    assert main(["--check", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "out of date in" in err and "messages.md" in err and "cli.md" not in err


def test_the_readme_lists_its_two_commands_first_and_stays_short() -> None:
    commands = page_commands(README)
    assert commands[:2] == ["ros2_ws/hp-twin main", "ros2_ws/hp-twin test"]
    assert len(README.read_text().splitlines()) <= 150
    full = [b for p in PAGES for b in re.findall(r"```bash\n(.*?)```", p.read_text(), re.S) if "source /opt/ros/" in b]
    assert len(full) == 1 and "colcon build" in full[0]
    for page in PAGES:  # every page a link leads to exists
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", page.read_text()):
            assert (page.parent / target).exists(), f"{page.name}: a link to {target}, which does not exist"


def test_every_test_file_the_pages_and_the_code_name_exists() -> None:
    """A test or benchmark file named in a page or in a docstring of the code or the tests (say,
    where a behaviour is tested) is a file of the repository: merging or moving a test renames it
    everywhere."""
    sources = [*PAGES, *(p for root in ("tests", "hp_sim", "hp_optimizer", "ros2_ws/src")
                         for p in (REPO / root).rglob("*.py") if "node_modules" not in p.parts)]
    named = {(src.relative_to(REPO), m) for src in sources for m in re.findall(r"\btests/[\w/]+\.(?:py|mjs)\b", src.read_text())}
    missing = sorted(f"{src}: {name}" for src, name in named if not (REPO / name).is_file())
    assert not missing, "named but not in the repository:\n" + "\n".join(missing)
