"""The small CSV reader behind the cutter layout and the measured load series.

A table is a header line naming its columns, then one row per line. Blank lines and lines
starting with ``#`` are skipped; fields are stripped; a UTF-8 byte-order mark (spreadsheet
exports) is ignored. Every problem raises :class:`~tbmdyn.errors.InputError` naming the file and
the line (``key="line N"``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tbmdyn.errors import InputError
from tbmdyn.files import read_input_text


@dataclass(frozen=True)
class CsvRow:
    """One data row: where it stands (``"line N"``) and its fields by column name."""

    where: str
    values: dict[str, str]


@dataclass(frozen=True)
class CsvTable:
    """A CSV file's header and data rows (see :func:`read_csv_table`)."""

    source: str
    columns: tuple[str, ...]
    rows: tuple[CsvRow, ...]

    def error(self, reason: str, row: CsvRow | None = None) -> InputError:
        """An :class:`InputError` naming this file (and the row's line)."""
        return InputError(reason, source=self.source, key=row.where if row is not None else None)

    def number(self, row: CsvRow, column: str) -> float:
        """The field ``column`` of ``row`` as a finite float."""
        text = row.values[column]
        try:
            value = float(text)
        except ValueError:
            raise self.error(f"{column}: not a number ({text!r})", row) from None
        if not math.isfinite(value):
            raise self.error(f"{column}: not a finite number ({text!r})", row)
        return value


def read_csv_table(path: str | Path, what: str, *, required: Sequence[str], optional: Sequence[str] = (),
                   lower: bool = False) -> CsvTable:
    """Read ``path``, a CSV file of ``what`` (e.g. ``"cutter layout"``) with the given columns.

    The header must hold every ``required`` column, may hold the ``optional`` ones, in any order,
    and nothing else, each once (``lower``: header names are case-insensitive). Every data row must
    have as many fields as the header. An empty file (no header) is an error; a header without
    rows is not (the caller says what is missing).
    """
    src = str(path)
    text = read_input_text(path, f"{what} file")
    expected = ",".join(required) + (f"[,{','.join(optional)}]" if optional else "")
    header: list[str] | None = None
    rows: list[CsvRow] = []
    for lineno, fields in enumerate(csv.reader(text.splitlines()), start=1):
        where = f"line {lineno}"
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        fields = [f.strip() for f in fields]
        if header is None:
            header = [f.lower() for f in fields] if lower else fields
            _check_header(header, required, optional, f"expected {expected}; got {','.join(fields)}", src, where)
            continue
        if len(fields) != len(header):
            raise InputError(f"{len(fields)} fields, the header has {len(header)}", source=src, key=where)
        rows.append(CsvRow(where, dict(zip(header, fields, strict=True))))
    if header is None:
        raise InputError(f"empty {what} (expected a header {expected})", source=src)
    return CsvTable(src, tuple(header), tuple(rows))


def _check_header(header: list[str], required: Sequence[str], optional: Sequence[str], hint: str, src: str,
                  where: str) -> None:
    missing = [c for c in required if c not in header]
    unknown = [c for c in header if c not in (*required, *optional)]
    repeated = [c for c in dict.fromkeys(header) if header.count(c) > 1]
    if missing:
        what = f"lacks column(s) {', '.join(missing)}"
    elif unknown:
        what = f"has unknown column {unknown[0]!r}"
    elif repeated:
        what = f"repeats column {repeated[0]!r}"
    else:
        return
    raise InputError(f"header {what} ({hint})", source=src, key=where)
