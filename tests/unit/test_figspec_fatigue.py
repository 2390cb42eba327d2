"""Interactive specs of the fatigue and population-comparison figures (issue 16): each passes the
label check and plotly's own schema validation, and draws the numbers of the analysis it shows
(run counts, damages, cycle counts, envelopes without the nominal run)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import xarray as xr

from stochveh import figspec as fs
from stochveh.analysis import compare as cmp
from stochveh.analysis import fatigue as fat

POPS, ROADS, PER = ("original", "degraded"), ("C", "E"), 7  # 4 groups of 7 runs, the first of each nominal


@pytest.fixture(scope="module")
def ds():
    """Random-walk load histories [N], the amplitude depending on the road and the population;
    the nominal run of each group carries a spike that no figure of the distributions may show."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 4.0, 2001)
    pop, road, sample, rows = [], [], [], []
    for p in POPS:
        for r in ROADS:
            scale = (1.0 if r == "C" else 4.0) * (0.8 if p == "degraded" else 1.0)
            for i in range(PER):
                x = 1e3 * scale * rng.normal(size=t.size).cumsum() / np.sqrt(t.size)
                if i == 0:
                    x[1000] = 1e6  # nominal run: left out of the statistics
                rows.append(x)
                pop.append(p)
                road.append(r)
                sample.append(-1 if i == 0 else i - 1)
    n = len(rows)
    out = xr.Dataset({"force": (("run", "time"), np.array(rows), {"units": "N"}),
                      "status": ("run", np.array(["done"] * n, dtype=object)),
                      "sample": ("run", np.array(sample))},
                     coords={"run": np.arange(n), "time": t, "population": ("run", np.array(pop, dtype=object)),
                             "road": ("run", np.array(road, dtype=object))})
    out.attrs["group_columns"] = "population,road"
    return out


def _validate(spec):
    assert fs.problems(spec) == []
    go = pytest.importorskip("plotly.graph_objects")
    go.Figure(spec)  # raises on any property or value plotly.js does not know


def _per_group(res):
    return [(g, res.sel(run=res["run"].values[res["group"].values == g])) for g in dict.fromkeys(res["group"].values)]


def test_cycle_spectra_spec_shows_each_groups_mean_cycles_and_largest_range(ds):
    res = fat.fatigue_ensemble(ds, "force", transfer=2.0)
    parts = _per_group(res)
    spec = fat.spec_cycle_spectra(ds, res, parts)
    _validate(spec)
    lay = spec["layout"]
    assert lay["xaxis"]["title"]["text"] == "stress range S [Pa]" and lay["yaxis"]["type"] == "log"
    assert lay["yaxis"]["title"]["text"] == "cycles per run with range ≥ S"
    assert lay["legend"]["yref"] == "container" and lay["legend"]["y"] == 0.0  # below the axes, not over a title
    assert lay["margin"]["b"] >= 55 + 2 * 20  # room for the axis, the legend title and one row of 4 short entries
    traces = spec["data"]
    # the grouping columns once, in the legend title; each entry their values and its run count
    assert lay["legend"]["title"]["text"] == "population, road"
    assert [tr["name"] for tr in traces] == [f"{p}, {r} ({PER - 1} runs)" for p in POPS for r in ROADS]
    assert [g for g, _ in parts] == [f"population = {p}, road = {r}" for p in POPS for r in ROADS]
    edges = np.asarray(res["range_mean"].attrs["range_edges"])
    for tr, (g, sub) in zip(traces, parts):
        x, y = fs.decode(tr["x"]), fs.decode(tr["y"])
        assert tr["line"]["shape"] == "hv" and x.size == y.size == edges.size
        # at S = 0 every cycle counts: the group's mean rainflow cycle count per run (half cycles 0.5)
        assert y[0] == pytest.approx(float(sub["n_cycles"].mean()), rel=1e-6)
        # the spectrum ends in the bin of the group's largest range
        last = int(np.flatnonzero(np.isfinite(y))[-1])
        rmax = float(sub["max_range"].max())
        assert edges[min(last, edges.size - 2)] <= rmax * (1 + 1e-6) and (last == edges.size - 1 or rmax < edges[last + 1])
        assert np.all(np.diff(y[np.isfinite(y)]) <= 1e-9)  # cumulative: never increasing
    # the larger road class has more damage-relevant range: its spectrum reaches further
    reach = {tr["name"]: fs.decode(tr["x"])[np.isfinite(fs.decode(tr["y"]))].max() for tr in traces}
    assert reach[f"original, E ({PER - 1} runs)"] > reach[f"original, C ({PER - 1} runs)"]
    png = fat.plot_cycle_spectra(ds, res, parts)  # the PNG draws the same steps
    np.testing.assert_allclose(png.get_lines()[0].get_ydata(), fs.decode(traces[0]["y"]), rtol=1e-6)


def test_damage_by_group_spec_has_every_run_of_every_group(ds):
    res = fat.fatigue_ensemble(ds, "force", transfer=2.0)
    parts = _per_group(res)
    spec = fat.spec_damage_by_group(parts, channel="force")
    _validate(spec)
    lay = spec["layout"]
    assert lay["xaxis"]["title"]["text"] == "Miner damage per run [-]" and lay["title"]["text"] == "Damage per run by group: force"
    assert lay["yaxis"]["autorange"] == "reversed"  # the first group on top, as in the PNG
    assert lay["yaxis"]["title"]["text"] == "population, road"
    boxes = spec["data"]
    assert [b["name"] for b in boxes] == [f"{p}, {r} ({PER - 1} runs)" for p in POPS for r in ROADS]
    assert sum(fs.decode(b["x"]).size for b in boxes) == res.attrs["n_used"] == len(parts) * (PER - 1)
    for b, (_, sub) in zip(boxes, parts):
        np.testing.assert_allclose(fs.decode(b["x"]), sub["damage"].values, rtol=1e-6)
        assert b["text"] == [f"run {int(r)}" for r in sub["run"].values] and b["boxpoints"] == "all"
    d = res["damage"].values
    assert (lay["xaxis"]["type"] == "log") == (d.max() / d.min() > 10.0)  # the roads differ by a factor 4 in load
    tiny = [(g, sub.assign(damage=sub["damage"] * 1e-40)) for g, sub in parts]  # below float32's range: kept
    np.testing.assert_allclose(fs.decode(fat.spec_damage_by_group(tiny)["data"][0]["x"]), tiny[0][1]["damage"].values, rtol=1e-12)


def test_overlaid_envelopes_spec_names_percentiles_and_leaves_out_the_nominal_run(ds):
    a = ds.isel(run=np.flatnonzero((ds["population"].values == "original") & (ds["road"].values == "C")))
    b = ds.isel(run=np.flatnonzero((ds["population"].values == "degraded") & (ds["road"].values == "C")))
    spec = cmp.spec_overlaid_envelopes(a, b, "force", ("original", "degraded"), (5.0, 95.0), title="force: original vs degraded")
    _validate(spec)
    lay = spec["layout"]
    assert lay["yaxis"]["title"]["text"] == "force [N]" and lay["xaxis"]["title"]["text"] == "time [s]"
    shown = {tr["name"] for tr in spec["data"] if tr.get("showlegend", True)}
    assert shown == {f"{p} {e}" for p in ("original", "degraded") for e in (f"min-max ({PER - 1} runs)", "p5-p95", "mean")}
    band = {tr["name"]: tr for tr in spec["data"]}
    x = a["force"].values[1:]  # the design runs; the nominal (first, with the spike) is left out
    top = fs.decode(band[f"original min-max ({PER - 1} runs)"]["y"])
    assert top.max() == pytest.approx(x.max(), rel=1e-6) and top.max() < 1e5
    assert fs.decode(band["original min"]["y"]).min() == pytest.approx(x.min(), rel=1e-6)
    assert fs.decode(band["original mean"]["y"]).size <= 2 * 600  # 2001 samples drawn at screen resolution
    # the PNG counterpart counts the same runs
    ax = cmp.plot_overlaid_envelopes(a, b, "force", ("original", "degraded"), title="t")
    assert f"original min-max ({PER - 1} runs)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_common_keys_and_legend_rows():
    assert fs.common_keys(["a = 1, b = x", "a = 2, b = y"]) == ("a, b", ["1, x", "2, y"])
    assert fs.common_keys(["a = 1", "b = 2"]) == ("", ["a = 1", "b = 2"])  # different keys: as given
    assert fs.common_keys(["all runs"]) == ("", ["all runs"])
    assert fs.common_keys(["a = 1, 2"]) == ("", ["a = 1, 2"])  # a value with a comma: as given
    leg, h1 = fs.legend_below(["x" * 10] * 3, width=800)
    _, h3 = fs.legend_below(["x" * 100] * 3, width=800)  # one 598 px entry per row
    _, ht = fs.legend_below(["x" * 10] * 3, title="keys", width=800)
    assert leg["yref"] == "container" and h3 - h1 == 2 * (ht - h1) > 0


def test_metric_cdf_spec_steps_to_one_over_each_sample(ds):
    ya, yb = np.array([3.0, 1.0, 2.0, np.nan]), np.array([1.5, 2.5])
    spec = cmp.spec_metric_distributions(ya, yb, ("original", "degraded"), "y (last) [m]", "y: original vs degraded")
    _validate(spec)
    a, b = spec["data"]
    assert a["name"] == "original (n = 3)" and b["name"] == "degraded (n = 2)"
    np.testing.assert_allclose(fs.decode(a["x"]), [1.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(fs.decode(a["y"]), [0.0, 1 / 3, 2 / 3, 1.0], rtol=1e-6)
    assert spec["layout"]["xaxis"]["title"]["text"] == "y (last) [m]"


def test_report_sections_write_these_specs_and_no_png_in_interactive_mode(ds, tmp_path):
    from stochveh.analysis.sections import FigureWriter, fatigue_section, populations_section

    figs = FigureWriter(tmp_path / "figures", tmp_path, mode="interactive")
    cache: dict = {}
    html = fatigue_section(ds, figs, {}, cache)["html"] + populations_section(ds, figs, {}, cache)["html"]
    figs.close()
    names = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert names == ["compare_force.js", "fatigue_cycles_force.js", "fatigue_damage_force.js"]
    for name in names:
        m = re.match(r'stochvehFigure\(("[^"]*"),(.*)\);\s*$', (tmp_path / "figures" / name).read_text(), re.S)
        assert f'id="{json.loads(m.group(1))}"' in html
        assert fs.problems(json.loads(m.group(2))) == []
    spec = json.loads(re.match(r".*?,(.*)\);\s*$", (tmp_path / "figures" / "compare_force.js").read_text(), re.S).group(1))
    assert spec["layout"]["title"]["text"] == "force: original vs degraded (road = C)"


def test_one_value_per_run_compares_populations_by_their_cdfs(ds, tmp_path):
    from stochveh.analysis.sections import FigureWriter, populations_section

    one = ds.isel(time=[-1])  # like a python-template study: the function's value per run
    figs = FigureWriter(tmp_path / "figures", tmp_path, mode="interactive")
    populations_section(one, figs, {}, {})
    figs.close()
    text = (tmp_path / "figures" / "compare_force.js").read_text()
    spec = json.loads(re.match(r".*?,(.*)\);\s*$", text, re.S).group(1))
    _validate(spec)
    assert spec["layout"]["xaxis"]["title"]["text"] == "force (last) [N]"
    a = spec["data"][0]
    assert a["name"] == f"original (n = {PER - 1})"  # road C cell, the nominal run left out
    cell = one.isel(run=np.flatnonzero((one["population"].values == "original") & (one["road"].values == "C")))
    np.testing.assert_allclose(fs.decode(a["x"])[1:], np.sort(cell["force"].values[1:, 0]))


def test_user_text_is_shown_as_typed_never_markup(ds):
    a, b = ds.isel(run=slice(1, PER)), ds.isel(run=slice(PER + 1, 2 * PER))
    bad = '<img src=x onerror="alert(1)">'
    res = fat.fatigue_ensemble(ds.rename({"force": bad}), bad, transfer=2.0)
    parts = [(f"population = {bad}", res)]
    specs = [cmp.spec_overlaid_envelopes(a, b, "force", (bad, "b")), cmp.spec_metric_distributions([1.0, 2.0], [1.5], (bad, "b")),
             fat.spec_cycle_spectra(ds, res, parts), fat.spec_damage_by_group(parts, channel=bad)]
    for spec in specs:
        text = fs.dumps(spec)
        assert "<img" not in text and "&lt;img src=x" in text
