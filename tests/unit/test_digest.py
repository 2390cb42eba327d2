"""Per-run digests (issue 16: the report reads what the run workers computed, not the histories).

The references are the analysis's own computations on the histories (``reduce_time``, the
rainflow counter, ``minmax_decimate``, the window outputs) and plain numpy statistics over the
runs: a digest must hold exactly those values, the report made from digests must be the report
made from the store, and a digest that does not belong to the chunk on disk is never used."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from report_helpers import run_small, small_qc

# 8 s at 100 Hz: longer than 2 x 250 screen buckets; a negative load-to-stress factor
STUDY = small_qc("qc-digest", 5, "8 s", 5, grid=False, jobs=2, damper_transfer="-2.0e3", n_boot=20, n_boot_rel=20)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return run_small(tmp_path_factory, "dig", STUDY, 12)[1]


def _spec(out, ds):
    from stochveh.analysis.digest import digest_spec
    from stochveh.folder import read_manifest

    m = read_manifest(out)
    return digest_spec(m, [c["name"] for c in m["channels"]], ds["time"].values, m["template_hooks"]["analysis_channels"])


def test_worker_digests_hold_the_analysis_values_of_each_history(study):
    from stochveh import open_study
    from stochveh.analysis.digest import METRICS, read_digest, spec_hash, window_samples
    from stochveh.analysis.fatigue import rainflow_cycles
    from stochveh.analysis.reliability import reduce_time
    from stochveh.figspec import minmax_decimate
    from stochveh.results.store import run_checksums

    ds = open_study(study)
    spec = _spec(study, ds)
    assert sorted(spec["fatigue"]["channels"]) == ["damper_force", "spring_force", "sprung_accel"]
    assert len(spec["windows"]) == 5 and ds.sizes["time"] == 801  # 8 s at 100 Hz: longer than 2 x 250 buckets
    sums = run_checksums(study)
    t = ds["time"].values
    wins = window_samples(t, np.asarray(spec["windows"]))
    for i in range(ds.sizes["run"]):
        d = read_digest(study, i, sums[i], spec_hash(spec))
        assert d is not None, i  # every run's worker wrote its digest
        for k, ch in enumerate(spec["channels"]):
            x = ds[ch].values[i]
            ref = np.asarray([reduce_time(x, m) for m in METRICS])
            exact = [METRICS.index(m) for m in ("peak", "max", "min", "range", "last")]  # sums agree to rounding
            assert np.array_equal(d["scalars"][k][exact], ref[exact])
            np.testing.assert_allclose(d["scalars"][k], ref, rtol=1e-12, atol=1e-12 * np.abs(x).max())
            np.testing.assert_allclose(d["windows"][k], [[reduce_time(x[w], m) for m in METRICS] for w in wins],
                                       rtol=1e-12, atol=1e-12 * np.abs(x).max())
            _, dec = minmax_decimate(t, x, 250)
            assert np.array_equal(np.stack([d["bmin"][k], d["bmax"][k]], -1).ravel(), dec)
            cyc = rainflow_cycles(x)
            assert np.array_equal(d[f"cycles/{ch}"], np.stack([cyc.range, cyc.mean, cyc.count]))


def test_screen_view_is_the_ensemble_of_the_histories(study):
    from stochveh import open_study
    from stochveh.analysis.digest import load_digests, sample_index, screen_view

    ds = open_study(study)
    dg = load_digests(study, ds, ["spring_force", "damper_force", "sprung_accel"], write_missing=False)
    rows = np.arange(1, ds.sizes["run"], 2)
    x = ds["damper_force"].values[rows]
    a = screen_view(ds, "damper_force", rows, (5.0, 95.0), digests=dg)
    b = screen_view(ds, "damper_force", rows, (5.0, 95.0))  # from the histories
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    si = sample_index(x.shape[1])
    assert si[0] == 0 and si[-1] == x.shape[1] - 1 and si.size == 500
    np.testing.assert_array_equal(a["mean"], x[:, si].mean(axis=0))
    np.testing.assert_array_equal(a["std"], x[:, si].std(axis=0, ddof=1))
    np.testing.assert_array_equal(a["p95"], np.percentile(x[:, si], 95, axis=0))
    edges = np.linspace(0, x.shape[1], 251).astype(int)
    for j in range(250):  # the band holds every sample of every run, and touches the extremes
        seg = x[:, edges[j]:edges[j + 1]]
        assert a["lo"][j] == seg.min() and a["hi"][j] == seg.max()


def _snapshot(out):
    from report_helpers import snapshot

    return snapshot(out)


def test_report_from_digests_reads_no_history_and_equals_the_report_from_the_store(study, tmp_path, monkeypatch):
    from stochveh.analysis.digest import DIGEST_FILE
    from stochveh.results import store

    out = tmp_path / "copy"
    shutil.copytree(study, out)
    loads = []
    real = store._LazyBulk.get
    monkeypatch.setattr(store._LazyBulk, "get", lambda self: loads.append(1) or real(self))
    ref = _snapshot(out)
    assert not loads  # the histories were not read: every number came from the digests
    assert "Fatigue" in ref[0] and "Sensitivity" in ref[0] and len(ref[1]) >= 8
    files = sorted(out.glob(f"runs/r*/{DIGEST_FILE}"))
    assert len(files) == 12
    for p in files:
        p.unlink()
    again = _snapshot(out)  # digests computed from the verified chunks, and written back
    assert again == ref and len(sorted(out.glob(f"runs/r*/{DIGEST_FILE}"))) == 12
    # a digest that belongs to another chunk (copied from run 1) and a damaged one are not used
    shutil.copy(out / "runs" / "r000001" / DIGEST_FILE, out / "runs" / "r000002" / DIGEST_FILE)
    (out / "runs" / "r000003" / DIGEST_FILE).write_bytes(b"SVDIGEST\x00garbage")
    # a digest whose header is right but whose arrays are not what the spec prescribes
    from stochveh.analysis.digest import decode, encode

    head, arrays = decode((out / "runs" / "r000004" / DIGEST_FILE).read_bytes())
    arrays = dict(arrays, scalars=arrays["scalars"][:1])
    (out / "runs" / "r000004" / DIGEST_FILE).write_bytes(encode(arrays, head["checksum"], head["spec"]))
    assert _snapshot(out) == ref


def test_digests_follow_the_analysis_settings(study, tmp_path):
    """A digest records the settings it was computed with: other windows or fatigue channels
    make the report compute it again (and the report shows the new settings)."""
    import json

    from stochveh.analysis.digest import digest_spec, read_digest, spec_hash
    from stochveh.results.store import open_study, run_checksums

    out = tmp_path / "copy"
    shutil.copytree(study, out)
    man = json.loads((out / "study.json").read_text())
    man["analysis"]["sensitivity"]["n_windows"] = 5
    (out / "study.json").write_text(json.dumps(man))
    page = _snapshot(out)[0]
    ds = open_study(out)
    spec = digest_spec(man, [c["name"] for c in man["channels"]], ds["time"].values, man["template_hooks"]["analysis_channels"])
    assert len(spec["windows"]) == 6
    sums = run_checksums(out)
    assert all(read_digest(out, i, sums[i], spec_hash(spec)) is not None for i in range(12))
    assert "time-resolved" in page


def test_lazy_open_verifies_a_chunk_changed_since_it_was_verified(study, tmp_path):
    from stochveh.results.chunks import chunk_path
    from stochveh.results.store import open_study

    out = tmp_path / "copy"
    shutil.copytree(study, out)
    p = chunk_path(out / "results.zarr", 4)
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x01
    p.write_bytes(bytes(b))  # a new mtime: the stamp no longer matches
    ds = open_study(out, lazy=True)
    assert ds["status"].values[4] == "damaged" and "checksum" in ds["error"].values[4]
    assert np.isnan(ds["spring_force"].values[4]).all() and np.isfinite(ds["spring_force"].values[5]).all()
