"""CSV files (readings, calibration blocks, drill programs) in millimetres and degrees.

Every reader checks the header and every cell it needs, and raises
:class:`~drillnormal.errors.InputError` naming the file, the data row (1-based, the
header not counted; the message also gives the line) and the column. Extra columns are
kept as strings and carried through. Writers replace the target atomically.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .atomic import atomic_open

__all__ = [
    "READING_COLUMNS",
    "Table",
    "float_column",
    "read_readings",
    "read_table",
    "write_table",
]

READING_COLUMNS = ("h1_mm", "h2_mm", "h3_mm", "h4_mm")


@dataclass(frozen=True)
class Table:
    """A CSV file as read: its header and its rows as strings."""

    path: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> list[str]:
        i = self.columns.index(name)
        return [r[i] for r in self.rows]

    def extra_columns(self, known: Iterable[str]) -> tuple[str, ...]:
        """The columns not in ``known``, in file order."""
        known = set(known)
        return tuple(c for c in self.columns if c not in known)

    def records(self, names: Sequence[str]) -> list[dict[str, str]]:
        """Per row, the given columns as a dict of strings."""
        idx = [self.columns.index(n) for n in names]
        return [{n: r[i] for n, i in zip(names, idx)} for r in self.rows]


def read_table(path: str | os.PathLike[str], required: Sequence[str]) -> Table:
    """Read a CSV file with a header row; check that the ``required`` columns exist."""
    path = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            lines = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read as CSV: {exc}", path=path) from None
    lines = [ln for ln in lines if any(cell.strip() for cell in ln)]
    if not lines:
        raise InputError("empty file (a header row is needed: " + ",".join(required) + ")", path=path)
    header = tuple(c.strip() for c in lines[0])
    seen: set[str] = set()
    for c in header:
        if c in seen:
            raise InputError("duplicate column in the header", path=path, column=c)
        if not c:
            raise InputError("empty column name in the header", path=path)
        seen.add(c)
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}; the header has: {', '.join(header)}", path=path, column=missing[0])
    rows = []
    for k, ln in enumerate(lines[1:], start=1):
        if len(ln) != len(header):
            raise InputError(f"has {len(ln)} fields, the header has {len(header)}", path=path, row=k)
        rows.append(tuple(cell.strip() for cell in ln))
    return Table(path, header, tuple(rows))


def float_column(table: Table, name: str, *, allow_missing: bool = False) -> np.ndarray:
    """A numeric column in the file's units; empty or ``nan`` cells are NaN when allowed."""
    out = np.empty(len(table))
    for k, text in enumerate(table.column(name), start=1):
        if text == "" or text.lower() == "nan":
            if not allow_missing:
                raise InputError("empty cell; a number is needed", path=table.path, row=k, column=name, value=text)
            out[k - 1] = math.nan
            continue
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"{text!r} is not a number", path=table.path, row=k, column=name, value=text) from None
        if not math.isfinite(value):
            raise InputError(f"{text!r} is not a finite number", path=table.path, row=k, column=name, value=text)
        out[k - 1] = value
    return out


def read_readings(path: str | os.PathLike[str]) -> tuple[np.ndarray, Table]:
    """Readings ``h1_mm..h4_mm`` as metres ``(N, 4)`` (NaN = no reading), and the table."""
    table = read_table(path, READING_COLUMNS)
    if len(table) == 0:
        raise InputError("no data rows", path=str(path))
    h = np.column_stack([float_column(table, c, allow_missing=True) for c in READING_COLUMNS]) * 1e-3
    return h, table


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(float(value)) else repr(round(float(value), 9))
    return str(value)


def write_table(path: str | os.PathLike[str], columns: Sequence[str], rows: Iterable[Mapping[str, object]]) -> None:
    """Write a CSV file atomically: into a temporary file beside it, then renamed over it."""
    with atomic_open(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in columns])
