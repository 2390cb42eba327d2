"""A small real study end to end (issue 16): labelled coordinates, the applied SI values, the
report's cache key, every figure type with its labels, MDF4 / UFF 58 / table exports read back
with their own libraries, and SALib design exchange both ways."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from report_helpers import run_small, small_qc

STUDY = small_qc("qc-small", 11, "2 s", 6, grid=True, jobs=1, damper_transfer="5.0e3", n_boot=100, n_boot_rel=50)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from stochveh import open_study

    f, out = run_small(tmp_path_factory, "qcs", STUDY, 28)
    return f, out, open_study(out)


def test_open_study_labels_populations_grid_and_values(study):
    from stochveh.units import to_si
    from stochveh.vehicles.base import get_template

    _, out, ds = study
    sub = ds.sel(population="degraded")
    assert sub.sizes["run"] == 14 and set(sub["population"].values) == {"degraded"}
    fast = ds.sel({"scenario.speed": to_si("30 mph", "m/s")})
    assert set(fast["scenario.speed_label"].values) == {"30 mph"} and fast.sizes["run"] == 14
    assert ds["scenario.speed"].attrs["units"] == "m/s"
    assert ds.attrs["group_columns"] == "population,scenario.speed"
    assert list(ds["factor_kind"].values) == ["multiply", "multiply"]
    # applied SI value = the template's nominal x the multiplier the run used (population scale included)
    nominal = get_template("quarter_car").nominal("truck_front_corner")
    k0 = float(nominal["spring.rate"])
    np.testing.assert_allclose(ds["parameter_value"].sel(parameter="model.spring.rate").values,
                               k0 * ds["multiplier"].sel(factor="spring.rate").values, rtol=1e-12)
    assert list(ds["parameter_units"].values) == ["N/m", "1"]
    deg = ds.sel(population="degraded")
    orig = ds.sel(population="original")
    np.testing.assert_allclose(deg["multiplier"].sel(factor="damper.scale").values,
                               0.7 * orig["multiplier"].sel(factor="damper.scale").values, rtol=1e-12)


def test_report_is_cached_by_content_and_figures_are_labelled(study):
    from stochveh.report.html import report_key, write_report

    _, out, ds = study
    page = write_report(out, jobs=1, figures="both")  # interactive specs and PNGs
    html = page.read_text()
    key = (out / "report" / ".report_key").read_text().strip()
    assert key == report_key(out, figures="both") != report_key(out)
    mtime = page.stat().st_mtime_ns
    figs = {p.name: p.stat().st_mtime_ns for p in (out / "report" / "figures").iterdir()}
    assert write_report(out, figures="both") == page and page.stat().st_mtime_ns == mtime  # nothing new: nothing written
    assert {p.name: p.stat().st_mtime_ns for p in (out / "report" / "figures").iterdir()} == figs
    # per-group everywhere, with each group's own run count
    assert "population = degraded, scenario.speed = 30 mph" in html and "SRRC by group" in html
    assert "nominal of original" in html and "change of mean" in html and "%" in html
    for name in ("spring_force_runs.png", "fatigue_damage_spring_force.png", "fatigue_cycles_spring_force.png",
                 "sensitivity_tornado_spring_force.png", "sensitivity_time_spring_force.png", "reliability_spring_force.png"):
        assert (out / "report" / "figures" / name).stat().st_size > 5000, name
    assert len(list((out / "report" / "figures").glob("compare_*.png"))) == 1
    # interactive: a spec file per figure, loaded by the page, with plotly.js next to the page
    assert (out / "report" / "plotly.min.js").stat().st_size > 1e6 and 'src="plotly.min.js"' in html
    assert 'data-src="figures/spring_force_runs.js"' in html
    write_report(out, figures="png")  # a mode change redraws; the other mode's files go
    assert not list((out / "report" / "figures").glob("*.js")) and "div class=\"plot\"" not in page.read_text()


def _texts(fig) -> list[str]:
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title(), ax.get_title("left")]
        leg = ax.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
    return out


def test_every_figure_type_has_its_labels(study):
    from stochveh.analysis import compare as cmp
    from stochveh.analysis import fatigue as fat
    from stochveh.analysis import reliability as rel
    from stochveh.analysis import sensitivity as sens
    from stochveh.report.plots import channel_figure
    from stochveh.results.store import load_channels

    _, _, ds = study
    ds = load_channels(ds)
    fig = channel_figure(ds, "spring_force", (5.0, 95.0))
    t = _texts(fig)
    assert "spring_force [N]" in t and "time [s]" in t and "p5 percentile" in t and "p95 percentile" in t
    assert "min-max envelope" in t and "mean" in t and any(x.startswith("std of spring_force") for x in t)
    res = fat.fatigue_ensemble(ds, "spring_force", transfer=5e3)
    parts = [(g, res.sel(run=res["run"].values[res["group"].values == g])) for g in dict.fromkeys(res["group"].values)]
    t = _texts(fat.plot_damage_by_group(parts, channel="spring_force").figure)
    assert "Miner damage per run [-]" in t and not any(x == "runs" for x in t)  # no fractional "runs" axis
    t = _texts(fat.plot_cycle_spectra(ds, res, parts).figure)
    assert "stress range S [Pa]" in t and any("(6 runs)" in x for x in t)
    ax = fat.plot_damage_distribution(res["damage"].values)
    assert all(float(v).is_integer() for v in ax.yaxis.get_major_locator().tick_values(*ax.get_ylim()))
    s = sens.sensitivity_from_study(ds, "spring_force", group=0, n_boot=50)
    assert "SRRC" in _texts(sens.plot_tornado(s, "srrc").figure)
    tr = sens.time_resolved_sensitivity(ds, "spring_force", n_windows=4, group=0)
    assert "time [s]" in _texts(sens.plot_sensitivity_heatmap(tr).figure)
    y, _ = rel.run_metric(ds, "spring_force", runs_subset=ds.sel(population="original")["run"].values)
    ax = rel.plot_exceedance(y.values, rel.fit_extremes(y.values, "gumbel"), float(y.max()), label="spring_force peak", units="N")
    assert "spring_force peak [N]" in _texts(ax.figure)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = ax.figure
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = ax.xaxis.label.get_window_extent(canvas.get_renderer())
    assert box.y0 >= 0 and box.x0 >= 0 and box.x1 <= fig.bbox.x1  # the x label is inside the figure
    a = ds.sel(population="original")
    b = ds.sel(population="degraded")
    t = _texts(cmp.plot_overlaid_envelopes(a, b, "spring_force", ("original", "degraded")).figure)
    assert "spring_force [N]" in t and any("p5-p95" in x for x in t)


def test_exports_mdf_uff_table_read_back(study, tmp_path):
    from asammdf import MDF
    import pyuff

    from stochveh.results.export import export_study
    from stochveh.results.store import load_channels

    _, out, ds = study
    ds = load_channels(ds)
    export_study(out, "mdf", out=tmp_path / "mdf")
    m = MDF(tmp_path / "mdf" / "r000010.mf4")
    sig = m.get("damper_force")
    np.testing.assert_array_equal(sig.samples, ds["damper_force"].values[10])
    np.testing.assert_allclose(sig.timestamps, ds["time"].values)
    assert sig.unit == "N"
    props = m.header._common_properties  # the header comment's common_properties, parsed by asammdf
    assert props["population"] == "original" and props["scenario.speed"].startswith("30 mph")
    assert props["factor damper.scale"].endswith("(multiplier)")
    m.close()
    export_study(out, "uff", out=tmp_path / "uff")
    sets = pyuff.UFF(str(tmp_path / "uff" / "r000010.uff")).read_sets()
    assert [s["type"] for s in sets] == [58, 58, 58]
    byname = {s["id1"].split(" ")[0]: s for s in sets}
    np.testing.assert_allclose(byname["spring_force"]["data"], ds["spring_force"].values[10], rtol=1e-4)
    assert "scenario.speed=30 mph" in byname["spring_force"]["id3"]
    export_study(out, "table", out=tmp_path / "tab")
    with open(tmp_path / "tab" / "table.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 28 and rows[10]["run_id"] == "r000010" and rows[10]["eval_id"] == "11"
    assert float(rows[10]["spring_force:peak [N]"]) == pytest.approx(np.abs(ds["spring_force"].values[10]).max(), rel=1e-9)
    assert float(rows[10]["model.spring.rate [N/m]"]) == pytest.approx(float(ds["parameter_value"].values[10, 0]), rel=1e-9)
    assert rows[10]["spring_force:damage"] and not rows[10].get("sprung_accel:damage")
    from stochveh.errors import SpecError

    with pytest.raises(SpecError, match="one of dat, csv"):
        export_study(out, "xls")


def test_salib_design_exchange_both_ways(tmp_path):
    from SALib.analyze import sobol as salib_sobol
    from SALib.sample import sobol as salib_sample

    from stochveh import open_study
    from stochveh.analysis.sensitivity import sensitivity_from_study
    from stochveh.runner import run_study
    from stochveh.spec.study import load_study
    from stochveh.uq.salib_designs import export_salib, import_salib, read_salib_problem

    tf = "stochveh.vehicles.python_fn.testfunctions"
    factors = "".join(f'[[factors]]\npath = "x{i}"\ndist = "uniform"\nkind = "absolute"\nlow = 0.0\nhigh = 1.0\n' for i in (1, 2, 3))
    # stochveh -> SALib: the exported rows and problem give SALib's analyzer our runs' outputs
    f = tmp_path / "lin.toml"
    f.write_text(f'type = "study"\nname = "lin"\nseed = 3\n[model]\ntemplate = "python:{tf}:linear"\n'
                 f'[design]\nmethod = "saltelli"\nsamples = 32\ncalc_second_order = false\n' + factors)
    spec = load_study(f)
    paths = export_salib(spec, tmp_path / "salib")
    prob = read_salib_problem(paths["problem.json"])
    assert prob["names"] == ["x1", "x2", "x3"] and prob["dists"] == ["unif"] * 3
    assert read_salib_problem(paths["problem.txt"])["bounds"] == [[0.0, 1.0]] * 3
    X = np.loadtxt(paths["samples.txt"])
    run_study(f, out=tmp_path / "lin", progress=False, report=False)
    ds = open_study(tmp_path / "lin")
    y = ds["y"].values[1:, 0]  # nominal run first
    np.testing.assert_allclose(y, X[:, 0] - 2 * X[:, 1] + 0.5 * X[:, 2], rtol=1e-12)
    ref = salib_sobol.analyze(prob, y, calc_second_order=False, num_resamples=20, seed=1)
    ours = sensitivity_from_study(ds, "y", n_boot=20)
    np.testing.assert_allclose(ours["S1"].values, ref["S1"], rtol=1e-9)
    # SALib -> stochveh: a SALib sample imported as a matrix design runs and is analysed as Saltelli
    Xs = salib_sample.sample(prob, 32, calc_second_order=False, seed=9)
    np.savetxt(tmp_path / "X.txt", Xs)
    info = import_salib(paths["problem.json"], tmp_path / "X.txt", tmp_path / "imp.csv", structure="saltelli",
                        calc_second_order=False)
    assert info["rows"] == 32 * 5 and 'structure = "saltelli"' in info["toml"]
    g = tmp_path / "imp.toml"
    g.write_text(f'type = "study"\nname = "imp"\nseed = 3\n[model]\ntemplate = "python:{tf}:linear"\n'
                 + info["toml"] + "\n" + factors)
    run_study(g, out=tmp_path / "imp", progress=False, report=False)
    di = open_study(tmp_path / "imp")
    yi = di["y"].values[:, 0]
    ref = salib_sobol.analyze(prob, yi, calc_second_order=False, num_resamples=20, seed=1)
    ours = sensitivity_from_study(di, "y", n_boot=20)
    assert ours.attrs["method"] == "sobol"
    np.testing.assert_allclose(ours["S1"].values, ref["S1"], rtol=1e-9)
    # the linear model's exact first-order indices: c_i^2 / sum c^2 (uniform factors)
    np.testing.assert_allclose(ours["S1"].values, np.array([1, 4, 0.25]) / 5.25, atol=0.15)
    from stochveh.errors import SpecError

    with pytest.raises(SpecError, match="multiple of 5 rows"):
        np.savetxt(tmp_path / "bad.txt", Xs[:-1])
        import_salib(paths["problem.json"], tmp_path / "bad.txt", tmp_path / "bad.csv", structure="saltelli", calc_second_order=False)


def test_report_in_two_processes_equals_report_in_one(study):
    """With interactive figures, fatigue and reliability (and, once scipy.special is imported,
    every second channel figure) are computed in a forked process: the page (up to the figure
    element numbers and the time stamp) and every figure file are the same as when everything
    runs in one process."""
    from report_helpers import snapshot

    _, out, _ = study
    one, two = snapshot(out, 1, "interactive"), snapshot(out, 2, "interactive")
    assert one[0] == two[0] and one[1] == two[1] and len(one[1]) >= 1


def test_preload_imports_what_the_report_needs(study):
    """`stochveh run` imports the report's libraries while its workers run (report.html.preload):
    once the preload thread is done, writing the report imports nothing heavy of its own."""
    import subprocess
    import sys

    _, out, _ = study
    code = ("import sys; from stochveh.report.html import preload, write_report; preload().join(); "
            "before = set(sys.modules); write_report(sys.argv[1], force=True); "
            "print(sorted(m for m in set(sys.modules) - before if m.split('.')[0] in "
            "('xarray', 'pandas', 'scipy', 'zarr', 'numcodecs') or m.startswith('stochveh.analysis')))")
    res = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]", res.stdout


def test_report_reads_the_template_hooks_from_study_json(study):
    """study.json records what the report needs from the template (its own sections, its default
    analysis channels), so a quarter-car report does not import the template and its kernels."""
    import json
    import subprocess
    import sys

    _, out, _ = study
    hooks = json.loads((out / "study.json").read_text())["template_hooks"]
    from stochveh.vehicles import get_template

    tpl = get_template("quarter_car")
    assert hooks == {"report_sections": hasattr(tpl, "report_sections"), "analysis_channels": tpl.analysis_channels(None)}
    code = ("import sys; from stochveh.report.html import write_report; write_report(sys.argv[1], force=True); "
            "print(sorted(m for m in sys.modules if m.startswith('stochveh.vehicles.')))")
    res = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True)
    assert "stochveh.vehicles.quarter_car" not in res.stdout, res.stdout
