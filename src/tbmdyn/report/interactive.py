"""Interactive figures in the page: Plotly's script embedded once, each figure a ``<div>`` and its JSON.

A figure is a plain Plotly figure dictionary (``{"data": [...], "layout": {...}, "frames": [...]}``)
built by :mod:`tbmdyn.analysis.figures` (the ``web_*`` modules); no Plotly Python object is made,
which keeps the report fast. The page carries ``plotly.min.js`` inline (from the installed
``plotly`` package), so the figures zoom and hover with no network and no other file. Each figure's
JSON sits in a ``<script type="application/json">`` beside its ``<div>``; :data:`RENDER` draws them
all when the page loads and records, in ``window.tbmdynPlots``, which ones rendered (``done``: a promise kept when all
have been tried).
"""

from __future__ import annotations

import functools
import json
import math
from importlib import resources
from typing import Any

import numpy as np

from tbmdyn.errors import InputError

__all__ = ["RENDER", "figure_html", "plotly_script", "to_json"]


@functools.cache
def plotly_script() -> str:
    """The text of ``plotly.min.js`` shipped with the installed ``plotly`` package.

    Raises
    ------
    InputError
        ``plotly`` is not installed (it is a dependency of tbmdyn: reinstall the package).
    """
    try:
        text = resources.files("plotly").joinpath("package_data", "plotly.min.js").read_text("utf-8")
    except (ModuleNotFoundError, FileNotFoundError) as exc:
        raise InputError(f"the interactive report needs plotly ({exc.__class__.__name__}: {exc}); "
                         "reinstall tbmdyn with its dependencies", key="plotly") from None
    return text.replace("</script", "<\\/script")


_SIX_DIGITS = "{:.6g}".format


def _number(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else "null"


def _encode(value: Any, out: list[str]) -> None:
    """Append the strict JSON text of ``value`` to ``out``: numpy arrays as lists of numbers with
    6 significant digits (ample for a figure; the CSV data keep every digit), NaN and infinities
    as ``null`` (a gap in a trace)."""
    if isinstance(value, dict):
        out.append("{")
        for i, (k, v) in enumerate(value.items()):
            out.append(("," if i else "") + json.dumps(str(k)) + ":")
            _encode(v, out)
        out.append("}")
    elif isinstance(value, np.ndarray) and value.dtype.kind in "fiub":
        if value.ndim == 1:
            values = value.astype(float)
            if np.isfinite(values).all():  # the common case: one C-level map, no call per number
                out.append("[" + ",".join(map(_SIX_DIGITS, values.tolist())) + "]")
            else:
                out.append("[" + ",".join(_number(v) for v in values.tolist()) + "]")
        else:
            _encode(list(value), out)
    elif isinstance(value, list | tuple | np.ndarray):
        out.append("[")
        for i, v in enumerate(value):
            if i:
                out.append(",")
            _encode(v, out)
        out.append("]")
    elif isinstance(value, bool | np.bool_):
        out.append("true" if value else "false")
    elif isinstance(value, int | np.integer):
        out.append(str(int(value)))
    elif isinstance(value, float | np.floating):
        out.append(_number(float(value)))
    else:
        out.append(json.dumps(value, allow_nan=False))


def to_json(figure: dict[str, Any]) -> str:
    """``figure`` as strict JSON (no NaN: gaps are ``null``), safe inside a ``<script>`` element.

    Examples
    --------
    >>> import numpy as np
    >>> to_json({"data": [{"y": np.array([1.0, np.nan, 1 / 3])}], "layout": {"title": "a</b>"}})
    '{"data":[{"y":[1,null,0.333333]}],"layout":{"title":"a<\\\\/b>"}}'
    """
    out: list[str] = []
    _encode(figure, out)
    return "".join(out).replace("</", "<\\/")


def figure_html(figure: dict[str, Any], div_id: str, height: int) -> str:
    """The ``<div>`` that :data:`RENDER` fills with ``figure`` (``height`` in CSS pixels)."""
    return (f'<div class="plotly-figure" id="{div_id}" style="height:{int(height)}px"></div>'
            f'<script type="application/json" data-for="{div_id}">{to_json(figure)}</script>')


RENDER = """
(function () {
  window.tbmdynPlots = {rendered: [], failed: [], done: null};
  window.addEventListener("load", function () {
    var nodes = document.querySelectorAll("script[data-for]");
    var pending = Array.prototype.map.call(nodes, function (node) {
      var id = node.getAttribute("data-for");
      try {
        var fig = JSON.parse(node.textContent);
        var config = {responsive: true, displaylogo: false, scrollZoom: false};
        return Plotly.newPlot(id, fig.data, fig.layout, config).then(function (gd) {
          if (fig.frames && fig.frames.length) { return Plotly.addFrames(gd, fig.frames); }
        }).then(function () { window.tbmdynPlots.rendered.push(id); },
                function (err) { window.tbmdynPlots.failed.push(id + ": " + err); });
      } catch (err) { window.tbmdynPlots.failed.push(id + ": " + err); return Promise.resolve(); }
    });
    window.tbmdynPlots.done = Promise.all(pending);
  });
})();
"""
"""Draws every figure of the page when it has loaded; ``window.tbmdynPlots`` says which rendered."""
