"""Run every benchmark module ``benchmarks/bench_*.py`` and print one table.

Protocol: a bench module defines ``run() -> list[dict]``; each dict is one result row with keys
``metric`` (str), ``value`` (float or None when skipped), ``unit`` (str) and optionally ``note``
(str). A module may instead raise :class:`Skipped` (or return rows with ``value=None``).

Usage: ``python -m benchmarks.run [NAME ...] [--json FILE]`` where NAME selects modules
(``newmark`` or ``bench_newmark``); default all.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
import time
import traceback
from pathlib import Path
from typing import Any

PACKAGE = "benchmarks"
HERE = Path(__file__).resolve().parent


class Skipped(Exception):  # noqa: N818 - a signal, not an error
    """Raised by a bench module's ``run()`` when a dependency is missing."""


def discover() -> list[str]:
    """Names of the ``bench_*`` modules of this package, sorted."""
    return sorted(m.name for m in pkgutil.iter_modules([str(HERE)]) if m.name.startswith("bench_"))


def run_module(name: str) -> tuple[list[dict[str, Any]], str | None]:
    """Import and run one module; returns (rows, error text or None)."""
    try:
        module = importlib.import_module(f"{PACKAGE}.{name}")
        rows = list(module.run())
    except Skipped as exc:
        return [{"metric": "(all)", "value": None, "unit": "", "note": f"skipped: {exc}"}], None
    except Exception:
        return [], traceback.format_exc()
    return rows, None


def _fmt(value: Any) -> str:
    if value is None:
        return "skipped"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.3e}"
    return str(value)


def print_table(results: dict[str, list[dict[str, Any]]]) -> None:
    lines = [("benchmark", "metric", "value", "unit", "note")]
    for name, rows in results.items():
        for r in rows:
            lines.append((name.removeprefix("bench_"), str(r.get("metric", "")), _fmt(r.get("value")),
                          str(r.get("unit", "")), str(r.get("note", ""))))
    widths = [max(len(line[i]) for line in lines) for i in range(4)]
    for k, line in enumerate(lines):
        print("  ".join(c.ljust(w) if i != 2 else c.rjust(w)
                        for i, (c, w) in enumerate(zip(line[:4], widths, strict=True)))
              + ("  " + line[4] if line[4] else ""))
        if k == 0:
            print("  ".join("-" * w for w in widths) + "  ----")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="bench modules to run (default: all)")
    parser.add_argument("--json", type=Path, help="also write the results as JSON")
    args = parser.parse_args(argv)
    available = discover()
    wanted = [n if n.startswith("bench_") else f"bench_{n}" for n in args.names] or available
    unknown = [n for n in wanted if n not in available]
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; available: {', '.join(available)}",
              file=sys.stderr)
        return 2
    results: dict[str, list[dict[str, Any]]] = {}
    failed = []
    for name in wanted:
        print(f"running {name} ...", file=sys.stderr, flush=True)
        t = time.perf_counter()
        rows, error = run_module(name)
        if error:
            failed.append(name)
            print(error, file=sys.stderr)
            rows = [{"metric": "(all)", "value": None, "unit": "", "note": "FAILED (see above)"}]
        rows.append({"metric": "wall time", "value": time.perf_counter() - t, "unit": "s"})
        results[name] = rows
    print_table(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
