"""The README's and the docs pages' commands, as the tests read them: every line of their
fenced ``bash`` blocks (the one block for a full ROS 2 install, ``source /opt/ros/...``, left
out) and every inline ``ros2_ws/hp-twin ...`` code span that is a command (not a syntax line
with ``...``, ``[`` or placeholders such as ``CMD``)."""

from __future__ import annotations

import re
from pathlib import Path

from nodes_support import REPO

README = REPO / "README.md"
#: The pages whose commands run: the README, then docs/*.md by name (not docs/reference/, generated).
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]


def page_commands(page: Path) -> list[str]:
    """The commands of one page, in its order."""
    text = page.read_text()
    commands: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        if "source /opt/ros/" in block:
            continue  # the full-ROS block: not run here
        for line in block.splitlines():
            line = re.sub(r"\s+#\s.*$", "", line).strip()
            if line and not line.startswith("#"):
                commands.append(line)
    for inline in re.findall(r"`(ros2_ws/hp-twin [^`]+)`", text):
        if inline not in commands and not re.search(r"\.\.\.|\[|\b[A-Z]{3,}\b", inline):  # not a syntax line
            commands.append(inline)
    return commands


def readme_commands() -> list[str]:
    """Every distinct command of the README and the docs pages, in their order."""
    commands: list[str] = []
    for page in PAGES:
        commands += [c for c in page_commands(page) if c not in commands]
    return commands
