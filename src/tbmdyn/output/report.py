"""Temporary: the command line's old import path of the report; :mod:`tbmdyn.report` is the package.

Deleted as soon as :mod:`tbmdyn.cli` imports from :mod:`tbmdyn.report`.
"""

from tbmdyn.report import stage_count, terminal_progress, write_report

__all__ = ["stage_count", "terminal_progress", "write_report"]
