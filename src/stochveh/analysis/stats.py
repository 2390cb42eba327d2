"""Ensemble statistics over time and per-run scalars (thesis Figs 7.4-7.11).

Only runs whose status is ``done`` and whose channel is finite enter the statistics; the
number left out is reported in the result's attributes (``n_excluded``), never imputed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr

from .reliability import memoised, finite_rows, reduce_all


def valid_runs(ds: xr.Dataset, channel: str | None = None) -> np.ndarray:
    """Indices of runs with status 'done' (and, if a channel is given, finite values of it)."""
    ok = np.asarray(ds["status"].values == "done") if "status" in ds else np.ones(ds.sizes["run"], bool)
    if channel is not None:
        ok &= finite_rows(ds, channel)
    return np.flatnonzero(ok)


def ensemble_stats(ds: xr.Dataset, channel: str, percentiles: Sequence[float] = (5.0, 95.0),
                   runs: np.ndarray | None = None) -> xr.Dataset:
    """min, max, mean, std (ddof = 1) and percentiles over runs, per time sample.

    Returns a Dataset over ``time`` with variables ``min``, ``max``, ``mean``, ``std`` and
    ``p<q>`` for each percentile; attrs ``n_runs`` (used) and ``n_excluded``.
    """
    idx = valid_runs(ds, channel) if runs is None else np.asarray(runs)
    n_total = int(ds.sizes["run"])
    x = np.asarray(ds[channel].values)[idx]
    cols: dict[str, tuple] = {}  # one Dataset built at the end (adding variables one by one costs more than the statistics)
    if x.shape[0] == 0:
        nan = np.full(ds.sizes["time"], np.nan)
        for k in ("min", "max", "mean", "std"):
            cols[k] = ("time", nan)
        for q in percentiles:
            cols[_pname(q)] = ("time", nan)
    else:
        cols["min"] = ("time", x.min(axis=0))
        cols["max"] = ("time", x.max(axis=0))
        cols["mean"] = ("time", x.mean(axis=0))
        cols["std"] = ("time", x.std(axis=0, ddof=1) if x.shape[0] > 1 else np.zeros(x.shape[1]))
        if len(percentiles):  # the runs sorted once per time sample, then every percentile (the same values,
            # 1.4-20 x faster than partitioning the unsorted runs: a percentile only reads order statistics)
            qs = percentiles_of_sorted(np.sort(x, axis=0), [float(q) for q in percentiles])
            for q, v in zip(percentiles, qs):
                cols[_pname(q)] = ("time", v)
    out = xr.Dataset(cols, coords={"time": ds["time"].values})
    out.attrs.update({"channel": channel, "units": ds[channel].attrs.get("units", ""),
                      "n_runs": int(idx.size), "n_excluded": n_total - int(idx.size)})
    return out


def percentiles_of_sorted(xs: np.ndarray, percentiles) -> np.ndarray:
    """``np.percentile(xs, percentiles, axis=0)`` (the default linear method) of ``xs`` already
    sorted along axis 0, read from its order statistics: with ``h = (n - 1) q / 100``, the rows
    ``floor(h)`` and ``floor(h) + 1`` interpolated by numpy's own formula (``a + (b - a) g``, or
    ``b - (b - a)(1 - g)`` for ``g >= 1/2``), NaN where a column holds a NaN. numpy partitions the
    whole array again for this (20x the time on 64 runs); the first columns are checked against
    np.percentile itself, and np.percentile computes everything if they differ."""
    xs = np.asarray(xs, dtype=float)
    n = xs.shape[0]
    q = np.true_divide(np.asarray(percentiles, dtype=float), 100)
    if n == 0 or q.size == 0 or np.any((q < 0) | (q > 1)):
        return np.percentile(xs, percentiles, axis=0)
    virtual = (n - 1) * q
    prev = np.floor(virtual)
    nxt = prev + 1
    top = virtual >= n - 1
    prev[top], nxt[top] = -1, -1
    prev, nxt = prev.astype(np.intp), nxt.astype(np.intp)
    gamma = np.asarray(virtual - prev, dtype=virtual.dtype).reshape(q.shape + (1,) * (xs.ndim - 1))
    a, b = xs[prev], xs[nxt]
    diff = b - a
    out = np.add(a, diff * gamma)
    np.subtract(b, diff * (1 - gamma), out=out, where=gamma >= 0.5, casting="unsafe")
    nan = np.isnan(xs[-1])
    if nan.any():
        out[..., nan] = np.nan
    check = (slice(None),) + (slice(0, 3),) * (xs.ndim - 1)
    if not np.array_equal(out[(slice(None),) + check[1:]], np.percentile(xs[check], percentiles, axis=0), equal_nan=True):
        return np.percentile(xs, percentiles, axis=0)  # another numpy's formula: numpy decides
    return out


def _pname(q: float) -> str:
    return f"p{q:g}".replace(".", "_")


SCALARS = ("peak", "max", "min", "mean", "rms", "std")


def run_scalars(ds: xr.Dataset, channel: str, t_min: float | None = None, t_max: float | None = None,
                keys=SCALARS) -> xr.Dataset:
    """Per-run peak (max |x|), max, min, mean, rms and std of ``channel`` over [t_min, t_max]
    (``keys``: only those of them; each is a pass over the whole channel).

    Runs that are not done, or have non-finite values in the window, get NaN.
    """
    t = ds["time"].values
    sel = np.ones(t.size, bool)
    if t_min is not None:
        sel &= t >= t_min
    if t_max is not None:
        sel &= t <= t_max
    unknown = [k for k in keys if k not in SCALARS]
    if unknown:
        from ..errors import SpecError

        raise SpecError("<analysis>", "keys", f"per-run scalars among {', '.join(SCALARS)}", unknown)
    keys = tuple(k for k in SCALARS if k in keys)
    whole = t_min is None and t_max is None
    n_runs = int(ds.sizes["run"])
    x = None if whole else np.asarray(ds[channel].values)[:, sel]  # whole: read only when not memoised
    ok = np.zeros(n_runs, bool)
    ok[valid_runs(ds)] = True
    ok &= (finite_rows(ds, channel) if whole else np.isfinite(x).all(axis=1)) & (int(sel.sum()) > 0)
    res = {k: np.full(n_runs, np.nan) for k in keys}
    if ok.any() and whole:  # every run's scalars once per Dataset (shared with run_metric; same formulas)
        for k in keys:
            res[k][ok] = memoised(ds, ("metric", channel, k), channel,
                                 lambda k=k: reduce_all(np.asarray(ds[channel].values, dtype=float), k))[ok]
    elif ok.any():
        xo = x[ok]
        formulas = {"peak": lambda: np.abs(xo).max(axis=1), "max": lambda: xo.max(axis=1), "min": lambda: xo.min(axis=1),
                    "mean": lambda: xo.mean(axis=1), "rms": lambda: np.sqrt((xo**2).mean(axis=1)), "std": lambda: xo.std(axis=1)}
        for k in keys:
            res[k][ok] = formulas[k]()
    out = xr.Dataset({k: ("run", v) for k, v in res.items()}, coords={"run": ds["run"].values})
    out.attrs.update({"channel": channel, "units": ds[channel].attrs.get("units", ""),
                      "n_excluded": int((~ok).sum())})
    return out
