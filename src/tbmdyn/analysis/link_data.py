"""Internal loads of a time response: the named link forces over time and their full-rate
statistics (docs/model.md §3 "Internal loads", docs/formats.md, the simulate dataset)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tbmdyn.analysis.newmark import BlockStats
from tbmdyn.analysis.newmark.links import LinkProbe
from tbmdyn.errors import InputError
from tbmdyn.model.link_loads import LinkLoads, tbm_link_loads
from tbmdyn.model.tbm import TBMModel

if TYPE_CHECKING:  # pandas is imported where a frame is made (not in a plain `tbmdyn simulate`)
    import pandas as pd

__all__ = ["LinkHistory", "link_probe", "select_link_loads"]


def select_link_loads(tbm: TBMModel, patterns: Sequence[str]) -> LinkLoads:
    """The named loads of ``tbm`` matching ``patterns`` (``mesh*``, ``bearing.*``; empty: all).

    Raises InputError (key ``save_links``) for a pattern that matches no load.
    """
    try:
        return tbm_link_loads(tbm).select(list(patterns))
    except ValueError as exc:
        raise InputError(str(exc), key="save_links") from None


def link_probe(tbm: TBMModel, loads: LinkLoads, static: np.ndarray) -> LinkProbe:
    """The integrator's probe of ``loads`` for the motion about the static state ``static``."""
    mats = tbm.matrices
    S = loads.weights @ (mats.k[:, None] * mats.G)
    D = loads.weights @ (mats.c[:, None] * mats.G)
    return LinkProbe(stiffness=S, damping=D, offset=S @ static,
                     mesh_weights=np.ascontiguousarray(loads.weights[:, list(tbm.mesh_links)]))


@dataclass
class LinkHistory:
    """Named link loads over time (:mod:`tbmdyn.model.link_loads`).

    ``forces`` ``(n_out, L)`` in N or N*m at the output times (thinned, or filtered as the
    states); ``stats`` the full-rate statistics of every step about ``offset`` (the loads at the
    static state with the mean mesh stiffness).
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    forces: np.ndarray
    offset: np.ndarray
    stats: BlockStats | None = field(default=None, repr=False)

    def index(self, name: str) -> int:
        """Column of load ``name``; KeyError for one not recorded."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no link load {name!r} recorded (recorded: {', '.join(self.names)})") from None

    def frame(self, time: np.ndarray) -> pd.DataFrame:
        """The loads over ``time`` (s), one column each (N, N*m)."""
        import pandas as pd

        return pd.DataFrame(self.forces, index=pd.Index(time, name="time_s"), columns=list(self.names))

    def summary(self, start: int = 0) -> pd.DataFrame:
        """Per load: mean, RMS about the mean, min, max (N or N*m) of every step from output row
        ``start`` on (full rate); from the output rows when no statistics were kept."""
        import pandas as pd

        if self.stats is None:
            f = self.forces[start:]
            mean, rms, lo, hi = f.mean(axis=0), f.std(axis=0), f.min(axis=0), f.max(axis=0)
        else:
            _, mean, rms, lo, hi = self.stats.window(start)
            mean, lo, hi = mean + self.offset, lo + self.offset, hi + self.offset
        return pd.DataFrame({"mean": mean, "rms": rms, "min": lo, "max": hi, "unit": list(self.units)},
                            index=pd.Index(list(self.names), name="link"))
