"""Verdicts of a study's finding against the paper's, by stated rules.

A finding ``agrees`` or ``differs`` by the rule that goes with it (an optimum within a tolerance
of the paper's, a value in the paper's interval or under its bound, the paper's choice among
alternatives); it is ``not significant`` when the metric's differences between the studied values
are within twice the load-seed spread, and ``not compared`` when there is nothing to compare.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

__all__ = ["AGREES", "DIFFERS", "NOT_COMPARED", "NOT_SIGNIFICANT", "significant", "verdict_at_most", "verdict_in",
           "verdict_is", "verdict_near"]

AGREES, DIFFERS, NOT_SIGNIFICANT, NOT_COMPARED = "agrees", "differs", "not significant", "not compared"
"""Verdicts of a finding against the paper's: computed by the rule each finding states, never
written by hand."""


def significant(summary: pd.DataFrame, metric: str) -> bool:
    """True when the values differ by more than twice the median load-seed spread (with one seed
    per case there is no spread: every difference counts)."""
    mean = summary["mean"][metric].dropna()
    std = summary["std"][metric].dropna()
    if len(mean) < 2:
        return False
    return std.empty or float(mean.max() - mean.min()) > 2.0 * float(np.median(std))


def verdict_near(ours: Any, paper: float, tolerance: float, summary: pd.DataFrame, metric: str) -> str:
    """``agrees`` when our optimum lies within ``tolerance`` of the paper's, ``differs`` when it does
    not, ``not significant`` when the metric's differences are inside the load-seed spread."""
    if ours is None:
        return NOT_COMPARED
    if not significant(summary, metric):
        return NOT_SIGNIFICANT
    return AGREES if abs(float(ours) - paper) <= tolerance else DIFFERS


def verdict_in(ours: Any, interval: tuple[float, float], summary: pd.DataFrame, metric: str) -> str:
    """``agrees`` when our value lies in the paper's interval (the spread rule as :func:`verdict_near`)."""
    if ours is None:
        return NOT_COMPARED
    if not significant(summary, metric):
        return NOT_SIGNIFICANT
    return AGREES if interval[0] <= float(ours) <= interval[1] else DIFFERS


def verdict_is(ours: Any, paper: Any, summary: pd.DataFrame, metric: str) -> str:
    """``agrees`` when our choice is the paper's (the spread rule as :func:`verdict_near`)."""
    if ours is None:
        return NOT_COMPARED
    if not significant(summary, metric):
        return NOT_SIGNIFICANT
    return AGREES if ours == paper else DIFFERS


def verdict_at_most(value: float, limit: float) -> str:
    """``agrees`` when ``value`` does not exceed the paper's bound."""
    if value is None or not np.isfinite(value):
        return NOT_COMPARED
    return AGREES if value <= limit else DIFFERS
