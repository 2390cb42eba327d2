"""Interactive report figures (stochveh.figspec): typed arrays, layout, labels, the spec files."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from stochveh import figspec as fs


def test_typed_arrays_round_trip_and_keep_nan():
    a = np.array([0.0, 1.5, np.nan, -2.25e5])
    t = fs.arr(a)
    assert t["dtype"] == "f4" and np.array_equal(fs.decode(t), a.astype(np.float32), equal_nan=True)
    z = np.arange(12, dtype=np.int64).reshape(3, 4)
    tz = fs.arr(z)
    assert tz["dtype"] == "i4" and tz["shape"] == "3, 4" and np.array_equal(fs.decode(tz), z)
    assert fs.arr(np.array([2**40])) ["dtype"] == "f8"  # plotly.js has no 64-bit integers
    assert fs.arr([]) == []


def test_many_lines_are_one_trace_with_gaps():
    x = np.linspace(0.0, 1.0, 5)
    ys = np.vstack([x, 2 * x, 3 * x])
    tx, ty = fs.many_lines(x, ys)
    xx, yy = fs.decode(tx), fs.decode(ty)
    assert xx.size == yy.size == 3 * 6 and np.isnan(yy[5::6]).all() and np.isnan(xx[5::6]).all()
    np.testing.assert_allclose(yy.reshape(3, 6)[:, :5], ys, rtol=1e-7)


def test_grid_domains_tile_the_page_and_problems_finds_missing_labels():
    layout, refs = fs.grid(3, 2, extra_full_row=True, share_x=True)
    assert refs == [("x", "y"), ("x2", "y2"), ("x3", "y3"), ("x4", "y4")]
    for k in range(4):
        x0, x1 = layout[fs.axis_name("x", k)]["domain"]
        y0, y1 = layout[fs.axis_name("y", k)]["domain"]
        assert 0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0
    assert layout["xaxis4"]["domain"] == [0.0, 1.0] and layout["xaxis2"]["matches"] == "x"
    spec = fs.figure([{"type": "scatter", "x": [0, 1], "y": [0, 1]}], {"xaxis": {}, "yaxis": {}}, title="")
    assert set(fs.problems(spec)) == {"figure has no title", "xaxis has no title", "yaxis has no title",
                                      "a scatter trace in the legend has no name"}
    spec = fs.figure([{"type": "scatter", "x": [0, 1], "y": [0, 1], "name": "a"}],
                     {"xaxis": {"title": {"text": "t [s]"}}, "yaxis": {"title": {"text": "F [N]"}}}, title="F")
    assert fs.problems(spec) == []


def test_dumps_is_safe_inside_a_script_element():
    text = fs.dumps({"layout": {"title": {"text": "</script><b>"}}})
    assert "</script>" not in text and json.loads(text)["layout"]["title"]["text"] == "</script><b>"
    with pytest.raises(ValueError):
        fs.dumps({"y": float("nan")})  # NaN is not JSON: arrays with gaps go through arr()


def test_plotly_js_is_found_and_installed(tmp_path):
    src = fs.plotly_js()
    head = src.read_text(encoding="utf-8", errors="replace")[:200]
    major = int(re.search(r"plotly\.js v(\d+)\.", head).group(1))
    assert major >= 3  # typed arrays (bdata) and several legends
    dst = fs.install_plotly_js(tmp_path)
    assert dst.stat().st_size == src.stat().st_size
    assert fs.install_plotly_js(tmp_path).stat().st_mtime_ns == dst.stat().st_mtime_ns  # kept when current


def _spec_from_file(path):
    m = re.match(r'stochvehFigure\(("[^"]*"),(.*)\);\s*$', path.read_text(), re.S)
    return json.loads(m.group(1)), json.loads(m.group(2))


def test_channel_spec_is_valid_plotly_and_labelled(tmp_path):
    """The channel figure's spec passes plotly's own schema validation (every property name and
    value type checked by plotly.graph_objects) and names every axis and legend entry."""
    import xarray as xr

    from stochveh.analysis.sections import FigureWriter
    from stochveh.report.plots import channel_spec

    rng = np.random.default_rng(1)
    t = np.linspace(0, 2, 1001)
    x = rng.normal(size=(12, t.size)).cumsum(axis=1)
    ds = xr.Dataset({"f": (("run", "time"), x, {"units": "N"}), "status": ("run", np.array(["done"] * 12, dtype=object)),
                     "population": ("run", np.array(["a"] * 6 + ["b"] * 6, dtype=object))},
                    coords={"run": np.arange(12), "time": t})
    spec = channel_spec(ds, "f", (5.0, 95.0))
    assert fs.problems(spec) == []
    names = {tr.get("name") for tr in spec["data"] if tr.get("showlegend", True)}
    assert {"runs", "min-max envelope", "mean", "p5 percentile", "p95 percentile", "population=a", "population=b"} <= names
    ytitles = [v["title"]["text"] for k, v in spec["layout"].items() if k.startswith("yaxis") and "title" in v]
    assert "f [N]" in ytitles and "std of f [N]" in ytitles
    # the band of each group holds every run of it: min and max of the drawn envelope = the data's
    band = [tr for tr in spec["data"] if tr.get("name") == "min-max envelope"][0]
    assert fs.decode(band["y"]).max() == pytest.approx(x[:6].max(), rel=1e-6)
    go = pytest.importorskip("plotly.graph_objects")
    go.Figure(spec)  # raises on any property plotly.js does not know
    w = FigureWriter(tmp_path / "figures", tmp_path, mode="interactive")
    html = w.figure("f_runs", spec=lambda: spec, png=lambda: pytest.fail("png drawn in interactive mode"))
    el, back = _spec_from_file(tmp_path / "figures" / "f_runs.js")
    assert f'id="{el}"' in html and 'data-src="figures/f_runs.js"' in html and back == json.loads(fs.dumps(spec))
