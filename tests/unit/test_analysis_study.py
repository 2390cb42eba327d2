"""Analysis functions on synthetic study Datasets (the store's data model), built here.

Data model: dims ``run``/``time``; channels (run, time) with units; ``status``; ``design`` and
``unit_design`` (run, factor); ``sample`` (-1 = nominal); attrs ``design_method`` /
``design_options``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr

from stochveh.analysis import compare as cmp
from stochveh.analysis import fatigue as fat
from stochveh.analysis import reliability as rel
from stochveh.analysis import sensitivity as sens
from stochveh.errors import SpecError


def make_study(n=40, n_t=401, duration=4.0, seed=0, amp_scale=1.0, method="lhs", nominal=True, fail=(5,), pending=(9,),
               drift=200.0):
    """Runs: force(t) = A (1 + 0.5 u1) cos(2 pi f t) + drift u2 (t/T)^4; A = 1 kN, f = 2 Hz.
    Factor ``k`` (u1) sets the amplitude, ``c`` (u2) the late drift, ``z`` is inert. Returns
    (ds, amplitude per run, unit design)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n_t)
    u = rng.random((n, 3))
    if nominal:
        u[0] = 0.5
    amp = 1000.0 * amp_scale * (1 + 0.5 * u[:, 0])
    force = amp[:, None] * np.cos(2 * math.pi * 2.0 * t)[None, :] + drift * u[:, 1][:, None] * (t / duration)[None, :] ** 4
    acc = 0.01 * force + 0.3 * u[:, 2][:, None] * 0.0
    status = np.array(["done"] * n, dtype=object)
    for i in fail:
        status[i] = "failed"
        force[i] = np.nan
        acc[i] = np.nan
    for i in pending:
        status[i] = "pending"
        force[i] = np.nan
        acc[i] = np.nan
    sample = np.arange(n) - (1 if nominal else 0)
    ds = xr.Dataset(
        {
            "force": (("run", "time"), force, {"units": "N", "description": "load"}),
            "acc": (("run", "time"), acc, {"units": "m/s^2", "description": "acceleration"}),
            "design": (("run", "factor"), np.c_[1 + 0.5 * u[:, 0], u[:, 1], u[:, 2]]),
            "unit_design": (("run", "factor"), u),
            "status": ("run", status),
            "sample": ("run", sample),
        },
        coords={"run": np.arange(n), "time": t, "factor": ["k", "c", "z"]},
        attrs={"seed": seed, "study_hash": "x", "design_method": method, "design_options": json.dumps({"samples": n}), "n_factors": 3},
    )
    return ds, amp, u


# -- run selection --------------------------------------------------------------------------


def test_valid_runs_excludes_and_reports():
    ds, _, _ = make_study()
    sel = rel.valid_runs(ds, "force")
    assert sel.n_used == 37 and sel.n_excluded == 3
    assert sel.excluded == {"nominal": (0,), "failed": (5,), "pending": (9,)}
    assert "37 runs used, 3 excluded" in sel.summary()
    sel2 = rel.valid_runs(ds, "force", exclude_nominal=False)
    assert sel2.n_used == 38
    # a done run with a NaN value counts as non-finite
    ds["force"][12, 30] = np.nan
    sel3 = rel.valid_runs(ds, "force")
    assert sel3.excluded["non-finite"] == (12,)
    assert 12 not in sel3.used
    with pytest.raises(SpecError, match="channel"):
        rel.valid_runs(ds, "nope")


@pytest.mark.parametrize("metric", rel.METRICS)
def test_run_metric_matches_numpy(metric):
    ds, _, _ = make_study()
    y, sel = rel.run_metric(ds, "force", metric)
    x = ds["force"].sel(run=sel.used).values
    ref = {
        "peak": np.abs(x).max(1), "max": x.max(1), "min": x.min(1), "mean": x.mean(1), "rms": np.sqrt((x**2).mean(1)),
        "std": x.std(1), "range": x.max(1) - x.min(1), "last": x[:, -1],
    }[metric]
    np.testing.assert_allclose(y.values, ref)
    assert y.attrs["units"] == "N"


def test_run_metric_time_window_and_bad_metric():
    ds, _, _ = make_study()
    y, _ = rel.run_metric(ds, "force", "max", time=(0.0, 0.2))
    assert np.all(y.values > 0)
    with pytest.raises(SpecError, match="metric"):
        rel.run_metric(ds, "force", "median")
    with pytest.raises(SpecError, match="window"):
        rel.run_metric(ds, "force", "max", time=(10.0, 11.0))


def test_exceedance_from_study_counts_exclusions():
    ds, amp, u = make_study()
    ex = rel.exceedance_from_study(ds, "force", 1300.0)
    used = np.setdiff1d(np.arange(40), [0, 5, 9])
    assert ex.n == 37 and ex.n_excluded == 3
    # the peak is at t = T, where the cosine is 1 and the drift largest
    assert ex.k == int(np.sum(amp[used] + 200.0 * u[used, 1] > 1300.0))
    assert ex.wilson[0] <= ex.p <= ex.wilson[1]


def test_run_groups_and_nominal():
    ds, _, _ = make_study()
    assert rel.run_groups(ds)[0][0] == "all runs"
    assert rel.nominal_run(ds) == 0
    ds["population"] = ("run", np.array(["original"] * 20 + ["degraded"] * 20, dtype=object))
    groups = rel.run_groups(ds)
    assert [g[0] for g in groups] == ["population = original", "population = degraded"]
    assert groups[1][1].tolist() == list(range(20, 40))


# -- fatigue ---------------------------------------------------------------------------------


def test_fatigue_ensemble_damage_per_run():
    ds, amp, u = make_study()
    sn = fat.SNCurve(m=3.0, C=1e12)
    res = fat.fatigue_ensemble(ds, "force", sn, transfer=2.0, repeating=True)
    assert res.sizes["run"] == 37 and res.attrs["n_excluded"] == 3
    for r in (1, 17, 39):
        x = 2.0 * ds["force"].sel(run=r).values
        c = fat.rainflow_cycles(x, repeating=True)
        assert res["damage"].sel(run=r).item() == pytest.approx(fat.miner_damage(c, sn))
        # the run's duration holds 8 periods of a ~constant amplitude -> 8 cycles
        assert res["n_cycles"].sel(run=r).item() == pytest.approx(8.0, abs=0.51)
        # n_eq = 1 Hz x 4 s; DEL^m n_eq = sum n S^m
        assert res["del"].sel(run=r).item() ** 3 * 4.0 == pytest.approx(float(np.sum(c.count * c.range**3)), rel=1e-9)
    assert res["range_mean"].sum().item() == pytest.approx(float(res["n_cycles"].mean()), rel=1e-9)
    # damage grows with the amplitude factor k (a power-3 law of the range)
    used = res["run"].values
    assert np.corrcoef(np.log(res["damage"].values), np.log(amp[used]))[0, 1] > 0.99


def test_fatigue_ensemble_rejects_bad_input():
    ds, _, _ = make_study()
    with pytest.raises(SpecError, match="transfer"):
        fat.fatigue_ensemble(ds, "force", transfer="abc")
    with pytest.raises(SpecError, match="transfer"):
        fat.fatigue_ensemble(ds, "force", transfer=lambda x: x[:-1])
    with pytest.raises(SpecError, match="finite"):
        fat.rainflow_cycles([1.0, np.nan, 2.0])
    one = ds.isel(time=[0])
    with pytest.raises(SpecError, match="n_eq"):
        fat.fatigue_ensemble(one, "force")


def test_sn_from_config_variants():
    a = fat.SNCurve.from_config({"sf": "900 MPa", "b": -0.1})
    assert a.m == pytest.approx(10.0) and a.C == pytest.approx(2**9 * 900e6**10)
    b = fat.SNCurve.from_config({"detail_category": "71 MPa"})
    assert b.cycles_to_failure(71e6) == pytest.approx(2e6)
    c = fat.SNCurve.from_config({"m": 5, "C": 1e40, "cutoff": "10 MPa"})
    assert c.cycles_to_failure(5e6) == np.inf
    assert fat.SNCurve.from_config(None) is fat.GENERIC_STEEL
    for bad, key in (({"m": 3}, "sn"), ({"sf": 1e9}, "sn"), ({"q": 1}, "sn.q"), ({"m": -1, "C": 1}, "sn.m"),
                     ({"sf": "900 MPa", "b": 0.1}, "sn.b"), ({"detail_category": "71 N"}, "sn.detail_category"),
                     ({"m": 3, "C": 1, "mean_correction": "goodman"}, "sn.ultimate")):
        with pytest.raises(SpecError) as exc:
            fat.SNCurve.from_config(bad)
        assert exc.value.key == key


def test_fatigue_plots(tmp_path):
    ds, _, _ = make_study()
    res = fat.fatigue_ensemble(ds, "force")
    for name, ax in (("h", fat.plot_cycle_histogram(res)), ("m", fat.plot_range_mean(res)),
                     ("d", fat.plot_damage_distribution(res["damage"].values))):
        ax.figure.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 5000


# -- sensitivity -----------------------------------------------------------------------------


def test_correlation_sensitivity_on_study():
    ds, _, _ = make_study(n=120, fail=(5, 50), pending=())
    res = sens.sensitivity_from_study(ds, "force", "peak", n_boot=200)
    assert res.attrs["method"] == "correlation"
    assert res.attrs["n"] == 117 and "117 runs used, 3 excluded" in res.attrs["runs"]
    srrc = res["value"].sel(measure="srrc")
    # peak is driven by the amplitude factor k; z is inert
    assert srrc.sel(factor="k").item() > 0.9
    assert abs(srrc.sel(factor="z").item()) < 0.2
    assert res["low"].sel(measure="srrc", factor="k").item() > 0.8


def test_time_resolved_sensitivity_sees_late_drift(tmp_path):
    ds, _, _ = make_study(n=120, fail=(), pending=(), drift=2000.0)
    tr = sens.time_resolved_sensitivity(ds, "force", n_windows=8, metric="max", index="spearman")
    assert tr.dims == ("factor", "time") and tr.sizes["time"] == 8
    # window max = amplitude + drift 2000 u2 (t/T)^4: k drives it early, c late
    assert tr.sel(factor="k").values[0] > 0.95 and abs(tr.sel(factor="c").values[0]) < 0.3
    assert tr.sel(factor="c").values[-1] > 0.8
    ax = sens.plot_sensitivity_heatmap(tr)
    ax.figure.savefig(tmp_path / "hm.png")
    tr2 = sens.time_resolved_sensitivity(ds, "force", window=1.0, metric="rms")
    assert tr2.sizes["time"] == 4 and tr2.attrs["index"] == "srrc"
    np.testing.assert_allclose(tr2["window_start"].values, [0, 1, 2, 3])


def test_sobol_on_study_with_nominal_row_and_failure():
    from stochveh.uq.salib_designs import saltelli_design

    n, d = 64, 3
    u = saltelli_design(n, d, np.random.default_rng(0), calc_second_order=False)
    u = np.vstack([np.full((1, d), 0.5), u])
    y = 3 * u[:, 0] + u[:, 1] ** 2
    m = u.shape[0]
    ds = xr.Dataset(
        {"y": (("run", "time"), y[:, None], {"units": "1"}), "design": (("run", "factor"), u), "unit_design": (("run", "factor"), u),
         "status": ("run", np.array(["done"] * m, dtype=object)), "sample": ("run", np.arange(m) - 1)},
        coords={"run": np.arange(m), "time": [0.0], "factor": ["a", "b", "c"]},
        attrs={"design_method": "saltelli", "design_options": json.dumps({"samples": n, "calc_second_order": False})},
    )
    res = sens.sensitivity_from_study(ds, "y", "last", n_boot=50)
    assert res.attrs["method"] == "sobol"
    # analytic: V(3a) = 9/12, V(b^2) = 4/45; no interaction
    v1, v2 = 9 / 12, 4 / 45
    np.testing.assert_allclose(res["S1"].values, [v1 / (v1 + v2), v2 / (v1 + v2), 0.0], atol=0.05)
    ds["status"][10] = "failed"
    with pytest.raises(SpecError, match="complete Saltelli design"):
        sens.sensitivity_from_study(ds, "y", "last")


def test_sensitivity_plots(tmp_path):
    ds, _, _ = make_study(n=60)
    res = sens.sensitivity_from_study(ds, "force", n_boot=50)
    sens.plot_tornado(res, "srrc").figure.savefig(tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 3000


# -- comparisons -----------------------------------------------------------------------------


def test_compare_scaled_study_damage_ratio_and_tests(tmp_path):
    a, _, _ = make_study(seed=1, drift=0.0)
    b, _, _ = make_study(seed=1, amp_scale=1.3, drift=0.0)
    res = cmp.compare_studies(a, b, ["force"], metric="peak", sn=fat.SNCurve(m=4.0, C=1e20))
    # B's force is 1.3 x A's run by run: damage ratio 1.3^m, peaks +30 %
    assert res["damage_ratio"].sel(channel="force").item() == pytest.approx(1.3**4, rel=1e-9)
    assert res["del_ratio"].sel(channel="force").item() == pytest.approx(1.3, rel=1e-9)
    assert res["rel_change_mean"].sel(channel="force").item() == pytest.approx(0.3, rel=1e-9)
    assert res["ks_p"].sel(channel="force").item() < 0.01
    assert res["n_a"].item() == 37 and res["excluded_b"].item() == 3
    same = cmp.compare_studies(a, a, ["acc"], fatigue=False)
    assert same["ks_p"].item() == pytest.approx(1.0) and same["mw_p"].item() == pytest.approx(1.0, abs=1e-6)
    assert np.isnan(same["damage_ratio"].item())
    cmp.plot_overlaid_envelopes(a, b, "force", ("orig", "scaled")).figure.savefig(tmp_path / "e.png")
    ya, _ = rel.run_metric(a, "force")
    yb, _ = rel.run_metric(b, "force")
    cmp.plot_metric_distributions(ya.values, yb.values).figure.savefig(tmp_path / "c.png")
    with pytest.raises(SpecError, match="both studies"):
        cmp.compare_studies(a, b, ["nope"])


def test_two_sample_tests_constant_samples():
    out = cmp.two_sample_tests(np.ones(5), np.ones(7))
    assert out["ks_p"] == 1.0 and out["mw_p"] == 1.0


def test_report_sections_analyse_each_group(tmp_path):
    from stochveh.analysis.sections import report_sections

    a, _, _ = make_study(n=30, seed=2, fail=(), pending=())
    b, _, _ = make_study(n=30, seed=2, amp_scale=2.0, fail=(), pending=())
    b = b.assign_coords(run=b["run"].values + 30)
    ds = xr.concat([a, b], dim="run")
    ds["population"] = ("run", np.array(["original"] * 30 + ["heavy"] * 30, dtype=object))
    secs = {s["title"]: s["html"] for s in report_sections(ds, tmp_path / "figures", {"channels": ["force"]})}
    assert "2 groups of runs" in secs["Sensitivity"] and "SRRC by group" in secs["Sensitivity"]
    assert "force (population = heavy)" in secs["Fatigue"]
    # both populations are judged against the original vehicle's limit: 1.2 x the original nominal
    # peak (amplitude 1 kN x 1.25 plus the drift 200 N x 0.5 = 1350 N), not the heavy one's 3120 N
    assert secs["Reliability"].count("1620 (1.2 × nominal of original)") == 2 and "3120" not in secs["Reliability"]
    assert (tmp_path / "figures" / "sensitivity_tornado_force.png").is_file()


def test_time_resolved_sobol_follows_the_closed_form():
    """Histories y(t) = a (1 - t/T) + b t/T on a Saltelli design of a, b, c ~ U(0, 1): the mean
    of window w is a (1 - s_w) + b s_w (s_w the window's mean t/T), so S1_a = (1 - s)^2 /
    ((1 - s)^2 + s^2) and c has no effect; the window outputs come from one pass over the
    histories (or the runs' digests in a report)."""
    from stochveh.uq.salib_designs import saltelli_design

    n, d = 512, 3
    u = saltelli_design(n, d, np.random.default_rng(1), calc_second_order=False)
    t = np.linspace(0.0, 4.0, 401)
    s = t / t[-1]
    y = u[:, :1] * (1 - s) + u[:, 1:2] * s
    m = u.shape[0]
    ds = xr.Dataset(
        {"y": (("run", "time"), y, {"units": "1"}), "design": (("run", "factor"), u), "unit_design": (("run", "factor"), u),
         "status": ("run", np.array(["done"] * m, dtype=object)), "sample": ("run", np.arange(m))},
        coords={"run": np.arange(m), "time": t, "factor": ["a", "b", "c"]},
        attrs={"design_method": "saltelli", "design_options": json.dumps({"samples": n, "calc_second_order": False})},
    )
    tr = sens.time_resolved_sensitivity(ds, "y", n_windows=4, metric="mean", method="sobol", index="S1")
    sw = np.array([s[(t >= lo) & ((t < hi) if k < 3 else (t <= hi))].mean()
                   for k, (lo, hi) in enumerate(zip(tr["window_start"].values, tr["window_end"].values))])
    np.testing.assert_allclose(tr.sel(factor="a").values, (1 - sw) ** 2 / ((1 - sw) ** 2 + sw**2), atol=0.06)
    np.testing.assert_allclose(tr.sel(factor="b").values, sw**2 / ((1 - sw) ** 2 + sw**2), atol=0.06)
    assert np.all(np.abs(tr.sel(factor="c").values) < 0.05)
