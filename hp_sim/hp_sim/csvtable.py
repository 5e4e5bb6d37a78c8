"""Numeric CSV tables read by header name, with errors that point at the file line.

Every CSV the twin reads (a road profile, a truck's telemetry) is a comma-separated table
whose first non-comment line names the columns; the names carry their unit
(``time_s``, ``z_fl_m``).  :func:`read_csv_table` returns the columns a caller requires,
whatever their order, and refuses, with :class:`hp_sim.config.ConfigError` naming the file
line, the column and the value:

* a missing file, a directory, an empty file, a file with no header line;
* another delimiter (``;`` or tab), duplicated column names;
* a required column that is absent, and says so when a column of the same quantity in
  another unit is there (``time_ms`` for ``time_s``);
* a row with the wrong number of fields, a field that is not a number, or is not finite.

Blank lines and lines starting with ``#`` are skipped; other columns are ignored.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import ConfigError

__all__ = ["CsvTable", "read_csv_table", "check_readable_file"]


@dataclass(frozen=True)
class CsvTable:
    """The required columns of a CSV file; ``lines[i]``: the file line of data row ``i``."""

    path: Path
    header: tuple[str, ...]
    columns: dict[str, np.ndarray]
    lines: np.ndarray


def check_readable_file(field_name: str, path: str | os.PathLike[str], what: str = "file") -> Path:
    """``path`` as a Path if it is an existing regular file, else ConfigError naming ``field_name``."""
    p = Path(path)
    if not str(path):
        raise ConfigError(field_name, str(path), f"the path of a {what}")
    if p.is_dir():
        raise ConfigError(field_name, str(path), f"a {what}, not a directory")
    if not p.is_file():
        raise ConfigError(field_name, str(path), f"an existing {what}")
    return p


def _unit_slip(name: str, header: tuple[str, ...]) -> str:
    """``; column time_ms is there: ...`` when a column names the same quantity in another unit."""
    stem = name.rsplit("_", 1)[0]
    for other in header:
        if other != name and other.rsplit("_", 1)[0] == stem and "_" in other:
            return f"; the file has {other!r}: give {stem} in the unit of {name!r}"
    return ""


def read_csv_table(path: str | os.PathLike[str], required: tuple[str, ...], field_name: str = "csv file", *,
                   allow_missing: bool = False, optional: tuple[str, ...] = ()) -> CsvTable:
    """The ``required`` columns of the CSV file ``path`` as float arrays (see the module
    docstring), and those of the ``optional`` columns the file has; ``field_name``: what
    names the path in an error (a parameter, a flag). ``allow_missing``: an empty field or
    ``nan`` is a missing sample (NaN in the column) instead of an error (a logged signal may
    drop out; the caller counts them)."""
    p = check_readable_file(field_name, path, "CSV file")
    expected = ",".join(required)
    header: tuple[str, ...] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    index: list[int] = []
    wanted: tuple[str, ...] = required
    try:
        with p.open(newline="") as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                if not row or not "".join(row).strip() or row[0].strip().startswith("#"):
                    continue
                if header is None:
                    header = _header(p, lineno, row, required, expected)
                    wanted = required + tuple(name for name in optional if name in header)
                    index = [header.index(name) for name in wanted]
                    continue
                if len(row) != len(header):
                    raise ConfigError(f"{p}:{lineno}", ",".join(row), f"{len(header)} comma-separated fields ({','.join(header)})")
                values = []
                for name, i in zip(wanted, index):
                    if allow_missing and row[i].strip().lower() in ("", "nan"):
                        values.append(float("nan"))
                        continue
                    try:
                        v = float(row[i])
                    except ValueError:
                        raise ConfigError(f"{p}:{lineno} {name}", row[i].strip(), "a number") from None
                    if not np.isfinite(v):
                        raise ConfigError(f"{p}:{lineno} {name}", row[i].strip(), "a finite number")
                    values.append(v)
                rows.append(values)
                lines.append(lineno)
    except UnicodeDecodeError as err:
        raise ConfigError(str(p), f"bytes at offset {err.start}", "a UTF-8 text file") from None
    if header is None:
        raise ConfigError(str(p), "no header line", f"a header line naming the columns: {expected}")
    data = np.array(rows, dtype=float).reshape(len(rows), len(wanted))
    return CsvTable(p, header, {name: data[:, j].copy() for j, name in enumerate(wanted)}, np.array(lines, dtype=int))


def _header(path: Path, lineno: int, row: list[str], required: tuple[str, ...], expected: str) -> tuple[str, ...]:
    names = tuple(c.strip() for c in row)
    text = ",".join(row)
    if len(names) == 1 and (";" in text or "\t" in text):
        sep = "';'" if ";" in text else "tab"
        raise ConfigError(f"{path}:{lineno} delimiter", sep, f"commas: {expected}")
    try:
        [float(c) for c in names]
    except ValueError:
        pass
    else:
        raise ConfigError(f"{path}:{lineno}", text, f"a header line naming the columns first: {expected}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{path}:{lineno} header", text, f"each column named once (repeated: {', '.join(dup)})")
    missing = [n for n in required if n not in names]
    if missing:
        raise ConfigError(f"{path}:{lineno} header", text,
                          f"columns {expected} (missing: {', '.join(missing)}){_unit_slip(missing[0], names)}")
    return names
