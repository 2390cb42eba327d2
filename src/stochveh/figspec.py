"""Report figures as plotly.js figure specs: plain JSON dicts that the browser draws.

Why not matplotlib by default: drawing and PNG-encoding the ~30 figures of a study report was
about 7 s of CPU on the default study, more than the simulation itself (issue 16). A spec is the
figure's data and layout only; writing it costs milliseconds, and the page draws each figure when
it scrolls into view with plotly.js (MIT licence), loaded from the copy that the ``plotly`` Python
package ships (``plotly/package_data/plotly.min.js``, found without importing plotly; no network).
The figures are interactive (zoom into a peak of one run, hover for values, hide a group), and
each has a "download as PNG" button. Matplotlib PNGs of the same figures are drawn on request
(``[outputs] figures = "png"`` or ``"both"``, ``stochveh report --figures png``) for documents.

This module is the lowest layer of that path (numpy only). A spec follows plotly.js's figure
schema (https://plotly.com/javascript/reference/): ``{"data": [trace, ...], "layout": {...}}``.
Numeric arrays are written as plotly.js typed arrays (``{"dtype": "f4", "bdata": <base64>}``,
plotly.js >= 2.28): compact, and encoded at memory speed. Colours are matplotlib's ``tab10``,
so PNG and interactive figures of a study look alike.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path

import numpy as np

#: matplotlib's tab10 ("C0".."C9"), the colours of the PNG figures
COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]

_DTYPES = {"float32": "f4", "float64": "f8", "int8": "i1", "int16": "i2", "int32": "i4", "uint8": "u1", "uint16": "u2",
           "uint32": "u4"}

#: matplotlib line styles -> plotly dash names
DASH = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}


def color(k: int) -> str:
    return COLORS[k % len(COLORS)]


def rgba(hex_color: str, alpha: float) -> str:
    """``#rrggbb`` with an opacity, for fills."""
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i:i + 2], 16) for i in (0, 2, 4))
    return f"rgba({r},{g},{b},{alpha:g})"


def arr(values, dtype: str = "f4"):
    """A numeric array as a plotly.js typed array (``float32`` by default: a figure needs no more
    than 7 significant digits). NaN is kept (plotly draws a gap). Integer arrays keep their
    width up to 32 bits. A 2-D array carries its shape (``"rows, cols"``), as heatmap ``z`` needs."""
    a = np.asarray(values)
    if a.dtype.kind in "iu":
        if a.dtype.itemsize == 8:  # plotly.js has no 64-bit integers
            small = a.size == 0 or (a.min() >= np.iinfo(np.int32).min and a.max() <= np.iinfo(np.int32).max)
            a = a.astype(np.int32) if small else a.astype(np.float64)
    elif a.dtype.kind == "b":
        a = a.astype(np.uint8)
    else:
        a = a.astype(dtype)
    if a.size == 0:
        return []
    a = np.ascontiguousarray(a)
    name = _DTYPES.get(str(a.dtype))
    if name is None:
        return a.tolist()
    out = {"dtype": name, "bdata": base64.b64encode(a.tobytes()).decode("ascii")}
    if a.ndim > 1:
        out["shape"] = ", ".join(str(n) for n in a.shape)
    return out


def decode(typed) -> np.ndarray:
    """The inverse of :func:`arr` (tests and tools reading a spec back)."""
    if isinstance(typed, dict) and "bdata" in typed:
        rev = {v: k for k, v in _DTYPES.items()}
        a = np.frombuffer(base64.b64decode(typed["bdata"]), dtype=rev[typed["dtype"]])
        if "shape" in typed:
            a = a.reshape([int(n) for n in typed["shape"].split(",")])
        return a
    return np.asarray(typed, dtype=float)


def many_lines(x: np.ndarray, ys: np.ndarray) -> tuple[dict | list, dict | list]:
    """Many lines over the same ``x`` (one row of ``ys`` each) as one trace: the rows joined with
    a NaN between them, so a hundred runs are one trace (one legend entry, one draw call)."""
    ys = np.atleast_2d(np.asarray(ys, dtype=np.float32))
    n, m = ys.shape
    if n == 0:
        return [], []
    xx = np.empty((n, m + 1), dtype=np.float32)
    yy = np.empty((n, m + 1), dtype=np.float32)
    xx[:, :m] = np.asarray(x, dtype=np.float32)
    yy[:, :m] = ys
    xx[:, m] = np.nan
    yy[:, m] = np.nan
    return arr(xx.ravel()), arr(yy.ravel())


def minmax_decimate(t: np.ndarray, y: np.ndarray, buckets: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """A history (or rows of histories, time last) at screen resolution: per bucket of samples
    its min and its max (both at the bucket's mid time), so every peak survives. Unchanged when
    it has at most ``2 * buckets`` samples."""
    t = np.asarray(t)
    y = np.asarray(y)
    n = t.size
    if n <= 2 * buckets:
        return t, y
    edges = np.linspace(0, n, buckets + 1).astype(int)
    lo = np.minimum.reduceat(y, edges[:-1], axis=-1)
    hi = np.maximum.reduceat(y, edges[:-1], axis=-1)
    tt = np.repeat(0.5 * (t[edges[:-1]] + t[np.minimum(edges[1:], n) - 1]), 2)
    return tt, np.stack([lo, hi], axis=-1).reshape(*y.shape[:-1], -1)


def minmax_band(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, buckets: int = 600):
    """A band ``lo <= y <= hi`` at screen resolution: per bucket the lowest ``lo`` and the
    highest ``hi`` (the band drawn holds the band computed). ``(t, lo, hi)``."""
    t, lo, hi = np.asarray(t), np.asarray(lo), np.asarray(hi)
    n = t.size
    if n <= 2 * buckets:
        return t, lo, hi
    edges = np.linspace(0, n, buckets + 1).astype(int)
    tb = 0.5 * (t[edges[:-1]] + t[np.minimum(edges[1:], n) - 1])
    return tb, np.minimum.reduceat(lo, edges[:-1]), np.maximum.reduceat(hi, edges[:-1])


def common_keys(labels) -> tuple[str, list[str]]:
    """Labels ``"k1 = v1, k2 = v2"`` (a study's groups) that all name the same keys, split into
    the keys (``"k1, k2"``, for a legend or axis title) and the values of each (``"v1, v2"``),
    so that a legend entry or tick label is short. Other labels come back as they are, with
    ``""`` for the keys."""
    labels = [str(x) for x in labels]
    keys, values = None, []
    for text in labels:
        parts = [p.split(" = ", 1) for p in text.split(", ")]
        if not all(len(p) == 2 and p[0] and " = " not in p[1] for p in parts):
            return "", labels
        k = [p[0] for p in parts]
        if keys is not None and k != keys:
            return "", labels
        keys = k
        values.append(", ".join(p[1] for p in parts))
    return (", ".join(keys), values) if keys else ("", labels)


def legend_below(labels, *, title: str = "", width: float = 800.0, font: int = 10, **kw) -> tuple[dict, int]:
    """A horizontal legend of the entries ``labels`` (with ``title`` on a line above them) at
    the bottom of the figure, under the x axis title, and its height in pixels: add that to
    the figure's height and to its bottom margin (the legend sits in the container's bottom
    margin, so it is drawn neither over the axis ticks and title nor over the figure title).
    The rows are estimated as plotly.js wraps entries on a figure ``width`` pixels wide (about
    0.55 ``font`` per character plus the symbol; the default leaves room for a narrower window
    than the report's page); ``entrywidth`` as a fraction in ``kw`` gives fixed columns."""
    labels = [str(x) for x in labels]
    if kw.get("entrywidthmode") == "fraction" and kw.get("entrywidth"):
        per_row = max(1, int(1.0 / (float(kw["entrywidth"]) + 48.0 / width)))  # the symbol comes on top of the fraction
        rows = -(-len(labels) // per_row)
    else:
        rows, used = 1, 0.0
        for text in labels:
            w = 48.0 + 0.55 * font * len(text)
            if used and used + w > width:
                rows, used = rows + 1, 0.0
            used += w
    leg = {"orientation": "h", "x": 0.0, "xanchor": "left", "yref": "container", "y": 0.0, "yanchor": "bottom",
           "font": {"size": font}, **kw}
    if title:
        leg["title"] = {"text": title, "side": "top"}
        rows += 1
    return leg, 8 + int(round(1.9 * font + 1)) * max(1, rows)


def esc(text) -> str:
    """User text (a channel, unit, factor or group name) for a plotly text field. plotly.js reads
    a few HTML tags in titles, names and hover text (``<b>``, ``<br>``, ``<a href>``) and decodes
    entities, so ``<``, ``>`` and ``&`` are written as entities: shown as typed, never markup."""
    import html

    return html.escape(str(text), quote=False)


def label(name: str, unit: str = "") -> str:
    """An axis title: ``name [unit]``, the quantity always named (both escaped, :func:`esc`)."""
    return f"{esc(name)} [{esc(unit)}]" if unit else esc(name)


def axis_name(kind: str, k: int) -> str:
    """Layout key of the k-th (0-based) x or y axis: ``xaxis``, ``xaxis2``, ..."""
    return f"{kind}axis" if k == 0 else f"{kind}axis{k + 1}"


def axis_ref(kind: str, k: int) -> str:
    """Trace reference of the k-th axis: ``x``, ``x2``, ..."""
    return kind if k == 0 else f"{kind}{k + 1}"


def grid(n: int, ncol: int = 1, *, extra_full_row: bool = False, share_x: bool = True, share_y: bool = False,
         hgap: float = 0.04, vgap: float = 0.09) -> tuple[dict, list[tuple[str, str]]]:
    """Layout axes for ``n`` panels in ``ncol`` columns (row-major, first panel top left), plus an
    optional last panel across the whole width. Returns the layout entries and each panel's
    ``(xref, yref)`` for its traces. Shared axes are linked with ``matches`` (zooming one zooms all)."""
    n_panels = n + (1 if extra_full_row else 0)
    nrow = -(-n // ncol) + (1 if extra_full_row else 0)
    h = (1.0 - vgap * (nrow - 1)) / nrow
    w = (1.0 - hgap * (ncol - 1)) / ncol
    layout: dict = {}
    refs = []
    for k in range(n_panels):
        full = extra_full_row and k == n
        row, col = (nrow - 1, 0) if full else divmod(k, ncol)
        x0 = 0.0 if full else col * (w + hgap)
        x1 = 1.0 if full else x0 + w
        y1 = 1.0 - row * (h + vgap)
        xa = {"domain": [round(x0, 4), round(x1, 4)], "anchor": axis_ref("y", k), "showgrid": True, "zeroline": False}
        ya = {"domain": [round(y1 - h, 4), round(y1, 4)], "anchor": axis_ref("x", k), "showgrid": True, "zeroline": False}
        if k and share_x:
            xa["matches"] = "x"
        if k and share_y and not full:
            ya["matches"] = "y"
        layout[axis_name("x", k)] = xa
        layout[axis_name("y", k)] = ya
        refs.append((axis_ref("x", k), axis_ref("y", k)))
    return layout, refs


def panel_title(text: str, xref: str, yref: str, layout: dict) -> dict:
    """A small left-aligned title above a panel (an annotation in paper coordinates)."""
    xa = layout[axis_name("x", _axis_index(xref))]
    ya = layout[axis_name("y", _axis_index(yref))]
    return {"text": text, "xref": "paper", "yref": "paper", "x": xa["domain"][0], "y": ya["domain"][1],
            "xanchor": "left", "yanchor": "bottom", "showarrow": False, "font": {"size": 11}}


def _axis_index(ref: str) -> int:
    tail = ref[1:]
    return int(tail) - 1 if tail else 0


def figure(data: list[dict], layout: dict, *, title: str, height: int = 420) -> dict:
    """A complete spec with the report's defaults (white template, title, legend, margins)."""
    base = {"title": {"text": title, "x": 0.01, "xanchor": "left", "font": {"size": 14}}, "height": int(height),
            "margin": {"l": 70, "r": 20, "t": 60, "b": 55}, "template": "plotly_white", "hovermode": "closest",
            "legend": {"font": {"size": 10}}, "font": {"size": 11}}
    base.update(layout)
    return {"data": data, "layout": base}


def problems(spec: dict) -> list[str]:
    """What a reader would miss in ``spec``: an axis without a title, a visible legend entry
    without a name, a figure without a title, data that are not JSON. Empty when the figure is
    complete (the report's tests check every figure type with this)."""
    out = []
    lay = spec.get("layout", {})
    if not (lay.get("title") or {}).get("text"):
        out.append("figure has no title")
    used = {(t.get("xaxis", "x"), t.get("yaxis", "y")) for t in spec.get("data", []) if t.get("type") not in ("pie", "table")}

    def titled(kind: str, ref: str) -> bool:
        # an axis is labelled when it, or an axis it is linked with (``matches``), has a title
        ax = lay.get(axis_name(kind, _axis_index(ref)), {})
        group = ax.get("matches", ref)
        linked = [a for key, a in lay.items() if key.startswith(f"{kind}axis") and isinstance(a, dict)
                  and (a.get("matches") == group or key == axis_name(kind, _axis_index(group)))]
        return any((a.get("title") or {}).get("text") for a in [ax, *linked])

    for xref, yref in used:
        for kind, ref in (("x", xref), ("y", yref)):
            if not titled(kind, ref):
                out.append(f"{axis_name(kind, _axis_index(ref))} has no title")
    for t in spec.get("data", []):
        if t.get("showlegend", True) is not False and not t.get("name"):
            out.append(f"a {t.get('type', 'scatter')} trace in the legend has no name")
    try:
        json.dumps(spec)
    except (TypeError, ValueError) as exc:
        out.append(f"not JSON: {exc}")
    return sorted(set(out))


def dumps(spec: dict) -> str:
    """The spec as JSON that is safe inside an HTML ``<script>`` element."""
    text = json.dumps(spec, separators=(",", ":"), allow_nan=False, default=_default)
    return text.replace("</", "<\\/")


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return arr(o)
    raise TypeError(f"{type(o).__name__} is not JSON")


def plotly_js() -> Path:
    """The plotly.js bundle shipped by the ``plotly`` package (found without importing plotly)."""
    import importlib.util

    spec = importlib.util.find_spec("plotly")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            p = Path(loc) / "package_data" / "plotly.min.js"
            if p.is_file():
                return p
    raise FileNotFoundError("interactive report figures need plotly.js from the 'plotly' package (pip install plotly); "
                            "or set [outputs] figures = \"png\" in the study file")


def install_plotly_js(folder: Path) -> Path:
    """Copy plotly.js next to a report (kept when an identical copy is already there)."""
    src = plotly_js()
    dst = Path(folder) / "plotly.min.js"
    if not (dst.is_file() and dst.stat().st_size == src.stat().st_size):
        tmp = dst.with_name(f".plotly.min.js.{os.getpid()}.tmp")
        try:
            try:
                os.link(src, tmp)  # same file system: no copy
            except OSError:
                import shutil

                with open(src, "rb") as fi, open(tmp, "wb") as fo:
                    shutil.copyfileobj(fi, fo, 1 << 20)
            os.replace(tmp, dst)
        except OSError as exc:  # a full disk names the report's file, not the package's
            tmp.unlink(missing_ok=True)
            raise OSError(exc.errno, exc.strerror, str(dst)) from None
    return dst


#: the page's figure loader: when a figure comes near the viewport its spec file is loaded (a
#: ``<script>`` element, which works for a page opened from disk) and drawn
LOADER_JS = """
(function () {
  var missing = typeof Plotly === "undefined";
  window.stochvehFigure = function (id, spec) {
    var el = document.getElementById(id);
    if (!el) return;
    el.textContent = "";
    Plotly.newPlot(el, spec.data, spec.layout, {responsive: true, displaylogo: false,
      toImageButtonOptions: {format: "png", scale: 2, filename: el.getAttribute("data-name")}});
  };
  function load(el) {
    if (el.getAttribute("data-loading")) return;
    el.setAttribute("data-loading", "1");
    if (missing) { el.textContent = "plotly.min.js is missing next to this page: figures cannot be drawn (stochveh report --force writes it again)."; return; }
    el.textContent = "drawing " + el.getAttribute("data-name") + " ...";
    var s = document.createElement("script");
    s.src = el.getAttribute("data-src");
    s.onerror = function () { el.textContent = "figure file " + el.getAttribute("data-src") + " is missing (stochveh report --force)."; };
    document.body.appendChild(s);
  }
  var els = document.querySelectorAll("div.plot");
  if ("IntersectionObserver" in window) {
    var io = new IntersectionObserver(function (entries) {
      entries.forEach(function (e) { if (e.isIntersecting) { io.unobserve(e.target); load(e.target); } });
    }, {rootMargin: "800px"});
    els.forEach(function (el) { io.observe(el); });
  } else { els.forEach(load); }
})();
"""
