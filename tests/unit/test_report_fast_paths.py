"""The report's fast paths give the numbers of the library routines they replace.

Each replacement is checked against its reference on many random cases: the store read without
zarr against zarr-python (and a torn Blosc chunk refused, not decoded), the scipy.stats-free
statistics (ranks, Gumbel, two-sample KS and Mann-Whitney) against scipy.stats, the batched
sensitivity measures against one computation per design, and the remembered unit conversions
against pint.
"""

from __future__ import annotations

import numpy as np
import pytest

from stochveh.analysis.compare import ks_two_sample, mann_whitney
from stochveh.analysis.reliability import Gumbel
from stochveh.analysis.sensitivity import _correlation_batch, average_ranks, correlation_indices
from stochveh.results import chunkio

stats = pytest.importorskip("scipy.stats")
zarr = pytest.importorskip("zarr")


def _store(path, codec, block):
    from stochveh.results.store import data_compressors

    arr = zarr.create_array(str(path / "data"), shape=block.shape, chunks=(1, *block.shape[1:]), dtype="float64",
                            fill_value=np.nan, compressors=data_compressors(codec))
    for i in range(block.shape[0] - 1):  # the last run is never written: a missing chunk
        arr[i] = block[i]
    return arr


@pytest.mark.parametrize("codec", ["blosc-lz4", "zstd"])
def test_direct_read_equals_zarr_and_refuses_a_torn_chunk(tmp_path, codec):
    import zlib

    rng = np.random.default_rng(1)
    block = np.cumsum(rng.normal(size=(12, 3, 801)), axis=2)
    arr = _store(tmp_path, codec, block)
    meta = chunkio.read_meta(tmp_path / "data")
    assert meta is not None and meta.codec == ("blosc" if codec == "blosc-lz4" else "zstd")
    out = np.empty(block.shape)
    jobs = [(i, f"{zlib.crc32(np.ascontiguousarray(block[i])):08x}") for i in range(12)]
    bad = chunkio.read_runs(meta, out, jobs, threads=2)
    assert list(bad) == [11] and "fails its checksum" in bad[11]  # never written
    np.testing.assert_array_equal(out[:11], np.asarray(arr[:11]))  # bit for bit what zarr decodes
    assert np.isnan(out[11]).all()
    chunk = tmp_path / "data" / "c" / "3" / "0" / "0"
    chunk.write_bytes(chunk.read_bytes()[:100])  # torn
    bad = chunkio.read_runs(meta, out, jobs, threads=1)
    assert sorted(bad) == [3, 11] and "cannot be read" in bad[3] and np.isnan(out[3]).all()
    if codec == "blosc-lz4":
        assert "torn or truncated" in bad[3]  # refused from its header: c-blosc is never handed it
    from stochveh.results.store import chunk_codec

    assert chunk_codec(tmp_path) == codec


def test_average_ranks_are_scipy_rankdata():
    rng = np.random.default_rng(0)
    for t in range(60):
        z = rng.normal(size=(3, int(rng.integers(1, 30)), 4))
        if t % 2:
            z = np.round(z, 1)  # ties
        if t % 5 == 0:
            z[1, 0, 2] = np.nan
        for axis in (-2, -1):
            np.testing.assert_array_equal(average_ranks(z, axis=axis), stats.rankdata(z, axis=axis))


def test_gumbel_is_scipy_gumbel_r():
    rng = np.random.default_rng(2)
    for _ in range(30):
        loc, scale = rng.normal(5, 2), rng.uniform(0.2, 4)
        g, s = Gumbel(loc, scale), stats.gumbel_r(loc=loc, scale=scale)
        y, p = rng.normal(loc, 3 * scale, 40), rng.uniform(1e-9, 1, 20)
        for name, arg in (("cdf", y), ("sf", y), ("logpdf", y), ("ppf", p), ("isf", p)):
            np.testing.assert_array_equal(getattr(g, name)(arg), getattr(s, name)(arg))
        np.testing.assert_array_equal(g.rvs((6, 5), np.random.default_rng(4)), s.rvs(size=(6, 5), random_state=np.random.default_rng(4)))


def test_two_sample_tests_are_scipys():
    rng = np.random.default_rng(5)
    for t in range(400):
        n1, n2 = (int(v) for v in rng.integers(2, 60, size=2))
        if t % 3 == 0:
            n2 = n1
        a, b = rng.normal(size=n1), rng.normal(rng.uniform(0, 1.5), 1.0, size=n2)
        if t % 4 == 1:
            a, b = np.round(a, 1), np.round(b, 1)
        ks, mw = stats.ks_2samp(a, b), stats.mannwhitneyu(a, b, alternative="two-sided")
        d, p = ks_two_sample(a, b)
        assert d == ks.statistic
        assert p == pytest.approx(ks.pvalue, rel=1e-12, abs=1e-300)  # exact integers here, scipy's floats there
        assert mann_whitney(a, b) == (mw.statistic, mw.pvalue)


def test_batched_correlation_is_one_call_per_design():
    rng = np.random.default_rng(7)
    items = []
    for k in range(5):
        n = 15 if k < 4 else 21
        X = rng.normal(size=(n, 3))
        y = X @ np.array([1.0, -0.5, 0.1]) + rng.normal(scale=0.3, size=n)
        items.append((X, y, 0))
    measures = ("pearson", "prcc", "srrc")
    batch = _correlation_batch(items, measures, 100, 0.9, 0)
    for (X, y, _), res in zip(items, batch):
        one = correlation_indices(X, y, measures=measures, n_boot=100, conf=0.9, seed=0)
        for key in ("value", "low", "high", "r2"):
            np.testing.assert_array_equal(res[key], one[key].values)


def test_remembered_units_are_pints(tmp_path, monkeypatch):
    from stochveh import units

    monkeypatch.setattr("platformdirs.user_cache_path", lambda *a, **k: tmp_path)
    units._remembered.cache_clear()
    units._parse.cache_clear()
    try:
        first = units._parse("17 mph")
        units._remembered().save()
        units._remembered.cache_clear()
        units._parse.cache_clear()
        remembered = units._remembered()
        assert "q:17 mph" in remembered.known  # read back from the file
        assert units._parse("17 mph") == first == (7.59968, "[length] / [time]")
    finally:
        units._remembered.cache_clear()
        units._parse.cache_clear()


def test_percentiles_of_sorted_are_numpys():
    from stochveh.analysis.stats import percentiles_of_sorted

    rng = np.random.default_rng(9)
    for t in range(300):
        n = int(rng.integers(1, 70))
        x = rng.normal(size=(n, int(rng.integers(1, 30))))
        if t % 3 == 0:
            x = np.round(x, 1)  # ties
        if t % 5 == 0:
            x[int(rng.integers(0, n)), 0] = np.nan  # numpy: that column's percentiles are NaN
        qs = [float(v) for v in rng.uniform(0, 100, size=3)] + [0.0, 50.0, 100.0]
        np.testing.assert_array_equal(percentiles_of_sorted(np.sort(x, axis=0), qs), np.percentile(x, qs, axis=0))


def test_resampled_ranks_are_rankdata_of_each_resample():
    """The bootstrap's ranks by counting tie classes equal scipy's average ranks of every
    resample, ties in the data and repeated draws included."""
    from scipy.stats import rankdata

    from stochveh.analysis.sensitivity import resampled_ranks

    rng = np.random.default_rng(3)
    z = rng.normal(size=(3, 17, 4))
    z[:, :5, 1] = 0.25  # a tie block
    z[2, :, 3] = np.round(z[2, :, 3])  # many ties
    idx = rng.integers(0, 17, size=(40, 17))
    got = resampled_ranks(z, idx).reshape(3, 40, 17, 4)
    for g in range(3):
        for b in range(40):
            np.testing.assert_array_equal(got[g, b], rankdata(z[g, idx[b]], axis=0))
