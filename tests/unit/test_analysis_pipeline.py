"""The ``python`` template, the saltelli/morris designs, report sections and the analyze CLI,
through the study pipeline (small studies of analytic functions, seconds each)."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from stochveh.analysis.cli import app as analyze_app
from stochveh.analysis.sections import report_sections
from stochveh.errors import ModelError, SpecError
from stochveh.params import ParameterTree
from stochveh.uq import designs
from stochveh.vehicles.python_fn import make_python_template
from stochveh.vehicles.python_fn.testfunctions import ishigami_indices

TF = "stochveh.vehicles.python_fn.testfunctions"
PI = math.pi


# -- designs ----------------------------------------------------------------------------------


def test_saltelli_and_morris_registered_with_row_counts():
    assert {"saltelli", "morris"} <= set(designs.design_names())
    assert designs.DESIGN_OPTIONS["saltelli"] == {"calc_second_order", "scramble"}
    u = designs.sample("saltelli", 16, 4, np.random.default_rng(0))
    assert u.shape == (16 * 10, 4) and u.min() > 0 and u.max() < 1
    u2 = designs.sample("saltelli", 16, 4, np.random.default_rng(0), calc_second_order=False)
    assert u2.shape == (16 * 6, 4)
    np.testing.assert_array_equal(u, designs.sample("saltelli", 16, 4, np.random.default_rng(0)))
    m = designs.sample("morris", 12, 3, np.random.default_rng(1))
    assert m.shape == (48, 3)
    np.testing.assert_allclose(np.unique(m), [0.125, 0.375, 0.625, 0.875])
    # each trajectory changes one factor per step
    steps = np.diff(m.reshape(12, 4, 3), axis=1)
    assert np.all(np.count_nonzero(steps, axis=2) == 1)
    assert designs.sample("morris", 12, 3, np.random.default_rng(1), optimal_trajectories=5).shape == (20, 3)
    g = designs.sample("morris", 12, 3, np.random.default_rng(1), levels="grid")
    assert g.min() == pytest.approx(1e-12) and g.max() == pytest.approx(1 - 1e-12)


@pytest.mark.parametrize("method,n,opts,key", [
    ("saltelli", 24, {}, "design.samples"),
    ("saltelli", 16, {"calc_second_order": "yes"}, "design.calc_second_order"),
    ("morris", 10, {"num_levels": 3}, "design.num_levels"),
    ("morris", 10, {"optimal_trajectories": 10}, "design.optimal_trajectories"),
    ("morris", 10, {"levels": "edges"}, "design.levels"),
])
def test_design_option_errors(method, n, opts, key):
    with pytest.raises(SpecError) as exc:
        designs.sample(method, n, 3, np.random.default_rng(0), **opts)
    assert exc.value.key == key


# -- python template --------------------------------------------------------------------------


def test_python_template_nominal_channels_simulate():
    tpl = make_python_template(f"python:{TF}:ishigami")
    assert dict(tpl.nominal("")) == {"x1": 0.0, "x2": 0.0, "x3": 0.0, "a": 7.0, "b": 0.1}
    assert [c.name for c in tpl.channels(tpl.nominal(""))] == ["y"]
    scen = ParameterTree.from_nested(tpl.scenario_defaults)
    r = tpl.simulate(tpl.nominal("").with_values({"x1": 1.0, "x2": 0.5}), scen, None, np.random.SeedSequence(0))
    assert r.time.tolist() == [0.0]
    assert r.channels["y"][0] == pytest.approx(math.sin(1.0) + 7 * math.sin(0.5) ** 2)
    assert make_python_template(f"python:{TF}:ishigami") is tpl
    from stochveh.vehicles.base import get_template

    assert get_template(f"python:{TF}:ishigami") is tpl


def test_python_template_time_outputs_and_reserved_arguments(tmp_path, monkeypatch):
    src = textwrap.dedent('''
        import numpy as np

        def hist(gain=2.0, offset="3 mm", time=None, seed=None):
            rng = np.random.default_rng(seed)
            return {"a": gain * time, "b": offset, "noise": rng.normal(size=time.size)}

        def own_time(gain=1.0):
            t = np.linspace(0.0, 10.0, 11)
            return {"time": t, "z": gain * t}

        def short(gain=1.0):
            return np.ones(3)

        def no_default(x, y=1.0):
            return x
    ''')
    (tmp_path / "userfns.py").write_text(src)
    monkeypatch.chdir(tmp_path)
    tpl = make_python_template("python:userfns.py:hist")
    assert dict(tpl.nominal("")) == {"gain": 2.0, "offset": pytest.approx(0.003)}
    assert [c.name for c in tpl.channels(tpl.nominal(""))] == ["a", "b", "noise"]
    scen = ParameterTree.from_nested(tpl.scenario_defaults).with_raw({"duration": "2 s", "output_rate": "5 Hz"})
    r = tpl.simulate(tpl.nominal(""), scen, None, np.random.SeedSequence(4))
    np.testing.assert_allclose(r.time, np.arange(11) / 5)
    np.testing.assert_allclose(r.channels["a"], 2 * r.time)
    np.testing.assert_allclose(r.channels["b"], 0.003)
    r2 = tpl.simulate(tpl.nominal(""), scen, None, np.random.SeedSequence(4))
    np.testing.assert_array_equal(r.channels["noise"], r2.channels["noise"])
    # the function's own time axis is interpolated onto the study's
    own = make_python_template("python:userfns:own_time")  # bare module name found in the working dir
    r3 = own.simulate(own.nominal(""), scen, None, None)
    np.testing.assert_allclose(r3.channels["z"], r3.time)
    long = scen.with_raw({"duration": "20 s"})
    with pytest.raises(ModelError, match="does not cover"):
        own.simulate(own.nominal(""), long, None, None)
    with pytest.raises(ModelError, match="3 samples"):
        make_python_template("python:userfns.py:short").simulate(ParameterTree({"gain": 1.0}), scen, None, None)
    with pytest.raises(SpecError, match="no default for x"):
        make_python_template("python:userfns.py:no_default")


@pytest.mark.parametrize("spec,text", [
    ("python:no_such_module_xyz:f", "importable module"),
    (f"python:{TF}:nope", "function named 'nope'"),
    ("python:justone", "python:MODULE:FUNCTION"),
    ("python:math:pi", "callable"),
    ("python:missing_file.py:f", "existing file"),
])
def test_python_template_spec_errors(spec, text):
    with pytest.raises(SpecError, match=text) as exc:
        make_python_template(spec)
    assert exc.value.key == "model.template"


# -- pipeline: study -> store -> analysis -> sections / CLI -------------------------------------


def _study(tmp_path: Path, name: str, body: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'type = "study"\nname = "{name}"\nseed = 5\n' + textwrap.dedent(body))
    return p


def _uniform(path, low, high):
    return f'[[factors]]\npath = "{path}"\ndist = "uniform"\nkind = "absolute"\nlow = {low}\nhigh = {high}\n'


@pytest.fixture(scope="module")
def ishigami_study(tmp_path_factory):
    from stochveh import open_study
    from stochveh.runner import run_study

    tmp = tmp_path_factory.mktemp("ish")
    body = f'[model]\ntemplate = "python:{TF}:ishigami"\n[design]\nmethod = "saltelli"\nsamples = 256\ncalc_second_order = false\n'
    body += "".join(_uniform(f"x{i}", -PI, PI) for i in (1, 2, 3))
    out = tmp / "out"
    run_study(_study(tmp, "ish", body), out=out, progress=False, report=False)
    return out, open_study(out)


def test_ishigami_through_the_pipeline(ishigami_study):
    from stochveh.analysis.sensitivity import sensitivity_from_study

    _, ds = ishigami_study
    assert ds.sizes["run"] == 256 * 5 + 1
    res = sensitivity_from_study(ds, "y", "last", n_boot=50)
    ref = ishigami_indices()
    assert res.attrs["method"] == "sobol" and "nominal: 1" in res.attrs["runs"]
    np.testing.assert_allclose(res["S1"].values, ref["S1"], atol=0.1)
    np.testing.assert_allclose(res["ST"].values, ref["ST"], atol=0.1)


def test_report_sections_on_ishigami(ishigami_study, tmp_path):
    _, ds = ishigami_study
    secs = report_sections(ds, tmp_path / "figures")
    assert [s["title"] for s in secs] == ["Fatigue", "Sensitivity", "Reliability"]
    assert "no rainflow" in secs[0]["html"]
    assert 'src="figures/sensitivity_sobol_y.png"' in secs[1]["html"]
    assert (tmp_path / "figures" / "sensitivity_sobol_y.png").is_file()
    assert "not independent draws" in secs[2]["html"]
    with pytest.raises(SpecError, match="sensitivity.nope"):
        report_sections(ds, tmp_path / "figures", {"sensitivity": {"nope": 1}})


@pytest.fixture(scope="module")
def sine_study(tmp_path_factory):
    from stochveh import open_study
    from stochveh.runner import run_study

    tmp = tmp_path_factory.mktemp("sine")
    body = f'[model]\ntemplate = "python:{TF}:sine_load"\n[scenario]\nduration = "5 s"\noutput_rate = "40 Hz"\n'
    body += '[design]\nmethod = "lhs"\nsamples = 30\n'
    body += _uniform("amplitude", 500.0, 1500.0) + _uniform("mean", -100.0, 100.0)
    out = tmp / "out"
    run_study(_study(tmp, "sine", body), out=out, progress=False, report=True)
    return out, open_study(out)


def test_fatigue_of_sine_runs_equals_n_over_N(sine_study):
    from stochveh.analysis.fatigue import SNCurve, fatigue_ensemble

    _, ds = sine_study
    sn = SNCurve(m=3.0, C=1e15)
    res = fatigue_ensemble(ds, "load", sn, transfer=1e3)
    amp = ds["design"].sel(factor="amplitude").sel(run=res["run"]).values
    # 5 whole periods of range 2 A (x 1e3 Pa/N): D = 5 (2e3 A)^3 / C
    np.testing.assert_allclose(res["damage"].values, 5 * (2e3 * amp) ** 3 / 1e15, rtol=1e-9)
    assert res.attrs["n_excluded"] == 1  # the nominal run


def test_study_report_has_analysis_sections(sine_study):
    out, _ = sine_study
    page = (out / "report" / "index.html").read_text()
    for title in ("<h2>Fatigue</h2>", "<h2>Sensitivity</h2>", "<h2>Reliability</h2>"):
        assert title in page
    assert "analysis failed" not in page
    assert "Placeholder material data" in page
    assert (out / "report" / "figures" / "fatigue_cycles_load.js").is_file()  # interactive by default: a spec, no PNG
    assert (out / "report" / "figures" / "sensitivity_tornado_load.js").is_file()
    assert (out / "report" / "figures" / "reliability_load.js").is_file()


def test_report_sections_config_overrides(sine_study, tmp_path):
    _, ds = sine_study
    cfg = {"fatigue": {"sn": {"detail_category": "71 MPa"}, "transfer": {"load": 1e5}},
           "reliability": {"thresholds": {"load": "1.2 kN"}, "extreme": "none"}, "sensitivity": {"enabled": False}}
    secs = report_sections(ds, tmp_path / "f", cfg)
    assert [s["title"] for s in secs] == ["Fatigue", "Reliability"]
    assert "Placeholder" not in secs[0]["html"] and "100000 Pa/N" in secs[0]["html"]
    assert "1200 (given)" in secs[1]["html"]


def test_analyze_cli(sine_study, ishigami_study, tmp_path):
    out, ds = sine_study
    ish_out, _ = ishigami_study
    runner = CliRunner()
    r = runner.invoke(analyze_app, ["fatigue", str(out), "--m", "3", "--C", "1e15", "--transfer", "1000", "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["n_excluded"] == 1 and len(data["damage"]) == 30
    r = runner.invoke(analyze_app, ["reliability", str(out), "--threshold", "1200", "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    peaks = np.abs(ds["load"].values[1:]).max(axis=1)
    assert data["k"] == int(np.sum(peaks > 1200)) and data["n"] == 30
    r = runner.invoke(analyze_app, ["sensitivity", str(ish_out), "--metric", "last"])
    assert r.exit_code == 0 and "S1" in r.output
    r = runner.invoke(analyze_app, ["compare", str(out), str(out), "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["damage_ratio"] == [pytest.approx(1.0)]
    # a Dataset file works too
    nc = tmp_path / "ds.zarr"
    ds[["load", "design", "unit_design", "status"]].to_zarr(nc, consolidated=False)
    r = runner.invoke(analyze_app, ["sensitivity", str(nc), "--method", "correlation", "--n-boot", "0", "--json"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(analyze_app, ["fatigue", str(out), "--channel", "nope"])
    assert r.exit_code == 2 and "--channel" in r.output
    r = runner.invoke(analyze_app, ["fatigue", str(out), "--m", "3"])
    assert r.exit_code == 2 and "S-N curve" in r.output
