"""Interactive specs of the sensitivity and reliability figures (issue 16): each spec names its
axes and legend entries (fs.problems), passes plotly's own schema validation, and draws the
numbers of the analysis result it is given; the report sections write specs, not PNGs, in the
interactive mode and still draw the same PNGs in the png mode."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import xarray as xr

from stochveh import figspec as fs
from stochveh.analysis import reliability as rel
from stochveh.analysis import sensitivity as sens

go = pytest.importorskip("plotly.graph_objects")


def _valid(spec: dict) -> dict:
    assert fs.problems(spec) == []
    go.Figure(spec)  # raises on any property or value plotly.js does not know
    json.loads(fs.dumps(spec))
    return spec["layout"]


def _title(layout: dict, axis: str) -> str:
    return layout[axis]["title"]["text"]


def test_tornado_bars_are_the_measure_sorted_by_magnitude_with_their_intervals():
    # y = 2 x0 - x1 (+ a little noise): SRC_j = b_j s_j / s_y of the least-squares fit (about 2/sqrt(5), -1/sqrt(5), 0)
    rng = np.random.default_rng(3)
    X = rng.random((300, 3))
    y = 2 * X[:, 0] - X[:, 1] + 0.05 * rng.normal(size=300)
    res = sens.correlation_indices(X, y, ["spring.rate", "damper.scale", "inert"], n_boot=40)
    res.attrs.update(channel="spring_force", metric="peak")
    spec = sens.spec_tornado(res, "src")
    lay = _valid(spec)
    bar = spec["data"][0]
    v = res["value"].sel(measure="src").values
    order = np.argsort(np.abs(v))
    assert bar["y"] == ["inert", "damper.scale", "spring.rate"]  # plotly's first category is the bottom bar: largest on top
    np.testing.assert_allclose(fs.decode(bar["x"]), v[order], rtol=1e-6)
    beta = np.linalg.lstsq(np.c_[np.ones(300), X], y, rcond=None)[0][1:]
    np.testing.assert_allclose(fs.decode(bar["x"])[::-1], beta * X.std(axis=0, ddof=1) / y.std(ddof=1),
                               rtol=1e-5, atol=1e-6)
    lo, hi = res["low"].sel(measure="src").values[order], res["high"].sel(measure="src").values[order]
    np.testing.assert_allclose(fs.decode(bar["error_x"]["arrayminus"]), v[order] - lo, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(fs.decode(bar["error_x"]["array"]), hi - v[order], rtol=1e-5, atol=1e-7)
    assert bar["marker"]["color"][1] == fs.color(3) and bar["marker"]["color"][2] == fs.color(0)  # negative red, positive blue
    assert _title(lay, "xaxis") == "SRC" and _title(lay, "yaxis") == "factor" and lay["xaxis"]["range"] == [-1.05, 1.05]
    assert "SRC of spring_force peak" in lay["title"]["text"] and "n = 300" in lay["title"]["text"] and "R² = " in lay["title"]["text"]
    # an undefined measure is said so, not drawn as a value
    res["value"].loc[{"measure": "src", "factor": "inert"}] = np.nan
    bar = sens.spec_tornado(res, "src")["data"][0]
    assert "undefined" in bar["customdata"]


def _sobol_result() -> xr.Dataset:
    from stochveh.uq.salib_designs import saltelli_design

    u = saltelli_design(64, 3, np.random.default_rng(0), calc_second_order=False)
    y = 3 * u[:, 0] + u[:, 1] ** 2
    res = sens.sobol_indices(y, 3, ["a", "b", "c"], calc_second_order=False, n_boot=40)
    res.attrs.update(channel="y", metric="last")
    return res


def test_sobol_spec_bars_and_half_widths_are_the_indices():
    res = _sobol_result()
    spec = sens.spec_sobol_bars(res)
    lay = _valid(spec)
    s1, st = spec["data"]
    assert s1["name"] == "S1 (first order)" and st["name"] == "ST (total)" and s1["x"] == ["a", "b", "c"]
    np.testing.assert_allclose(fs.decode(s1["y"]), res["S1"].values, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(fs.decode(st["y"]), res["ST"].values, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(fs.decode(st["error_y"]["array"]), np.abs(res["ST_conf"].values), rtol=1e-6)
    # V(3a) = 9/12, V(b^2) = 4/45, c inert (analytic): a dominates
    assert fs.decode(s1["y"])[0] == pytest.approx(0.75 / (0.75 + 4 / 45), abs=0.1)
    assert _title(lay, "yaxis") == "Sobol' index [-]" and _title(lay, "xaxis") == "factor" and "(N = " in lay["title"]["text"]


def test_morris_spec_points_are_mu_star_and_sigma_with_the_output_unit():
    from SALib.sample import morris as morris_sample

    problem = {"num_vars": 3, "names": ["k", "c", "z"], "bounds": [[0.0, 1.0]] * 3}
    X = morris_sample.sample(problem, 12, num_levels=4, seed=1)
    y = 5.0 * X[:, 0] + 1.0 * X[:, 1] ** 2
    res = sens.morris_indices(X, y, ["k", "c", "z"], n_boot=50)
    res.attrs.update(channel="force", metric="rms", units="N")
    spec = sens.spec_morris(res)
    lay = _valid(spec)
    pts, line = spec["data"]
    assert pts["text"] == ["k", "c", "z"] and line["name"] == "sigma = mu*"
    np.testing.assert_allclose(fs.decode(pts["x"]), res["mu_star"].values, rtol=1e-6)
    np.testing.assert_allclose(fs.decode(pts["y"]), res["sigma"].values, rtol=1e-6, atol=1e-7)
    assert fs.decode(pts["x"])[0] == pytest.approx(5.0, rel=1e-6)  # linear factor: every elementary effect is its slope
    assert _title(lay, "xaxis") == "mu* (mean |elementary effect|) [N]" and _title(lay, "yaxis") == "sigma [N]"
    # the PNG names the same unit
    ax = sens.plot_morris(res)
    assert ax.get_xlabel() == _title(lay, "xaxis") and ax.get_ylabel() == "sigma [N]"


def _study(n=40, n_t=201, populations=False):
    """Runs: force(t) = A (1 + 0.5 u0) sin(2 pi t) + 50 u1 t; the third factor is inert."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 2.0, n_t)
    u = rng.random((n, 3))
    u[0] = 0.5
    force = 1000 * (1 + 0.5 * u[:, :1]) * np.sin(2 * np.pi * t) + 50 * u[:, 1:2] * t
    sample = np.arange(n) - 1
    data = {"force": (("run", "time"), force, {"units": "N"}), "design": (("run", "factor"), 1 + 0.1 * (u - 0.5)),
            "unit_design": (("run", "factor"), u), "status": ("run", np.array(["done"] * n, dtype=object)), "sample": ("run", sample)}
    attrs = {"design_method": "lhs", "design_options": json.dumps({"samples": n}), "n_factors": 3, "group_columns": ""}
    if populations:
        data["population"] = ("run", np.array(["original"] * (n // 2) + ["degraded"] * (n - n // 2), dtype=object))
        data["sample"] = ("run", np.r_[np.arange(n // 2) - 1, np.arange(n - n // 2) - 1])
        force[n // 2:] *= 1.3
        attrs["group_columns"] = "population"
    return xr.Dataset(data, coords={"run": np.arange(n), "time": t, "factor": ["spring.rate", "damper.scale", "inert"]}, attrs=attrs)


def test_heatmap_spec_cells_are_the_time_resolved_index():
    ds = _study()
    tr = sens.time_resolved_sensitivity(ds, "force", n_windows=4)
    spec = sens.spec_sensitivity_heatmap(tr)
    lay = _valid(spec)
    hm = spec["data"][0]
    z = fs.decode(hm["z"])
    assert z.shape == (3, 4) and hm["y"] == ["spring.rate", "damper.scale", "inert"]
    np.testing.assert_allclose(z, tr.values, rtol=1e-6, atol=1e-7)
    edges = fs.decode(hm["x"])  # cell edges: each window from its start to its end
    np.testing.assert_allclose(edges, np.append(tr["window_start"].values, tr["window_end"].values[-1]), rtol=1e-6)
    assert hm["zmin"] == -1.0 and hm["zmax"] == 1.0 and hm["colorbar"]["title"]["text"] == "srrc"  # signed measure: symmetric scale
    assert _title(lay, "xaxis") == "time [s]" and _title(lay, "yaxis") == "factor"
    assert z[0, 1] > 0.9  # the amplitude factor drives the rms of every window


def test_exceedance_spec_draws_the_sorted_runs_the_fit_and_the_threshold():
    rng = np.random.default_rng(2)
    v = rng.gumbel(100.0, 10.0, 60)
    v[5] = np.nan  # a failed run is left out
    fit = rel.fit_extremes(v[np.isfinite(v)], "gumbel")
    spec = rel.spec_exceedance(v, fit, 140.0, label="spring_force peak", units="N")
    lay = _valid(spec)
    runs, model = spec["data"]
    y = np.sort(v[np.isfinite(v)])[::-1]
    np.testing.assert_array_equal(fs.decode(runs["x"]), y)
    np.testing.assert_allclose(fs.decode(runs["y"]), np.arange(1, 60) / 60.0)  # Weibull plotting positions i/(n+1), n = 59
    g = fs.decode(model["x"])
    np.testing.assert_allclose(fs.decode(model["y"]), fit.dist.sf(g), rtol=1e-12)
    assert model["name"] == "GUMBEL fit" and g.max() > 140.0  # the model is drawn beyond the threshold
    (thr,) = lay["shapes"]
    assert thr["x0"] == thr["x1"] == 140.0 and thr["showlegend"] and thr["name"] == "threshold 140 N"
    assert _title(lay, "xaxis") == "spring_force peak [N]" and lay["xaxis"]["automargin"]  # the x label is kept inside the figure
    assert "P(Y > y)" in _title(lay, "yaxis") and lay["yaxis"]["type"] == "log"
    assert rel.plot_exceedance(v, fit, 140.0, label="spring_force peak", units="N").get_ylabel() == _title(lay, "yaxis")


def _specs(folder):
    out = {}
    for p in sorted(folder.glob("*.js")):
        m = re.match(r'stochvehFigure\(("[^"]*"),(.*)\);\s*$', p.read_text(), re.S)
        out[p.stem] = json.loads(m.group(2))
    return out


@pytest.mark.parametrize("populations", [False, True])
def test_sections_write_specs_in_interactive_mode_and_pngs_in_png_mode(tmp_path, populations):
    from stochveh.analysis.sections import FigureWriter, reliability_section, sensitivity_section

    ds = _study(populations=populations)
    cfg = {"sensitivity": {"n_boot": 30, "n_windows": 4}, "reliability": {"n_boot": 20}}
    w = FigureWriter(tmp_path / "i" / "figures", tmp_path / "i", jobs=1, mode="interactive")
    page = sensitivity_section(ds, w, cfg)["html"] + reliability_section(ds, w, cfg)["html"]
    w.close()
    assert not list((tmp_path / "i" / "figures").glob("*.png"))
    specs = _specs(tmp_path / "i" / "figures")
    assert set(specs) == {"sensitivity_tornado_force", "sensitivity_time_force", "reliability_force"}
    for name, spec in specs.items():
        _valid(spec)
        assert f'data-src="figures/{name}.js"' in page
    tornado = specs["sensitivity_tornado_force"]
    assert tornado["data"][0]["y"][-1] == "spring.rate"  # the amplitude factor is the largest bar
    if populations:  # the first group's figures, titled with it
        assert "population = original" in tornado["layout"]["title"]["text"]
        assert specs["reliability_force"]["layout"]["title"]["text"] == "force: population = original"
        assert fs.decode(specs["reliability_force"]["data"][0]["x"]).size == 19  # the group's 20 runs without its nominal
    else:
        return
    # png mode: the same figures as matplotlib PNGs, no spec files
    w = FigureWriter(tmp_path / "p" / "figures", tmp_path / "p", jobs=1, mode="png")
    sensitivity_section(ds, w, cfg)
    reliability_section(ds, w, cfg)
    w.close()
    pngs = {p.stem for p in (tmp_path / "p" / "figures").iterdir()}
    assert pngs == set(specs) and all(p.suffix == ".png" for p in (tmp_path / "p" / "figures").iterdir())


def _two_population_study(method: str) -> xr.Dataset:
    """Two populations, each with the whole design (nominal row first); y = 3 a + b^2, doubled
    in the degraded population (so its Morris mu* doubles and its Sobol' indices stay)."""
    from SALib.sample import morris as morris_sample

    from stochveh.uq.salib_designs import saltelli_design

    if method == "saltelli":
        u = saltelli_design(32, 3, np.random.default_rng(0), calc_second_order=False)
        opts = {"samples": 32, "calc_second_order": False}
    else:
        u = morris_sample.sample({"num_vars": 3, "names": list("abc"), "bounds": [[0, 1]] * 3}, 8, num_levels=4, seed=1)
        opts = {"trajectories": 8, "num_levels": 4}
    u = np.vstack([np.full((1, 3), 0.5), u])
    m = u.shape[0]
    U = np.vstack([u, u])
    y = 3 * U[:, 0] + U[:, 1] ** 2
    y[m:] *= 2
    return xr.Dataset(
        {"y": (("run", "time"), y[:, None], {"units": "N"}), "design": (("run", "factor"), U), "unit_design": (("run", "factor"), U),
         "status": ("run", np.array(["done"] * 2 * m, dtype=object)), "sample": ("run", np.r_[np.arange(m) - 1, np.arange(m) - 1]),
         "population": ("run", np.array(["original"] * m + ["degraded"] * m, dtype=object))},
        coords={"run": np.arange(2 * m), "time": [0.0], "factor": ["a", "b", "c"]},
        attrs={"design_method": method, "design_options": json.dumps(opts), "group_columns": "population"})


@pytest.mark.parametrize("method", ["saltelli", "morris"])
def test_grouped_sobol_and_morris_tables_and_first_group_spec(tmp_path, method):
    from stochveh.analysis.sections import FigureWriter, sensitivity_section

    ds = _two_population_study(method)
    w = FigureWriter(tmp_path / "figures", tmp_path, jobs=1, mode="interactive")
    page = sensitivity_section(ds, w, {"sensitivity": {"n_boot": 30}})["html"]
    res = sens.sensitivity_from_study(ds, "y", "last", n_boot=30)
    (name, spec), = _specs(tmp_path / "figures").items()
    _valid(spec)
    first = res.isel(group=0)
    # each group's design runs (its nominal run is not one; Morris: runs, not trajectories)
    assert [int(v) for v in res["n_runs"].values] == [ds.sizes["run"] // 2 - 1] * 2
    if method == "saltelli":
        assert name == "sensitivity_sobol_y" and "Sobol&#x27; S1, ST by group" in page
        s1, st = (res[k].transpose("group", "factor").values for k in ("S1", "ST"))
        for j, f in enumerate("abc"):
            assert f"<tr><td>{f}</td><td>S1 {s1[0, j]:.3f}, ST {st[0, j]:.3f}</td><td>S1 {s1[1, j]:.3f}, ST {st[1, j]:.3f}</td></tr>" in page
        np.testing.assert_allclose(fs.decode(spec["data"][0]["y"]), first["S1"].values, rtol=1e-6, atol=1e-7)
    else:
        mu = res["mu_star"].transpose("group", "factor").values
        assert name == "sensitivity_morris_y" and "Morris mu* by group" in page
        assert f"<tr><td>a</td><td>{mu[0, 0]:.4g}</td><td>{mu[1, 0]:.4g}</td></tr>" in page
        assert mu[1, 0] == pytest.approx(2 * mu[0, 0])  # the doubled output doubles every elementary effect
        np.testing.assert_allclose(fs.decode(spec["data"][0]["x"]), first["mu_star"].values, rtol=1e-6)
        assert spec["layout"]["xaxis"]["title"]["text"].endswith("[N]")
    assert "population = original" in spec["layout"]["title"]["text"]
