"""Reliability estimates from a study's ensemble: exceedance probabilities and extreme values.

Everything here works on the store alone (an ``xarray.Dataset`` with dims ``run`` and ``time``,
a ``status`` variable over ``run``; see ``docs/analysis.md``) or on plain arrays of one scalar
per run (a peak, an rms, a fatigue damage).

Run selection
    Only runs whose ``status`` is ``"done"`` and whose values are all finite are used. Others
    are *excluded and reported* (:class:`RunSelection`), never imputed: a failed run is a
    fact about the model (it may well be the most extreme one), so the number excluded is
    printed beside every estimate.

Exceedance probability
    ``p = P(Y > u)`` is estimated by the fraction ``k / n`` of valid runs whose scalar exceeds the
    threshold ``u``. Runs are independent draws of the design only for random designs (Monte
    Carlo, Latin hypercube: LHS makes ``k/n`` unbiased with variance no larger than MC's, so the
    binomial intervals below are conservative); for structured designs (Saltelli, Morris) the
    runs are not draws from the input distribution and the estimate means nothing.

    Intervals for a binomial proportion at confidence ``1 - alpha``:

    * Wilson score (Wilson 1927): with ``z = Phi^-1(1 - alpha/2)``, ``p^ = k/n``::

          centre = (p^ + z^2/(2n)) / (1 + z^2/n)
          half   = z / (1 + z^2/n) * sqrt(p^(1 - p^)/n + z^2/(4 n^2))

      its coverage is close to nominal on average, and it never leaves [0, 1].
    * Clopper-Pearson "exact" (Clopper & Pearson 1934)::

          lower = B^-1(alpha/2; k, n - k + 1)      (0 when k = 0)
          upper = B^-1(1 - alpha/2; k + 1, n - k)  (1 when k = n)

      with ``B^-1`` the beta quantile; its coverage is >= 1 - alpha for every p (conservative).

Extreme values (small probabilities)
    When few or no runs exceed ``u`` the binomial estimate is 0 with a wide interval. A
    generalised extreme-value model fitted to the per-run maxima extrapolates into the tail:
    GEV ``F(y) = exp(-(1 + xi (y - mu)/sigma)^(-1/xi))`` (Gumbel is the limit ``xi -> 0``:
    ``F(y) = exp(-exp(-(y - mu)/sigma))``), fitted by maximum likelihood (:func:`gumbel_mle`;
    the GEV with ``scipy.stats``, whose ``genextreme`` shape is ``c = -xi``). Its uncertainty comes from a parametric
    bootstrap: ``B`` samples of size ``n`` drawn from the fitted model are refitted, and the
    percentile interval of the bootstrap estimates of ``P(Y > u)`` (or the return level) is
    reported. Per-run maxima are maxima over a run's duration, so the fitted ``F`` is the
    distribution of the maximum *over one run of that duration*.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
import xarray as xr

from ..errors import SpecError

#: per-run scalar metrics of a channel's time history (reduction over ``time``)
METRICS = ("peak", "max", "min", "mean", "rms", "std", "range", "last")


# ---------------------------------------------------------------------------------------------
# run selection and per-run scalars (shared by fatigue, sensitivity and comparisons)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSelection:
    """Which runs of a study an analysis used, and which it left out and why.

    ``used`` holds the ``run`` coordinate values kept; ``excluded`` maps a reason
    (``"failed"``, ``"pending"``, ``"non-finite"``, ...) to the run values left out for it.
    """

    used: np.ndarray
    excluded: dict[str, tuple[int, ...]] = field(default_factory=dict)

    @property
    def n_used(self) -> int:
        return int(self.used.size)

    @property
    def n_excluded(self) -> int:
        return sum(len(v) for v in self.excluded.values())

    @property
    def excluded_runs(self) -> np.ndarray:
        allx = [r for v in self.excluded.values() for r in v]
        return np.array(sorted(allx), dtype=int)

    def summary(self) -> str:
        """One line, e.g. ``"48 runs used, 2 excluded (failed: 1, non-finite: 1)"``."""
        text = f"{self.n_used} runs used, {self.n_excluded} excluded"
        if self.n_excluded:
            text += " (" + ", ".join(f"{k}: {len(v)}" for k, v in self.excluded.items() if v) + ")"
        return text


def text_array(values) -> np.ndarray:
    """Values as an array of Python ``str`` (works for object, ``<U`` and numpy ``StringDType``
    arrays, as zarr 3 returns text)."""
    return np.asarray(np.asarray(values, dtype=object).astype(str), dtype=str)


def nominal_mask(ds: xr.Dataset) -> np.ndarray:
    """True for nominal runs (design.csv ``sample == -1``, written when ``include_nominal``)."""
    def compute():
        var = ds.variables.get("sample")
        if var is not None and var.dims == ("run",):
            try:
                return np.asarray(var.values).astype(float) < 0
            except (TypeError, ValueError):
                pass
        return np.zeros(ds.sizes["run"], dtype=bool)

    return memoised(ds, ("nominal",), "sample" if "sample" in ds.variables else None, compute).copy()


def status_text(ds: xr.Dataset) -> np.ndarray:
    """The runs' ``status`` as ``str`` (:func:`text_array`), computed once per Dataset inside
    :func:`cached_analysis`; callers get their own copy."""
    return memoised(ds, ("status",), "status", lambda: text_array(ds.variables["status"].values)).copy()


_MEMO: dict[int, tuple] = {}


@contextmanager
def cached_analysis(ds: xr.Dataset):
    """Within the block, derived arrays of ``ds`` (finite masks, per-run metrics, groups) are
    computed once and reused: a report asks for them hundreds of times. The caller promises not
    to change ``ds``'s values in place meanwhile (replacing a variable is noticed); outside such a
    block nothing is cached."""
    import weakref

    _MEMO[id(ds)] = (weakref.ref(ds), {})
    try:
        yield ds
    finally:
        _MEMO.pop(id(ds), None)


def memoised(ds: xr.Dataset, key: tuple, name: str | None, compute):
    """``compute()`` once per key while ``ds`` is inside :func:`cached_analysis`; with ``name``,
    recomputed when that variable's data array is replaced."""
    ent = _MEMO.get(id(ds))
    if ent is None or ent[0]() is not ds:
        return compute()
    memo = ent[1]
    var = ds.variables[name] if name is not None else None  # the Variable (its .data would read a lazy one)
    hit = memo.get(key)
    if hit is not None and hit[0] is var:
        return hit[1]
    value = compute()
    memo[key] = (var, value)
    return value


def memo_put(ds: xr.Dataset, key: tuple, name: str | None, value) -> bool:
    """Give :func:`memoised` the value of ``key`` (computed elsewhere, e.g. from the runs'
    digests) while ``ds`` is inside :func:`cached_analysis`; False outside such a block."""
    ent = _MEMO.get(id(ds))
    if ent is None or ent[0]() is not ds:
        return False
    ent[1][key] = (ds.variables[name] if name is not None else None, value)
    return True


def memo_get(ds: xr.Dataset, key: tuple, name: str | None = None):
    """The value :func:`memo_put` (or a computation) left for ``key``, or None."""
    ent = _MEMO.get(id(ds))
    if ent is None or ent[0]() is not ds:
        return None
    hit = ent[1].get(key)
    if hit is None or (name is not None and hit[0] is not ds.variables[name]):
        return None
    return hit[1]


#: rows per block of :func:`reduce_all` (about 8 MB of float64 at once: temporaries stay in cache)
REDUCE_BLOCK_BYTES = 8 << 20


def reduce_all(arr: np.ndarray, metric: str) -> np.ndarray:
    """:func:`reduce_time` of every row of ``arr`` (run, time), a block of rows at a time (each row
    is reduced on its own, so the values are those of one call on the whole array)."""
    if not arr.size:
        return np.zeros(arr.shape[0])
    rows = max(1, REDUCE_BLOCK_BYTES // max(1, arr[0].nbytes))
    with np.errstate(all="ignore"):  # rows of failed runs are NaN and never used
        if rows >= arr.shape[0]:
            return reduce_time(arr, metric, axis=1)
        return np.concatenate([reduce_time(arr[i:i + rows], metric, axis=1) for i in range(0, arr.shape[0], rows)])


def finite_rows(ds: xr.Dataset, name: str) -> np.ndarray:
    """True for the runs whose ``name`` values are all finite (cached per Dataset)."""
    def compute():
        vals = np.asarray(ds[name].transpose("run", ...).values)
        n = ds.sizes["run"]
        return np.isfinite(vals).reshape(n, -1).all(axis=1) if vals.ndim > 1 else np.isfinite(vals)

    return memoised(ds, ("finite", name), name, compute)


def valid_runs(
    ds: xr.Dataset,
    variables: str | list[str] | tuple[str, ...] | None = None,
    *,
    exclude_nominal: bool = True,
    runs_subset=None,
) -> RunSelection:
    """Select the runs with ``status == "done"`` whose ``variables`` are finite everywhere.

    ``variables`` defaults to every data variable with a ``time`` dimension (the channels).
    A dataset without ``status`` is taken as all done. The nominal run(s) (``sample == -1``)
    are not draws of the design, so statistical estimates leave them out (reason
    ``"nominal"``) unless ``exclude_nominal=False``. ``runs_subset`` (run values) restricts
    the selection to one group of runs first. Raises :class:`SpecError` for an unknown
    variable name.
    """
    if "run" not in ds.dims:
        raise SpecError("<dataset>", "run", "a dataset with a 'run' dimension", list(ds.dims))
    runs = np.asarray(ds["run"].values)
    keep = np.ones(runs.size, dtype=bool)
    if runs_subset is not None:
        keep &= np.isin(runs, np.asarray(runs_subset))
    excluded: dict[str, tuple[int, ...]] = {}
    if exclude_nominal:
        nom = keep & nominal_mask(ds)
        if nom.any():
            excluded["nominal"] = tuple(int(r) for r in runs[nom])
            keep &= ~nom
    if "status" in ds:
        status = status_text(ds)
        for reason in sorted(set(status[keep]) - {"done"}):
            bad = keep & (status == reason)
            excluded[reason] = tuple(int(r) for r in runs[bad])
            keep &= ~bad
    if variables is None:
        names = _channel_names(ds)
    else:
        names = [variables] if isinstance(variables, str) else list(variables)
    finite = np.ones(runs.size, dtype=bool)
    for name in names:
        if name not in ds:
            raise SpecError("<dataset>", "channel", f"one of {', '.join(_channel_names(ds))}", name)
        finite &= finite_rows(ds, name)
    nonfinite = keep & ~finite
    if nonfinite.any():
        excluded["non-finite"] = tuple(int(r) for r in runs[nonfinite])
    keep &= finite
    return RunSelection(used=runs[keep], excluded=excluded)


def _channel_names(ds: xr.Dataset) -> list[str]:
    coords = set(ds.coords)  # data variables, in store order, from their Variables (no DataArray built per name)
    return [str(k) for k, var in ds.variables.items() if k not in coords and "time" in var.dims and "run" in var.dims]


def channel_names(ds: xr.Dataset) -> list[str]:
    """Names of the channel variables (dims include ``run`` and ``time``) in store order."""
    return _channel_names(ds)


def reduce_time(values: np.ndarray, metric: str, axis: int = -1) -> np.ndarray:
    """Reduce time histories to one scalar each.

    ``peak`` = max |x|, ``max``, ``min``, ``mean``, ``rms`` = sqrt(mean x^2), ``std``
    (population), ``range`` = max - min, ``last`` = final sample (for a ``python`` template
    with one time sample it is the function's value).
    """
    x = np.asarray(values, dtype=float)
    if metric == "peak":
        return np.max(np.abs(x), axis=axis)
    if metric == "max":
        return np.max(x, axis=axis)
    if metric == "min":
        return np.min(x, axis=axis)
    if metric == "mean":
        return np.mean(x, axis=axis)
    if metric == "rms":
        return np.sqrt(np.mean(x * x, axis=axis))
    if metric == "std":
        return np.std(x, axis=axis)
    if metric == "range":
        return np.max(x, axis=axis) - np.min(x, axis=axis)
    if metric == "last":
        return np.take(x, -1, axis=axis)
    raise SpecError("<analysis>", "metric", f"one of {', '.join(METRICS)}", metric)


def default_metric(ds: xr.Dataset) -> str:
    """The per-run scalar that follows the data: ``last`` (the run's one value) when the study
    has one time sample per run (a ``python`` template returning a number), else ``peak``."""
    return "last" if ds.sizes.get("time", 1) <= 1 else "peak"


def run_metric(
    ds: xr.Dataset,
    channel: str,
    metric: str | None = None,
    time: slice | tuple[float, float] | None = None,
    *,
    exclude_nominal: bool = True,
    runs_subset=None,
) -> tuple[xr.DataArray, RunSelection]:
    """Per-run scalar ``metric`` of ``channel`` over the valid runs (optionally a time window).

    Returns ``(y, selection)``: ``y`` is a DataArray over the used runs with attrs
    ``units``/``metric``/``channel``; ``selection`` says which runs were excluded.
    """
    metric = metric or default_metric(ds)
    sel = valid_runs(ds, channel, exclude_nominal=exclude_nominal, runs_subset=runs_subset)
    da = ds[channel]
    other = [d for d in da.dims if d not in ("run", "time")]
    if other:
        raise SpecError("<dataset>", channel, "a channel with dims (run, time)", list(da.dims))
    allruns = np.asarray(ds["run"].values)
    pos = np.flatnonzero(np.isin(allruns, sel.used))
    if time is None:  # every run's scalar once per channel and metric; rows are reduced independently
        full = memoised(ds, ("metric", channel, metric), channel,
                       lambda: reduce_all(np.asarray(da.transpose("run", "time").values, dtype=float), metric))
        y = full[pos]
        return xr.DataArray(y, dims=("run",), coords={"run": allruns[pos]}, name=f"{channel}_{metric}",
                            attrs={"units": ds[channel].attrs.get("units", ""), "metric": metric, "channel": channel}), sel
    vals = np.asarray(da.transpose("run", "time").values)
    if time is not None:
        t0, t1 = (time.start, time.stop) if isinstance(time, slice) else time
        tv = np.asarray(ds["time"].values)
        tm = np.ones(tv.size, bool)
        if t0 is not None:
            tm &= tv >= t0
        if t1 is not None:
            tm &= tv <= t1
        if not tm.any():
            raise SpecError("<analysis>", "time", "a window containing at least one sample", time)
        on = np.flatnonzero(tm)
        # a window of a sorted time axis is one slice: cut it before copying the runs' rows
        vals = vals[:, on[0]:on[-1] + 1] if on[-1] - on[0] + 1 == on.size else vals[:, tm]
    arr = np.asarray(vals[pos], dtype=float)
    y = reduce_time(arr, metric, axis=1) if arr.size else np.zeros(0)
    out = xr.DataArray(
        y,
        dims=("run",),
        coords={"run": allruns[pos]},
        name=f"{channel}_{metric}",
        attrs={"units": ds[channel].attrs.get("units", ""), "metric": metric, "channel": channel},
    )
    return out, sel


_NOT_GROUPS = {"status", "error", "wall_time", "run_id", "sample", "hash", "design", "unit_design"}


def group_columns(ds: xr.Dataset) -> list[str]:
    """The columns defining the groups (:func:`stochveh.results.store.group_columns`)."""
    from ..results.store import group_columns as _gc

    return _gc(ds)


def _label_values(ds: xr.Dataset, col: str) -> np.ndarray:
    from ..results.store import label_values

    name = f"{col}_label" if f"{col}_label" in ds.variables else col
    return memoised(ds, ("label", col), name, lambda: label_values(ds, col)).copy()


def run_groups(ds: xr.Dataset) -> list[tuple[str, np.ndarray]]:
    """Groups of runs that each hold one full copy of the design: ``(label, run values)`` per
    population x grid cell, in store order (columns: :func:`group_columns`)."""
    return [(label, members.copy()) for label, members in memoised(ds, ("groups",), None, lambda: _run_groups(ds))]


def _run_groups(ds: xr.Dataset) -> list[tuple[str, np.ndarray]]:
    cols = group_columns(ds)
    runs = np.asarray(ds["run"].values)
    if not cols:
        return [("all runs", runs)]
    vals = [_label_values(ds, c) for c in cols]
    order: dict[tuple, list[int]] = {}
    for i in range(runs.size):
        order.setdefault(tuple(v[i] for v in vals), []).append(i)
    return [(", ".join(f"{c} = {v}" for c, v in zip(cols, k)), runs[idx]) for k, idx in order.items()]


def run_group_labels(ds: xr.Dataset, runs=None) -> np.ndarray:
    """The group label (:func:`run_groups`) of each run in ``runs`` (run values; default all)."""
    allruns = np.asarray(ds["run"].values)
    lab = np.full(allruns.size, "all runs", dtype=object)
    pos = {int(r): i for i, r in enumerate(allruns)}
    for label, members in run_groups(ds):
        for r in members:
            lab[pos[int(r)]] = label
    if runs is None:
        return lab.astype(str)
    return np.asarray([lab[pos[int(r)]] for r in np.asarray(runs)], dtype=str)


def reference_runs(ds: xr.Dataset, runs_subset) -> tuple[np.ndarray, str]:
    """Runs of the reference (first, ``original``) population in the grid cell of ``runs_subset``.

    A derived population (the degraded vehicle) is judged against the original vehicle's limit
    in the same conditions: this gives the runs that limit comes from, and a label such as
    ``"original, terrain.class = C"``. For a study with one population it is ``runs_subset``."""
    runs_subset = np.asarray(runs_subset)
    if "population" not in ds.variables or runs_subset.size == 0:
        return runs_subset, ""
    allruns = np.asarray(ds["run"].values)
    pops = _label_values(ds, "population")
    first = pops[0]
    i0 = int(np.flatnonzero(np.isin(allruns, runs_subset))[0])
    cell = [c for c in group_columns(ds) if c != "population"]
    mask = pops == first
    for c in cell:
        v = _label_values(ds, c)
        mask &= v == v[i0]
    where = ", ".join(f"{c} = {_label_values(ds, c)[i0]}" for c in cell)
    return allruns[mask], (f"{first}" + (f", {where}" if where else ""))


def nominal_run(ds: xr.Dataset, runs_subset=None) -> int | None:
    """The first nominal run (``sample == -1``) that is done, in ``runs_subset`` if given."""
    mask = nominal_mask(ds)
    if runs_subset is not None:
        mask &= np.isin(np.asarray(ds["run"].values), np.asarray(runs_subset))
    if "status" in ds:
        mask &= status_text(ds) == "done"
    idx = np.flatnonzero(mask)
    return int(ds["run"].values[idx[0]]) if idx.size else None


def _position(ds: xr.Dataset, run) -> int:
    runs = memoised(ds, ("runs",), None, lambda: np.asarray(ds["run"].values))
    pos = np.flatnonzero(runs == run)
    if not pos.size:
        raise KeyError(run)
    return int(pos[0])


def run_is_finite(ds: xr.Dataset, channel: str, run) -> bool:
    """Whether every value of ``channel`` of the run with coordinate ``run`` is finite."""
    return bool(finite_rows(ds, channel)[_position(ds, run)])


def run_metric_value(ds: xr.Dataset, channel: str, run, metric: str) -> float:
    """:func:`reduce_time` ``metric`` of the run ``run``'s ``channel`` (the per-run values that
    :func:`run_metric` memoises, so no history is read twice)."""
    full = memoised(ds, ("metric", channel, metric), channel,
                    lambda: reduce_all(np.asarray(ds[channel].transpose("run", "time").values, dtype=float), metric))
    return float(full[_position(ds, run)])


def run_row(ds: xr.Dataset, name: str, run) -> np.ndarray:
    """The values of variable ``name`` (dims ``run``, ...) for the run with coordinate value ``run``
    (``ds[name].sel(run=run).values`` without building DataArrays)."""
    runs = memoised(ds, ("runs",), None, lambda: np.asarray(ds["run"].values))
    pos = np.flatnonzero(runs == run)
    if not pos.size:
        raise KeyError(run)
    var = ds.variables[name]
    axis = var.dims.index("run")
    return np.asarray(var.values)[(slice(None),) * axis + (int(pos[0]),)]  # a view of the run's values


def finite_values(values) -> tuple[np.ndarray, int]:
    """Drop NaN / inf entries of a 1-D array; return (finite values, number dropped)."""
    y = np.asarray(values, dtype=float).ravel()
    ok = np.isfinite(y)
    return y[ok], int((~ok).sum())


# ---------------------------------------------------------------------------------------------
# exceedance probability with binomial intervals
# ---------------------------------------------------------------------------------------------


def _check_conf(conf: float) -> float:
    if not (isinstance(conf, (int, float)) and 0.0 < float(conf) < 1.0):
        raise SpecError("<analysis>", "conf", "a confidence level strictly between 0 and 1", conf)
    return float(conf)


def wilson_interval(k: int, n: int, conf: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k/n`` (formula in the module docstring)."""
    conf = _check_conf(conf)
    if n <= 0:
        return (0.0, 1.0)
    from scipy.special import ndtri  # the standard normal quantile (scipy.stats.norm.ppf is this)

    z = float(ndtri(0.5 + conf / 2.0))
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def clopper_pearson_interval(k: int, n: int, conf: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson (beta-quantile) interval for ``k/n``; coverage >= ``conf`` for every p."""
    conf = _check_conf(conf)
    if n <= 0:
        return (0.0, 1.0)
    from scipy.special import betaincinv  # the beta quantile (the same values as scipy.stats.beta.ppf)

    alpha = 1.0 - conf
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha / 2.0))
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1.0 - alpha / 2.0))
    return (lo, hi)


@dataclass(frozen=True)
class Exceedance:
    """``P(Y > threshold)`` (or ``<`` for ``side="below"``) estimated from ``n`` runs."""

    threshold: float
    side: str
    k: int
    n: int
    conf: float
    wilson: tuple[float, float]
    clopper_pearson: tuple[float, float]
    n_excluded: int = 0

    @property
    def p(self) -> float:
        return self.k / self.n if self.n else float("nan")

    def as_dict(self) -> dict:
        return {
            "threshold": self.threshold,
            "side": self.side,
            "k": self.k,
            "n": self.n,
            "p": self.p,
            "conf": self.conf,
            "wilson_low": self.wilson[0],
            "wilson_high": self.wilson[1],
            "cp_low": self.clopper_pearson[0],
            "cp_high": self.clopper_pearson[1],
            "n_excluded": self.n_excluded,
        }


def exceedance_probability(values, threshold: float, *, side: str = "above", conf: float = 0.95) -> Exceedance:
    """Fraction of finite ``values`` beyond ``threshold`` with Wilson and Clopper-Pearson intervals.

    ``side="above"`` counts ``y > threshold``, ``"below"`` counts ``y < threshold``. Non-finite
    entries (failed runs) are excluded and counted in ``n_excluded``.
    """
    if side not in ("above", "below"):
        raise SpecError("<analysis>", "side", "'above' or 'below'", side)
    if not isinstance(threshold, (int, float, np.floating)) or not math.isfinite(float(threshold)):
        raise SpecError("<analysis>", "threshold", "a finite number", threshold)
    y, dropped = finite_values(values)
    n = int(y.size)
    if n == 0:
        raise SpecError("<analysis>", "values", "at least one finite per-run value", f"{dropped} non-finite")
    k = int(np.sum(y > threshold) if side == "above" else np.sum(y < threshold))
    return Exceedance(
        threshold=float(threshold),
        side=side,
        k=k,
        n=n,
        conf=_check_conf(conf),
        wilson=wilson_interval(k, n, conf),
        clopper_pearson=clopper_pearson_interval(k, n, conf),
        n_excluded=dropped,
    )


def exceedance_from_study(
    ds: xr.Dataset, channel: str, threshold: float, *, metric: str | None = None, side: str = "above", conf: float = 0.95,
    runs_subset=None,
) -> Exceedance:
    """:func:`exceedance_probability` of a channel's per-run ``metric`` (default
    :func:`default_metric`) over ``runs_subset`` (one group: :func:`run_groups`; all runs when
    None); excluded runs are counted. :func:`exceedance_by_group` gives every group."""
    y, sel = run_metric(ds, channel, metric, runs_subset=runs_subset)
    res = exceedance_probability(y.values, threshold, side=side, conf=conf) if sel.n_used else None
    if res is None:
        raise SpecError("<dataset>", channel, "at least one completed run with finite values", sel.summary())
    return replace(res, n_excluded=res.n_excluded + sel.n_excluded)


def exceedance_by_group(
    ds: xr.Dataset, channel: str, threshold: float, *, metric: str | None = None, side: str = "above", conf: float = 0.95,
) -> list[tuple[str, Exceedance]]:
    """:func:`exceedance_from_study` for each population x grid cell (:func:`run_groups`)."""
    return [(label, exceedance_from_study(ds, channel, threshold, metric=metric, side=side, conf=conf, runs_subset=runs))
            for label, runs in run_groups(ds)]


# ---------------------------------------------------------------------------------------------
# extreme-value fit on per-run maxima
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExtremeFit:
    """A GEV or Gumbel model fitted to ``n`` per-run maxima.

    ``loc`` (mu), ``scale`` (sigma > 0), ``shape`` (xi, GEV convention: xi > 0 heavy upper tail
    (Frechet), xi < 0 bounded tail (Weibull), 0 for Gumbel). Same units as the data for mu and
    sigma.
    """

    model: str
    loc: float
    scale: float
    shape: float
    n: int
    data: np.ndarray = field(repr=False)

    @property
    def dist(self):
        return _dist(self.model, self.loc, self.scale, self.shape)

    def exceedance(self, threshold: float) -> float:
        """Model ``P(Y > threshold)`` (survival function)."""
        return float(self.dist.sf(threshold))

    def return_level(self, p: float) -> float:
        """Level exceeded with probability ``p`` by one run's maximum (``F^-1(1 - p)``)."""
        if not 0.0 < p < 1.0:
            raise SpecError("<analysis>", "p", "a probability strictly between 0 and 1", p)
        return float(self.dist.isf(p))

    def log_likelihood(self) -> float:
        return float(np.sum(self.dist.logpdf(self.data)))

    def bootstrap(self, n_boot: int = 200, seed: int | np.random.Generator | None = 0, *, with_ad: bool = False):
        """Parametric bootstrap: refit ``n_boot`` samples of size ``n`` drawn from this model.

        Returns an ``(n_boot, 3)`` array of (loc, scale, shape); refits that fail are dropped.
        ``with_ad=True`` also returns each refitted sample's Anderson-Darling statistic.
        """
        if n_boot < 10:
            raise SpecError("<analysis>", "n_boot", "at least 10 bootstrap samples", n_boot)
        rng = np.random.default_rng(seed)
        samples = self.dist.rvs(size=(n_boot, self.n), random_state=rng)
        if self.model == "gumbel":
            loc, scale = gumbel_mle(samples)
            out = np.column_stack([loc, scale, np.zeros(n_boot)])
            good = np.all(np.isfinite(out), axis=1)
            if with_ad:
                ad = anderson_darling(samples, _dist("gumbel", loc[:, None], scale[:, None], 0.0).cdf)
                return out[good], ad[good]
            return out[good]
        out = np.empty((n_boot, 3))
        good = np.ones(n_boot, dtype=bool)
        for b in range(n_boot):
            try:
                out[b] = _fit_params(samples[b], self.model, start=(self.loc, self.scale, self.shape))
            except (ValueError, RuntimeError, FloatingPointError):
                good[b] = False
        keep = good & np.all(np.isfinite(out), axis=1)
        if with_ad:
            ad = np.full(n_boot, np.nan)
            for b in np.flatnonzero(keep):
                ad[b] = anderson_darling(samples[b], _dist(self.model, *out[b]).cdf)
            return out[keep], ad[keep]
        return out[keep]

    def anderson_darling(self) -> float:
        """Anderson-Darling statistic ``A^2`` of the data against the fitted model."""
        return float(anderson_darling(self.data, self.dist.cdf))

    def tail_estimate(self, threshold: float, conf: float = 0.95, n_boot: int = 200,
                      seed: int | np.random.Generator | None = 0) -> "TailEstimate":
        """Model ``P(Y > threshold)``, its parametric-bootstrap interval and the goodness of fit.

        The fit is judged by the Anderson-Darling statistic of the data against the fitted
        model; its p-value comes from the same parametric bootstrap (each bootstrap sample is
        refitted and its own ``A^2`` computed, so estimating the parameters is accounted for:
        Stute, Gonzales Manteiga & Presedo Quindimil 1993). ``p_fit < 0.05`` marks a poor fit:
        the tail model should not be trusted there (``poor_fit``)."""
        conf = _check_conf(conf)
        params, ad_boot = self.bootstrap(n_boot, seed, with_ad=True)
        ps = _dist(self.model, params[:, 0], params[:, 1], params[:, 2]).sf(threshold)
        lo, hi = np.quantile(ps, [0.5 - conf / 2.0, 0.5 + conf / 2.0])
        ad = self.anderson_darling()
        p_fit = float((np.sum(ad_boot >= ad) + 1.0) / (ad_boot.size + 1.0))
        return TailEstimate(self.model, self.exceedance(threshold), float(lo), float(hi), ad, p_fit)

    def exceedance_interval(
        self, threshold: float, conf: float = 0.95, n_boot: int = 200, seed: int | np.random.Generator | None = 0
    ) -> tuple[float, float, float]:
        """``(p, low, high)``: model exceedance probability and its parametric-bootstrap interval."""
        conf = _check_conf(conf)
        params = self.bootstrap(n_boot, seed)
        ps = _dist(self.model, params[:, 0], params[:, 1], params[:, 2]).sf(threshold)
        lo, hi = np.quantile(ps, [0.5 - conf / 2.0, 0.5 + conf / 2.0])
        return self.exceedance(threshold), float(lo), float(hi)

    def return_level_interval(
        self, p: float, conf: float = 0.95, n_boot: int = 200, seed: int | np.random.Generator | None = 0
    ) -> tuple[float, float, float]:
        """``(level, low, high)`` for the level exceeded with probability ``p``."""
        conf = _check_conf(conf)
        level = self.return_level(p)
        params = self.bootstrap(n_boot, seed)
        ls = _dist(self.model, params[:, 0], params[:, 1], params[:, 2]).isf(p)
        lo, hi = np.quantile(ls, [0.5 - conf / 2.0, 0.5 + conf / 2.0])
        return level, float(lo), float(hi)


@dataclass(frozen=True)
class TailEstimate:
    """Tail-model exceedance probability ``p`` with its interval, and the model's fit
    (Anderson-Darling ``ad`` and its bootstrap p-value ``p_fit``)."""

    model: str
    p: float
    low: float
    high: float
    ad: float
    p_fit: float

    @property
    def poor_fit(self) -> bool:
        return self.p_fit < 0.05

    def warning(self) -> str:
        """One line when the fit is poor, else ''."""
        if not self.poor_fit:
            return ""
        return (f"the {self.model.upper()} model fits the per-run values poorly (Anderson-Darling A² = {self.ad:.3g}, "
                f"bootstrap p = {self.p_fit:.3g} < 0.05): its tail probability is not reliable; use k/n and its interval, "
                "or another tail model")


def anderson_darling(x, cdf) -> np.ndarray:
    """Anderson-Darling statistic ``A^2 = -n - (1/n) sum (2i - 1) [ln F(x_(i)) + ln(1 - F(x_(n+1-i)))]``
    of the sample(s) ``x`` (last axis) against ``cdf`` (a callable broadcasting over ``x``)."""
    xs = np.sort(np.asarray(x, dtype=float), axis=-1)
    n = xs.shape[-1]
    f = np.clip(cdf(xs), 1e-300, 1.0 - 1e-16)
    i = np.arange(1, n + 1)
    term = (2 * i - 1) * (np.log(f) + np.log1p(-f[..., ::-1]))
    return -n - term.sum(axis=-1) / n


def gumbel_mle(samples) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-likelihood Gumbel (max) ``loc``, ``scale`` of each row of ``samples`` (last axis).

    The likelihood equations reduce to one equation in the scale (e.g. Coles 2001, §3.3):
    ``h(s) = s - mean(z) + sum(z w) / sum(w) = 0`` with ``w = exp(-z/s)`` (``z`` the sample
    shifted by its minimum, which leaves ``s`` unchanged); ``h' = 1 + Var_w(z)/s^2 > 0``, so
    Newton's method from the moment estimate converges monotonically. Then
    ``loc = min - s ln(mean(w))``. Vectorised over rows (a bootstrap of 200 refits costs
    milliseconds instead of the seconds of one ``scipy.stats.gumbel_r.fit`` per sample)."""
    x = np.asarray(samples, dtype=float)
    x2 = x.reshape(-1, x.shape[-1])
    lo = x2.min(axis=1, keepdims=True)
    z = x2 - lo
    zbar = z.mean(axis=1)
    s = np.sqrt(6.0) * z.std(axis=1) / np.pi
    s = np.where(s > 0, s, np.nan)
    for _ in range(100):
        w = np.exp(-z / s[:, None])
        sw = w.sum(axis=1)
        m1 = (z * w).sum(axis=1) / sw
        m2 = (z * z * w).sum(axis=1) / sw
        h = s - zbar + m1
        dh = 1.0 + (m2 - m1 * m1) / (s * s)
        step = h / dh
        s_new = s - step
        s = np.where(s_new > 0, s_new, 0.5 * s)
        if np.all(~np.isfinite(step) | (np.abs(step) <= 1e-12 * s)):
            break
    w = np.exp(-z / s[:, None])
    loc = lo[:, 0] - s * np.log(w.mean(axis=1))
    shape = x.shape[:-1]
    return loc.reshape(shape), s.reshape(shape)


class Gumbel:
    """The Gumbel (maximum) distribution with location ``loc`` and scale ``scale`` (arrays
    broadcast): ``F(y) = exp(-exp(-z))``, ``z = (y - loc) / scale``. The methods of a frozen
    ``scipy.stats.gumbel_r`` that the tail model uses, with the same arithmetic (so the same
    values to the last bit for finite arguments), without importing ``scipy.stats`` (0.4 s) --
    the report's default tail model is this one."""

    def __init__(self, loc, scale):
        self.loc, self.scale = loc, scale

    def _z(self, y):
        return np.asarray((np.asarray(y, dtype=float) - self.loc) / self.scale)

    def cdf(self, y):
        return np.exp(-np.exp(-self._z(y)))

    def sf(self, y):
        from scipy.special import expm1

        return -expm1(-np.exp(-self._z(y)))

    def logpdf(self, y):
        z = self._z(y)
        return -z - np.exp(-z) - np.log(self.scale)

    def ppf(self, q):
        return -np.log(-np.log(np.asarray(q, dtype=float))) * self.scale + self.loc

    def isf(self, p):
        return -np.log(-np.log1p(-np.asarray(p, dtype=float))) * self.scale + self.loc

    def rvs(self, size=None, random_state=None):
        """Draws by inverting uniform variates of ``random_state`` (a numpy Generator)."""
        u = random_state.uniform(size=size)
        return -np.log(-np.log(u)) * self.scale + self.loc


def _dist(model: str, loc: float, scale: float, shape: float):
    if model == "gumbel":
        return Gumbel(loc, scale)
    from scipy import stats

    return stats.genextreme(-shape, loc=loc, scale=scale)


def _fit_params(y: np.ndarray, model: str, start: tuple[float, float, float] | None = None) -> tuple[float, float, float]:
    if model == "gumbel":
        loc, scale = gumbel_mle(y)
        return float(loc), float(scale), 0.0
    from scipy import stats

    if start is not None:
        c, loc, scale = stats.genextreme.fit(y, -start[2], loc=start[0], scale=start[1])
    else:
        c, loc, scale = stats.genextreme.fit(y)
    return float(loc), float(scale), float(-c)


def fit_extremes(maxima, model: str = "gev") -> ExtremeFit:
    """Fit a GEV (``model="gev"``) or Gumbel (``"gumbel"``) model to per-run maxima by MLE.

    Non-finite entries are dropped. At least 10 finite values with some spread are required;
    below ~30 the GEV shape is poorly determined (prefer Gumbel and read the bootstrap band).
    """
    if model not in ("gev", "gumbel"):
        raise SpecError("<analysis>", "model", "'gev' or 'gumbel'", model)
    y, _ = finite_values(maxima)
    if y.size < 10:
        raise SpecError("<analysis>", "maxima", "at least 10 finite per-run maxima for an extreme-value fit", int(y.size))
    if np.ptp(y) <= 0.0:
        raise SpecError("<analysis>", "maxima", "per-run maxima that are not all equal", float(y[0]))
    loc, scale, shape = _fit_params(y, model)
    return ExtremeFit(model=model, loc=loc, scale=scale, shape=shape, n=int(y.size), data=y)


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def new_axes(ax=None, figsize: tuple[float, float] = (6.0, 4.0), *, left: float = 0.8, bottom: float = 0.6,
             right: float = 0.25, top: float = 0.5):
    """``(figure, axes)``: the given Axes' figure, or a new pyplot-free Figure (Agg canvas, so it
    works headless and in worker threads). Save with ``fig.savefig(path)``.

    Margins are fixed, in inches (``left`` room for the y tick labels and label, ``bottom``
    for the x label, ``top`` for a two-line title): computing them from the text extents
    (constrained layout) costs a third of a simple figure's drawing time."""
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    w, h = figsize
    fig = Figure(figsize=figsize)
    fig.subplots_adjust(left=min(0.6, left / w), right=1 - right / w, bottom=min(0.5, bottom / h), top=1 - top / h)
    return fig, fig.subplots()


def label_margin(labels, fontsize: float = 8.0) -> float:
    """Inches needed left of an axes for the longest of ``labels`` at ``fontsize`` (approx.)."""
    n = max((len(str(x)) for x in labels), default=4)
    return 0.35 + 0.0075 * fontsize * n


def exceedance_curve(values, fit: ExtremeFit | None = None, threshold: float | None = None) -> dict:
    """The data of the exceedance figure (shared by :func:`plot_exceedance` and
    :func:`spec_exceedance`): the finite values sorted downwards with their Weibull plotting
    positions ``i/(n+1)`` (``y``, ``p``) and, with a fit, the model's survival function on a grid
    from a little below the smallest value (or the threshold) to 30 % of the span beyond the
    largest (``grid``, ``sf``; points where it is 0 dropped: the log axis cannot draw them)."""
    y, _ = finite_values(values)
    ys = np.sort(y)[::-1]
    out = {"y": ys, "p": np.arange(1, ys.size + 1) / (ys.size + 1.0)}
    if fit is not None and ys.size:
        lo = min(ys.min(), threshold if threshold is not None else ys.min())
        hi = max(ys.max(), threshold if threshold is not None else ys.max())
        span = hi - lo if hi > lo else 1.0
        grid = np.linspace(lo - 0.05 * span, hi + 0.3 * span, 200)
        sf = fit.dist.sf(grid)
        ok = sf > 0
        out["grid"], out["sf"] = grid[ok], sf[ok]
    return out


#: the probability axis of the exceedance figure
EXCEEDANCE_LABEL = "exceedance probability P(Y > y) [-]"


def plot_exceedance(values, fit: ExtremeFit | None = None, threshold: float | None = None, *, ax=None, label: str = "", units: str = ""):
    """Empirical exceedance curve ``P(Y > y)`` (Weibull plotting positions ``i/(n+1)``), with the
    fitted extreme-value model and the threshold when given. Returns the matplotlib Axes."""
    _, ax = new_axes(ax, (6.0, 4.0))
    c = exceedance_curve(values, fit, threshold)
    ax.semilogy(c["y"], c["p"], "o", ms=4, label="runs (i/(n+1))")
    if "grid" in c:
        ax.semilogy(c["grid"], c["sf"], "-", label=f"{fit.model.upper()} fit")
    if threshold is not None:
        ax.axvline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:.4g}")
    ax.set_xlabel(f"{label} [{units}]" if units else label)
    ax.set_ylabel(EXCEEDANCE_LABEL)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def spec_exceedance(values, fit: ExtremeFit | None = None, threshold: float | None = None, *, label: str = "", units: str = "",
                    title: str = "") -> dict:
    """:func:`plot_exceedance` as a plotly.js spec (:mod:`stochveh.figspec`): the runs at their
    plotting positions, the fitted tail model and the threshold (a dashed vertical line in the
    legend) on a logarithmic probability axis; the x axis names the quantity and its unit and
    its title is kept inside the figure (``automargin``)."""
    from .. import figspec as fs

    c = exceedance_curve(values, fit, threshold)
    xlab = fs.label(label or "value", units if units not in ("", "1") else "")
    # float64 arrays: the hover shows each run's value as stored, and a tail probability below
    # float32's range (far extrapolation) stays > 0 on the log axis
    data = [{"type": "scatter", "mode": "markers", "x": fs.arr(c["y"], "f8"), "y": fs.arr(c["p"], "f8"), "name": "runs (i/(n+1))",
             "marker": {"color": fs.color(0), "size": 6}, "hovertemplate": "%{x:.4g}: P = %{y:.3g}<extra>run</extra>"}]
    if "grid" in c:
        data.append({"type": "scatter", "mode": "lines", "x": fs.arr(c["grid"], "f8"), "y": fs.arr(c["sf"], "f8"),
                     "name": f"{fit.model.upper()} fit", "line": {"color": fs.color(1), "width": 1.6},
                     "hovertemplate": "%{x:.4g}: P = %{y:.3g}<extra>" + fit.model.upper() + "</extra>"})
    layout = {"xaxis": {"title": {"text": xlab}, "automargin": True},
              "yaxis": {"title": {"text": EXCEEDANCE_LABEL}, "type": "log", "exponentformat": "power", "automargin": True},
              "legend": {"x": 0.99, "xanchor": "right", "y": 0.99, "yanchor": "top", "bgcolor": "rgba(255,255,255,0.7)",
                         "font": {"size": 10}}}
    if threshold is not None:
        layout["shapes"] = [{"type": "line", "xref": "x", "yref": "paper", "x0": float(threshold), "x1": float(threshold), "y0": 0,
                             "y1": 1, "line": {"color": "#000000", "width": 1, "dash": "dash"}, "showlegend": True,
                             "name": f"threshold {threshold:.4g}" + (f" {units}" if units not in ("", "1") else "")}]
    return fs.figure(data, layout, title=title or f"Exceedance of {xlab}")
