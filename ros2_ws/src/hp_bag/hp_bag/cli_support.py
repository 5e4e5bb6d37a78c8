"""Command lines that speak ros2's words: the options of a ros2 command that ours does not
run are accepted by the parser only to be refused, with their name and what they do there."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

__all__ = ["ArgumentParser", "RefusedOption", "refuse_options", "usage_error"]


def usage_error(prog: str, text: str) -> NoReturn:
    """One line on stderr, exit code 2 (as argparse's own errors)."""
    print(f"{prog}: error: {text}", file=sys.stderr)
    raise SystemExit(2)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``prog: error: ...`` on stderr, exit code 2 (``--help``
    shows the usage)."""

    def error(self, message: str) -> NoReturn:
        usage_error(self.prog, message)


class RefusedOption(argparse.Action):
    """An option of the ros2 command that this one does not run: using it is an error naming it."""

    def __init__(self, option_strings: Sequence[str], dest: str, what: str = "", prog: str = "",
                 **kwargs: Any) -> None:
        self.what, self.prog = what, prog
        kwargs.setdefault("nargs", "?")
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        names = "/".join(self.option_strings)
        usage_error(self.prog or parser.prog, f"{names} ({self.what}) is not supported here")


def refuse_options(parser: argparse.ArgumentParser, options: Mapping[tuple[str, ...], str], prog: str) -> None:
    """Add each option (its flags -> what it does in ros2) as one that is refused when given."""
    for flags, what in options.items():
        parser.add_argument(*flags, action=RefusedOption, what=what, prog=prog, dest=f"refused_{flags[-1]}",
                            default=argparse.SUPPRESS)
