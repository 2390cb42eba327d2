"""Sensitivity of a per-run scalar to the design factors.

Sampling-based measures (any design with independent rows: Monte Carlo, LHS, Sobol', CSV)
    For factors ``X`` (n x d) and output ``y`` (n):

    * ``pearson``  - linear correlation ``r(x_j, y)``;
    * ``spearman`` - Pearson correlation of the ranks (monotone association);
    * ``pcc``      - partial correlation: correlation of ``x_j`` and ``y`` after removing the
      linear effect of the other factors; from the inverse ``P`` of the joint correlation
      matrix of ``[X, y]``: ``PCC_j = -P_jy / sqrt(P_jj P_yy)``;
    * ``prcc``     - the same on ranks;
    * ``src``      - standardised regression coefficients ``beta_j s_j / s_y`` of the least-
      squares fit ``y ~ X``: ``SRC = R_xx^-1 r_xy`` (correlation-matrix form). For a linear
      model with independent factors ``SRC_j^2`` is the share of variance of ``x_j`` and
      ``sum SRC_j^2 = R^2``;
    * ``srrc``     - the same on ranks.

    ``R^2`` of the (rank) regression is reported with SRC/SRRC: when it is low (< ~0.7) the
    model is not (monotonically) linear and the coefficients explain little; use Sobol'.
    Confidence intervals are bootstrap percentile intervals: the rows are resampled with
    replacement ``n_boot`` times and every measure recomputed (ranks re-taken per resample).
    References: Saltelli et al., *Global Sensitivity Analysis: The Primer* (Wiley 2008), ch. 1;
    Helton & Davis (2002) for PCC/PRCC/SRC/SRRC on LHS designs.

Variance-based (design ``saltelli``)
    First-order ``S1_j = V[E(y|x_j)] / V(y)`` and total ``ST_j = E[V(y|x_~j)] / V(y)`` indices
    by SALib's estimators (Saltelli 2010 / Jansen) on the Saltelli cross-sampled rows, with
    bootstrap confidence half-widths. The analyzer uses the *structure* of the rows (blocks of
    ``2d + 2``, or ``d + 2`` without second order), so every run must be present: a missing run
    breaks its block, and this module raises instead of guessing.

Elementary effects (design ``morris``)
    ``mu*`` (mean |EE|, importance) and ``sigma`` (spread, nonlinearity/interaction) per factor
    from SALib's Morris analyzer; trajectories (``d + 1`` rows each) that contain a failed run
    are dropped whole and reported.

All functions exclude non-finite outputs and report how many rows were dropped.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..errors import SpecError
from .reliability import RunSelection, new_axes, nominal_mask, run_groups, run_metric, status_text, text_array

CORRELATION_MEASURES = ("pearson", "spearman", "pcc", "prcc", "src", "srrc")
SIGNED = CORRELATION_MEASURES + ("mu",)
#: default of the Saltelli design's ``calc_second_order`` option (the same as SALib's)
SALTELLI_SECOND_ORDER_DEFAULT = True
MORRIS_LEVELS_DEFAULT = 4


# ---------------------------------------------------------------------------------------------
# correlation / regression measures
# ---------------------------------------------------------------------------------------------


def average_ranks(z: np.ndarray, axis: int = -2) -> np.ndarray:
    """Ranks 1..n along ``axis``, ties sharing the mean of their ranks (the 'average' method of
    ``scipy.stats.rankdata``: the same values, without importing scipy.stats). A slice holding
    a NaN is all NaN (rankdata's ``nan_policy='propagate'``)."""
    a = np.moveaxis(np.asarray(z, dtype=float), axis, -1)
    n = a.shape[-1]
    order = np.argsort(a, axis=-1, kind="stable")
    srt = np.take_along_axis(a, order, axis=-1)
    idx = np.broadcast_to(np.arange(n), srt.shape)
    first = np.ones(srt.shape, dtype=bool)
    first[..., 1:] = srt[..., 1:] != srt[..., :-1]
    last = np.ones(srt.shape, dtype=bool)
    last[..., :-1] = first[..., 1:]
    start = np.maximum.accumulate(np.where(first, idx, 0), axis=-1)
    end = np.flip(np.minimum.accumulate(np.flip(np.where(last, idx, n - 1), axis=-1), axis=-1), axis=-1)
    ranks = np.empty(srt.shape, dtype=float)
    np.put_along_axis(ranks, order, 0.5 * (start + end + 2), axis=-1)
    if n:
        ranks = np.where(np.isnan(a).any(axis=-1, keepdims=True), np.nan, ranks)
    return np.moveaxis(ranks, -1, axis)


def resampled_ranks(z: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """:func:`average_ranks` (along the rows) of every bootstrap resample ``z[:, idx]`` of the
    designs ``z`` (G, n, k), as (G * b, n, k) for ``idx`` (b, n), without sorting a resample:
    the tie classes of each column of ``z`` are found once, and an element of class c gets in a
    resample the rank S_c + (C_c + 1) / 2, with C_c the number of the resample's elements in
    class c and S_c the number in lower classes (rankdata's 'average' method: the same
    half-integers). ``z`` must be finite (the cleaned designs)."""
    z = np.asarray(z, dtype=float)
    g, n, k = z.shape
    b = idx.shape[0]
    order = np.argsort(z, axis=1, kind="stable")
    srt = np.take_along_axis(z, order, axis=1)
    dense = np.zeros(srt.shape, dtype=np.int64)
    dense[:, 1:] = np.cumsum(srt[:, 1:] != srt[:, :-1], axis=1)
    cls = np.empty_like(dense)
    np.put_along_axis(cls, order, dense, axis=1)  # (g, n, k): each element's tie class 0..n-1
    cr = np.moveaxis(cls, 2, 1)[:, None, :, idx]  # (g, 1, k, b, n) -> classes of each resample
    cr = np.moveaxis(cr[:, 0], 2, 1)  # (g, b, k, n)
    base = (np.arange(g * b * k, dtype=np.int64) * n).reshape(g, b, k, 1)
    counts = np.bincount((cr + base).ravel(), minlength=g * b * k * n).reshape(g, b, k, n)
    below = np.cumsum(counts, axis=-1) - counts
    ranks = 0.5 * (2 * np.take_along_axis(below, cr, axis=-1) + np.take_along_axis(counts, cr, axis=-1) + 1)
    return np.moveaxis(ranks, 2, 3).reshape(g * b, n, k)


def _standardise(z: np.ndarray) -> np.ndarray:
    """Centre and scale along axis -2 (rows); constant columns become NaN."""
    mu = z.mean(axis=-2, keepdims=True)
    sd = z.std(axis=-2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(sd > 0, (z - mu) / np.where(sd > 0, sd, 1.0), np.nan)


def _measures_batch(z: np.ndarray, ranked: bool, ranks: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """``z`` (B, n, d+1), output in the last column. Returns arrays (B, d) per measure + 'r2' (B,).

    Partial correlations come from the regression rather than from the inverse of the joint
    correlation matrix of ``[X, y]`` (which is singular when ``y`` is an exact linear function
    of the factors, and then gives arbitrary signs): with ``C`` the factors' correlation matrix,
    ``beta = C^-1 r_xy`` (the SRCs) and ``R^2 = beta . r_xy``,
    ``PCC_j = beta_j / sqrt(beta_j^2 + (1 - R^2) [C^-1]_jj)`` (the identity
    ``PCC^2 = t^2 / (t^2 + dof)`` of the regression t statistic). An exact linear output
    (``R^2 = 1``) gives ``PCC_j = sign(beta_j)``; a factor without effect on an exact function
    of the others (``beta_j = 0``, ``R^2 = 1``) is undefined (NaN). Collinear factors (a
    singular ``C``) make every PCC/SRC of that resample undefined (NaN)."""
    if ranked:
        z = average_ranks(z, axis=-2) if ranks is None else ranks
    zs = _standardise(z)
    n = z.shape[-2]
    d = z.shape[-1] - 1
    corr = np.einsum("bni,bnj->bij", zs, zs) / n
    simple = corr[:, :d, d]
    partial = np.full((z.shape[0], d), np.nan)
    srcs = np.full((z.shape[0], d), np.nan)
    r2 = np.full(z.shape[0], np.nan)
    ok = np.all(np.isfinite(corr), axis=(1, 2))
    if n > d + 1 and ok.any():
        cxx = corr[ok][:, :d, :d]
        rxy = corr[ok][:, :d, d]
        ev = np.linalg.eigvalsh(cxx)
        regular = ev[:, 0] > 1e-10 * np.maximum(ev[:, -1], 1e-300)
        okr = np.flatnonzero(ok)[regular]
        if okr.size:
            inv = np.linalg.inv(cxx[regular])
            beta = np.einsum("bij,bj->bi", inv, rxy[regular])
            rr = np.einsum("bi,bi->b", beta, rxy[regular])
            resid = np.clip(1.0 - rr, 0.0, None)
            den = np.sqrt(beta * beta + resid[:, None] * np.einsum("bii->bi", inv))
            with np.errstate(invalid="ignore", divide="ignore"):
                pc = np.where(den > 0, beta / np.where(den > 0, den, 1.0), np.nan)
            # exact function of the factors (R^2 = 1 to rounding): sign(beta_j), undefined for beta_j ~ 0
            exact = resid < 1e-10
            if exact.any():
                bmax = np.max(np.abs(beta[exact]), axis=1, keepdims=True)
                pc[exact] = np.where(np.abs(beta[exact]) > 1e-7 * bmax, np.sign(beta[exact]), np.nan)
            partial[okr] = np.clip(pc, -1.0, 1.0)
            srcs[okr] = beta
            r2[okr] = rr
    return {"simple": simple, "partial": partial, "src": srcs, "r2": r2}


_LINEAR = {"pearson": "simple", "pcc": "partial", "src": "src", "r2_src": "r2"}
_RANKED = {"spearman": "simple", "prcc": "partial", "srrc": "src", "r2_srrc": "r2"}


def _all_measures(z: np.ndarray, measures=CORRELATION_MEASURES, ranks=None) -> dict[str, np.ndarray]:
    """Every measure of ``measures`` (and its R^2) for each of the B designs in ``z`` (B, n, d+1);
    the linear or the rank pass is skipped when no measure needs it (each is computed on its own,
    so the values do not depend on which others are asked for). ``ranks``: a callable giving
    ``z``'s average ranks (:func:`resampled_ranks` for bootstrap resamples), called only when a
    rank measure is asked for."""
    out = {}
    want = set(measures) | {"r2_" + m for m in measures if m in ("src", "srrc")}
    for table, ranked in ((_LINEAR, False), (_RANKED, True)):
        if want & set(table):
            res = _measures_batch(z, ranked=ranked, ranks=ranks() if ranked and ranks is not None else None)
            out.update({k: res[v] for k, v in table.items()})
    return out


def _clean_xy(X, y, factors=None) -> tuple[np.ndarray, np.ndarray, list[str], int]:
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2 or X.shape[0] != y.size:
        raise SpecError("<analysis>", "X", f"a design matrix with {y.size} rows (one per output value)", X.shape)
    names = list(factors) if factors is not None else [f"x{j + 1}" for j in range(X.shape[1])]
    if len(names) != X.shape[1]:
        raise SpecError("<analysis>", "factors", f"{X.shape[1]} factor names", names)
    ok = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    return X[ok], y[ok], names, int((~ok).sum())


def correlation_indices(
    X,
    y,
    factors=None,
    *,
    measures=CORRELATION_MEASURES,
    n_boot: int = 500,
    conf: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> xr.Dataset:
    """Correlation and regression sensitivity measures with bootstrap percentile intervals.

    ``X`` (n x d) design values, ``y`` (n) per-run output. Rows with a non-finite output or
    factor are dropped (``attrs["n_excluded"]``). Returns a Dataset with ``value``, ``low``,
    ``high`` over (``measure``, ``factor``) and ``r2`` over ``measure`` (R^2 of the linear /
    rank regression for src / srrc, NaN for the others). ``n_boot = 0`` skips the bootstrap.
    A constant factor gets NaN everywhere; pcc/src need ``n > d + 1`` rows.
    """
    _check_correlation_args(measures, conf)
    X, y, names, dropped = _clean_xy(X, y, factors)
    res = _correlation_batch([(X, y, dropped)], measures, n_boot, conf, seed)[0]
    if isinstance(res, SpecError):
        raise res
    return _correlation_dataset(res, measures, names, conf, n_boot)


def _check_correlation_args(measures, conf) -> None:
    unknown = [m for m in measures if m not in CORRELATION_MEASURES]
    if unknown:
        raise SpecError("<analysis>", "measures", f"names among {', '.join(CORRELATION_MEASURES)}", unknown)
    if not 0.0 < conf < 1.0:
        raise SpecError("<analysis>", "conf", "a confidence level strictly between 0 and 1", conf)


def _correlation_dataset(res: dict, measures, names, conf, n_boot) -> xr.Dataset:
    return xr.Dataset(
        {
            "value": (("measure", "factor"), res["value"]),
            "low": (("measure", "factor"), res["low"]),
            "high": (("measure", "factor"), res["high"]),
            "r2": ("measure", res["r2"]),
        },
        coords={"measure": list(measures), "factor": names},
        attrs={"n": res["n"], "n_excluded": res["dropped"], "conf": conf, "n_boot": int(n_boot), "method": "correlation"},
    )


def _correlation_batch(items, measures, n_boot: int, conf: float, seed) -> list:
    """:func:`correlation_indices` of several designs at once: ``items`` are cleaned
    ``(X, y, dropped)``; returns per item a dict (``value``, ``low``, ``high`` (measure,
    factor), ``r2``, ``n``, ``dropped``) or the :class:`SpecError` it raises. Designs with the
    same number of rows share one batched computation of the point values and of the
    bootstrap (each design's resamples are drawn from its own generator seeded with ``seed``,
    exactly as one call would), so the numbers are those of one call per design."""
    out: list = [None] * len(items)
    if n_boot and n_boot < 20:
        err = SpecError("<analysis>", "n_boot", "0 (no intervals) or at least 20 resamples", n_boot)
    else:
        err = None
    by_n: dict[int, list[int]] = {}
    for k, (X, y, _) in enumerate(items):
        n = X.shape[0]
        if n < 3:
            out[k] = SpecError("<analysis>", "y", "at least 3 runs with finite outputs", n)
        elif np.ptp(y) == 0:
            out[k] = SpecError("<analysis>", "y", "an output that varies between runs", float(y[0]))
        elif err is not None:
            out[k] = err
        else:
            by_n.setdefault(n, []).append(k)
    for n, ks in by_n.items():
        d = items[ks[0]][0].shape[1]
        z = np.stack([np.concatenate([items[k][0], items[k][1][:, None]], axis=1) for k in ks])
        point = _all_measures(z, measures)
        boots: dict[str, np.ndarray] = {}
        if n_boot:
            chunk = max(1, int(2e6 // max(1, n * (d + 1))))
            # every design draws the same resample indices (same seed, same n): one draw, all designs
            draws = []
            rng = np.random.default_rng(seed)
            done = 0
            while done < n_boot:
                b = min(chunk, n_boot - done)
                draws.append(rng.integers(0, n, size=(b, n)))
                done += b
            parts: dict[str, list[np.ndarray]] = {m: [] for m in measures}
            for idx in draws:
                zb = z[:, idx].reshape(len(ks) * idx.shape[0], n, d + 1)
                res = _all_measures(zb, measures, ranks=lambda idx=idx: resampled_ranks(z, idx))
                for m in measures:
                    parts[m].append(res[m].reshape(len(ks), idx.shape[0], d))
            boots = {m: np.concatenate(parts[m], axis=1) for m in measures}
        alpha = 1.0 - conf
        for j, k in enumerate(ks):
            value = np.stack([point[m][j] for m in measures])
            low = np.full_like(value, np.nan)
            high = np.full_like(value, np.nan)
            if n_boot:
                for i, m in enumerate(measures):
                    arr = boots[m][j]
                    with np.errstate(invalid="ignore"):
                        good = np.isfinite(arr).sum(axis=0) >= max(10, n_boot // 2)
                        q = np.full((2, d), np.nan)
                        if good.any():
                            q[:, good] = np.nanquantile(arr[:, good], [alpha / 2, 1 - alpha / 2], axis=0)
                    low[i], high[i] = q
            r2 = np.array([point["r2_" + m][j] if m in ("src", "srrc") else np.nan for m in measures])
            out[k] = {"value": value, "low": low, "high": high, "r2": r2, "n": n, "dropped": items[k][2]}
    return out


# ---------------------------------------------------------------------------------------------
# SALib analyzers
# ---------------------------------------------------------------------------------------------


def _problem(d: int, factors) -> dict:
    names = list(factors) if factors is not None else [f"x{j + 1}" for j in range(d)]
    if len(names) != d:
        raise SpecError("<analysis>", "factors", f"{d} factor names", names)
    return {"num_vars": d, "names": names, "bounds": [[0.0, 1.0]] * d}


def _salib_seed(seed) -> int:
    # SALib treats a falsy seed as "use the global RNG": keep it a positive integer
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(1, 2**31 - 1))
    return int(seed) + 1 if seed is not None else 1


def sobol_indices(
    y,
    d: int,
    factors=None,
    *,
    calc_second_order: bool = SALTELLI_SECOND_ORDER_DEFAULT,
    n_boot: int = 200,
    conf: float = 0.95,
    seed: int | np.random.Generator | None = 0,
    run_ids=None,
) -> xr.Dataset:
    """Sobol' first-order ``S1`` and total ``ST`` indices (and ``S2`` with second order).

    ``y`` holds the outputs of the ``saltelli`` design's rows *in run order*. Every row must
    be finite and present (``len(y) = N (2d + 2)``, or ``N (d + 2)`` without second order);
    otherwise :class:`SpecError` names the missing rows. ``*_conf`` are SALib's bootstrap
    half-widths at ``conf``. ``run_ids`` (the run index of each row) makes the missing-row
    message name runs as ``stochveh status`` does.
    """
    from SALib.analyze import sobol as salib_sobol

    y = np.asarray(y, dtype=float).ravel()
    block = 2 * d + 2 if calc_second_order else d + 2
    if d < 1:
        raise SpecError("<analysis>", "d", "at least one factor", d)
    if y.size == 0 or y.size % block:
        raise SpecError(
            "<analysis>",
            "y",
            f"a multiple of {block} outputs (Saltelli blocks of {'2d+2' if calc_second_order else 'd+2'} rows, "
            "calc_second_order must match the design)",
            y.size,
        )
    bad = np.flatnonzero(~np.isfinite(y))
    if bad.size:
        if run_ids is not None:
            ids = [f"r{int(run_ids[i]):06d}" for i in bad[:8]]
            what = f"{bad.size} runs missing or non-finite: {', '.join(ids)}{' ...' if bad.size > 8 else ''} (ids as `stochveh status` prints them)"
        else:
            what = f"{bad.size} missing/non-finite rows (0-based positions in the design), e.g. {bad[:5].tolist()}"
        raise SpecError(
            "<analysis>",
            "y",
            "a complete Saltelli design (Sobol' indices need every run; rerun or resume the failed runs)",
            what,
        )
    if np.ptp(y) == 0:
        raise SpecError("<analysis>", "y", "an output that varies between runs", float(y[0]))
    problem = _problem(d, factors)
    res = salib_sobol.analyze(
        problem, y, calc_second_order=calc_second_order, num_resamples=int(n_boot), conf_level=conf, seed=_salib_seed(seed)
    )
    out = xr.Dataset(
        {
            "S1": ("factor", np.asarray(res["S1"], dtype=float)),
            "S1_conf": ("factor", np.asarray(res["S1_conf"], dtype=float)),
            "ST": ("factor", np.asarray(res["ST"], dtype=float)),
            "ST_conf": ("factor", np.asarray(res["ST_conf"], dtype=float)),
        },
        coords={"factor": problem["names"]},
        attrs={"n_base": y.size // block, "n": int(y.size), "conf": conf, "n_boot": int(n_boot), "method": "sobol", "n_excluded": 0},
    )
    if calc_second_order:
        out["S2"] = (("factor", "factor2"), np.asarray(res["S2"], dtype=float))
        out["S2_conf"] = (("factor", "factor2"), np.asarray(res["S2_conf"], dtype=float))
        out = out.assign_coords(factor2=problem["names"])
    return out


def morris_indices(
    X_unit,
    y,
    factors=None,
    *,
    num_levels: int = MORRIS_LEVELS_DEFAULT,
    n_boot: int = 1000,
    conf: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> xr.Dataset:
    """Morris ``mu``, ``mu_star`` (with bootstrap half-width ``mu_star_conf``) and ``sigma``.

    ``X_unit`` are the ``morris`` design's unit-cube rows in run order (trajectories of
    ``d + 1`` rows), ``y`` the outputs. Trajectories with a non-finite output are dropped and
    counted (``attrs["n_trajectories_dropped"]``). Elementary effects are per Morris grid step
    ``Delta = p / (2 (p - 1))`` in the unit cube (SALib's convention), so factors compare with
    each other on the same scale.
    """
    from SALib.analyze import morris as salib_morris

    X = np.asarray(X_unit, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    if X.ndim != 2 or X.shape[0] != y.size:
        raise SpecError("<analysis>", "X_unit", f"a design with {y.size} rows", X.shape)
    d = X.shape[1]
    traj = d + 1
    if y.size % traj:
        raise SpecError("<analysis>", "y", f"a multiple of d + 1 = {traj} rows (whole Morris trajectories)", y.size)
    ok_traj = np.all(np.isfinite(y).reshape(-1, traj), axis=1) & np.all(np.isfinite(X).reshape(-1, traj, d), axis=(1, 2))
    n_drop = int((~ok_traj).sum())
    if ok_traj.sum() < 2:
        raise SpecError("<analysis>", "y", "at least 2 complete Morris trajectories", int(ok_traj.sum()))
    keep = np.repeat(ok_traj, traj)
    Xk, yk = X[keep], y[keep]
    if np.ptp(yk) == 0:
        raise SpecError("<analysis>", "y", "an output that varies between runs", float(yk[0]))
    problem = _problem(d, factors)
    res = salib_morris.analyze(
        problem, Xk, yk, num_resamples=int(n_boot), conf_level=conf, num_levels=num_levels, seed=_salib_seed(seed)
    )
    return xr.Dataset(
        {
            "mu": ("factor", np.asarray(res["mu"], dtype=float)),
            "mu_star": ("factor", np.asarray(res["mu_star"], dtype=float)),
            "mu_star_conf": ("factor", np.asarray(res["mu_star_conf"], dtype=float)),
            "sigma": ("factor", np.asarray(res["sigma"], dtype=float)),
        },
        coords={"factor": problem["names"]},
        attrs={
            "n": int(keep.sum()),  # runs used: whole trajectories of d + 1 runs
            "n_trajectories": int(ok_traj.sum()),
            "n_trajectories_dropped": n_drop,
            "n_excluded": int((~np.isfinite(y)).sum()),
            "num_levels": num_levels,
            "conf": conf,
            "method": "morris",
        },
    )


# ---------------------------------------------------------------------------------------------
# on a study's store
# ---------------------------------------------------------------------------------------------


def design_options(ds: xr.Dataset) -> dict:
    """The ``[design]`` table options recorded in the store (``attrs["design_options"]``, JSON)."""
    raw = ds.attrs.get("design_options", "{}")
    if isinstance(raw, dict):
        return dict(raw)
    try:
        out = json.loads(raw) if raw else {}
    except (TypeError, ValueError):
        raise SpecError("<dataset>", "attrs.design_options", "a JSON object", raw) from None
    if not isinstance(out, dict):
        raise SpecError("<dataset>", "attrs.design_options", "a JSON object", raw)
    return out


def factor_names(ds: xr.Dataset) -> list[str]:
    if "design" not in ds:
        raise SpecError("<dataset>", "design", "a study store with a (run, factor) 'design' variable", list(ds.data_vars))
    return [str(f) for f in ds["factor"].values]


def _ordered(da: xr.DataArray) -> np.ndarray:
    return np.asarray(da.transpose("run", "factor").values, dtype=float)


def study_output(ds: xr.Dataset, channel: str, metric: str = "peak", time=None) -> tuple[np.ndarray, RunSelection]:
    """Per-run scalar over *all* runs in run order, NaN for excluded runs (failed, pending,
    non-finite, nominal), plus the selection."""
    y, sel = run_metric(ds, channel, metric, time)
    full = np.full(ds.sizes["run"], np.nan)
    pos = {int(r): i for i, r in enumerate(np.asarray(ds["run"].values))}
    for r, v in zip(y["run"].values, y.values):
        full[pos[int(r)]] = v
    return full, sel


def design_rows(ds: xr.Dataset, group: int | str | None = None) -> tuple[np.ndarray, str]:
    """Positions (into the ``run`` dim) of one group's design rows in design order.

    A study with several populations or grid cells holds one copy of the design per group
    (:func:`~stochveh.analysis.reliability.run_groups`); ``group`` is its index or label
    (default: the first). Nominal runs (``sample == -1``) are not design rows and are left
    out; rows are sorted by ``sample`` when the store has it.
    """
    groups = run_groups(ds)
    if group is None:
        label, runs = groups[0]
    elif isinstance(group, int) and not isinstance(group, bool):
        if not 0 <= group < len(groups):
            raise SpecError("<analysis>", "group", f"a group index 0..{len(groups) - 1}", group)
        label, runs = groups[group]
    else:
        found = [g for g in groups if g[0] == group]
        if not found:
            raise SpecError("<analysis>", "group", f"one of {'; '.join(g[0] for g in groups)}", group)
        label, runs = found[0]
    allruns = np.asarray(ds["run"].values)
    pos = np.flatnonzero(np.isin(allruns, runs) & ~nominal_mask(ds))
    if "sample" in ds:
        pos = pos[np.argsort(np.asarray(ds["sample"].values)[pos], kind="stable")]
    return pos, (label if len(groups) > 1 else "")


def design_structure(ds: xr.Dataset) -> str:
    """``"saltelli"``, ``"morris"`` or ``""``: the row structure of the study's design. A
    ``matrix`` design (e.g. a sample matrix imported from SALib) declares it with the option
    ``structure = "saltelli" | "morris"`` in its ``[design]`` table."""
    m = str(ds.attrs.get("design_method", "")).lower()
    if m in ("saltelli", "morris"):
        return m
    if m == "matrix":
        st = str(design_options(ds).get("structure", "")).lower()
        return st if st in ("saltelli", "morris") else ""
    return ""


def default_method(ds: xr.Dataset) -> str:
    """``sobol`` for a Saltelli design, ``morris`` for Morris, ``correlation`` otherwise."""
    return {"saltelli": "sobol", "morris": "morris"}.get(design_structure(ds), "correlation")


def check_method(ds: xr.Dataset, method: str) -> str:
    """The method to use (``auto`` resolved), or a :class:`SpecError` when the design cannot
    support it: Sobol' indices need a Saltelli design, Morris screening a Morris design (on
    other rows their estimators return numbers that mean nothing)."""
    if method == "auto":
        return default_method(ds)
    if method not in ("correlation", "sobol", "morris"):
        raise SpecError("<analysis>", "method", "one of auto, correlation, sobol, morris", method)
    have = design_structure(ds)
    dm = str(ds.attrs.get("design_method", "")) or "unknown"
    if method == "sobol" and have != "saltelli":
        raise SpecError("<analysis>", "method", "a study with a Saltelli design for Sobol' indices ([design] method = \"saltelli\"; "
                        f"this study's design is {dm!r}: use method correlation)", method)
    if method == "morris" and have != "morris":
        raise SpecError("<analysis>", "method", "a study with a Morris design for elementary effects ([design] method = \"morris\"; "
                        f"this study's design is {dm!r}: use method correlation)", method)
    return method


def sensitivity_from_study(
    ds: xr.Dataset,
    channel: str,
    metric: str | None = None,
    *,
    method: str = "auto",
    time=None,
    y=None,
    group: int | str | None = None,
    pool: bool = False,
    measures=CORRELATION_MEASURES,
    n_boot: int | None = None,
    conf: float = 0.95,
    seed: int = 0,
) -> xr.Dataset:
    """Sensitivity indices of a channel's per-run ``metric`` (or of a given per-run ``y`` in run
    order) to the study's design factors.

    ``metric`` defaults to :func:`~stochveh.analysis.reliability.default_metric` (``last``
    for one value per run, else ``peak``). ``method``: ``auto`` (see :func:`default_method`),
    ``correlation``, ``sobol`` (needs a Saltelli design) or ``morris`` (needs a Morris
    design); :func:`check_method` refuses the others.

    **Per group by default.** A study with several populations or grid cells holds one copy of
    the design per group (:func:`~stochveh.analysis.reliability.run_groups`): pooling them
    mixes the conditions' effect into the factors'. With ``group=None`` every group is
    analysed on its own and the result has a ``group`` dimension (labels as coordinate,
    ``n_runs`` per group); ``group=`` (index or label) gives one group; ``pool=True`` pools
    all runs into one analysis (correlation only), labelled ``"pooled over N groups"``. A
    study with a single group gives a result without the ``group`` dimension. The attrs carry
    ``channel``, ``metric``, ``group`` and the run-selection summary ``runs`` *of the runs
    analysed* (e.g. ``"15 runs used, 1 excluded (nominal: 1)"`` for one group).
    """
    from .reliability import default_metric

    names = factor_names(ds)
    metric = metric or default_metric(ds)
    method = check_method(ds, method)
    groups = run_groups(ds)
    if pool and method != "correlation":
        raise SpecError("<analysis>", "pool", "correlation measures (Sobol' and Morris use one group's design structure)", method)
    if pool and group is not None:
        raise SpecError("<analysis>", "group", "either a group or pool, not both", group)
    if y is None:
        yv, _ = study_output(ds, channel, metric, time)
    else:
        yv = np.asarray(y, dtype=float).ravel().copy()
        if yv.size != ds.sizes["run"]:
            raise SpecError("<analysis>", "y", f"{ds.sizes['run']} values in run order", yv.size)
        if "status" in ds:
            yv[status_text(ds) != "done"] = np.nan
        yv[nominal_mask(ds)] = np.nan
    kw = dict(method=method, measures=measures, n_boot=n_boot, conf=conf, seed=seed)
    if pool or len(groups) == 1:
        runs = np.asarray(ds["run"].values)
        pos = np.arange(runs.size) if method == "correlation" else design_rows(ds, 0)[0]
        res = _analyse_rows(ds, names, yv, pos, **kw)
        label = f"pooled over {len(groups)} groups" if pool and len(groups) > 1 else ""
        res.attrs.update({"channel": channel, "metric": metric, "group": label,
                          "runs": _summary(ds, channel, metric, time, y, runs)})
        return res
    if group is not None:
        pos, label = design_rows(ds, group)
        res = _analyse_rows(ds, names, yv, pos, **kw)
        gruns = dict(groups)[label]
        res.attrs.update({"channel": channel, "metric": metric, "group": label,
                          "runs": _summary(ds, channel, metric, time, y, gruns)})
        return res
    if method == "correlation":  # every group in one batched computation (the same numbers as one call per group)
        return _correlation_by_group(ds, channel, metric, time, y, names, yv, groups, measures,
                                     500 if n_boot is None else n_boot, conf, seed)
    parts, summaries = [], []
    for i, (label, gruns) in enumerate(groups):
        pos, _ = design_rows(ds, i)
        r = _analyse_rows(ds, names, yv, pos, **kw)
        r["n_runs"] = ((), int(r.attrs["n"]))
        parts.append(r)
        summaries.append(f"{label}: {_summary(ds, channel, metric, time, y, gruns)}")
    out = xr.concat(parts, dim=xr.DataArray([g[0] for g in groups], dims="group", name="group"),
                    data_vars="all", coords="minimal", combine_attrs="drop_conflicts")
    out.attrs.update({"channel": channel, "metric": metric, "group": "per group", "method": method,
                      "runs": "; ".join(summaries), "n_groups": len(groups)})
    return out


def _correlation_by_group(ds, channel, metric, time, y, names, yv, groups, measures, n_boot, conf, seed) -> xr.Dataset:
    """The per-group result of :func:`sensitivity_from_study` for the correlation measures: the
    Dataset that concatenating one :func:`correlation_indices` per group gives, computed at once."""
    _check_correlation_args(measures, conf)
    X = _ordered(ds["design"])
    nom = nominal_mask(ds)
    items = []
    for i in range(len(groups)):
        pos, _ = design_rows(ds, i)
        pos = pos[~nom[pos]]
        Xc, yc, _, dropped = _clean_xy(X[pos], yv[pos], names)
        items.append((Xc, yc, dropped))
    res = _correlation_batch(items, measures, n_boot, conf, seed)
    for r in res:
        if isinstance(r, SpecError):
            raise r
    attrs = {"n": res[0]["n"], "n_excluded": res[0]["dropped"], "conf": conf, "n_boot": int(n_boot), "method": "correlation"}
    for key, field in (("n", "n"), ("n_excluded", "dropped")):  # combine_attrs="drop_conflicts"
        if any(r[field] != res[0][field] for r in res):
            del attrs[key]
    labels = [g[0] for g in groups]
    out = xr.Dataset(
        {
            "value": (("group", "measure", "factor"), np.stack([r["value"] for r in res])),
            "low": (("group", "measure", "factor"), np.stack([r["low"] for r in res])),
            "high": (("group", "measure", "factor"), np.stack([r["high"] for r in res])),
            "r2": (("group", "measure"), np.stack([r["r2"] for r in res])),
            "n_runs": ("group", np.array([int(r["n"]) for r in res], dtype=np.int64)),
        },
        coords={"group": np.asarray(labels), "measure": np.asarray(list(measures)), "factor": np.asarray(names)},
        attrs=attrs,
    )
    summaries = [f"{label}: {_summary(ds, channel, metric, time, y, gruns)}" for label, gruns in groups]
    out.attrs.update({"channel": channel, "metric": metric, "group": "per group", "method": "correlation",
                      "runs": "; ".join(summaries), "n_groups": len(groups)})
    return out


def _summary(ds, channel, metric, time, y, runs) -> str:
    if y is not None:
        return f"{int(runs.size)} runs given"
    from .reliability import valid_runs

    return valid_runs(ds, channel, runs_subset=runs).summary()


def _analyse_rows(ds, names, yv, pos, *, method, measures, n_boot, conf, seed) -> xr.Dataset:
    """One analysis on the rows ``pos`` (positions into ``run``; design order for Sobol'/Morris)."""
    opts = design_options(ds)
    if method == "correlation":
        X = _ordered(ds["design"])
        pos = pos[~nominal_mask(ds)[pos]]
        return correlation_indices(X[pos], yv[pos], names, measures=measures, n_boot=500 if n_boot is None else n_boot,
                                   conf=conf, seed=seed)
    if method == "sobol":
        return sobol_indices(
            yv[pos], len(names), names,
            calc_second_order=bool(opts.get("calc_second_order", SALTELLI_SECOND_ORDER_DEFAULT)),
            n_boot=200 if n_boot is None else n_boot, conf=conf, seed=seed,
            run_ids=np.asarray(ds["run"].values)[pos],
        )
    if "unit_design" not in ds:
        raise SpecError("<dataset>", "unit_design", "the unit-cube design rows (needed by the Morris analyzer)", list(ds.data_vars))
    return morris_indices(
        _ordered(ds["unit_design"])[pos], yv[pos], names,
        num_levels=int(opts.get("num_levels", MORRIS_LEVELS_DEFAULT)),
        n_boot=1000 if n_boot is None else n_boot, conf=conf, seed=seed,
    )


def time_resolved_sensitivity(
    ds: xr.Dataset,
    channel: str,
    *,
    window: float | None = None,
    n_windows: int = 20,
    metric: str = "rms",
    method: str = "auto",
    index: str | None = None,
    group: int | str | None = None,
    seed: int = 0,
) -> xr.DataArray:
    """Sensitivity index of ``metric`` over consecutive time windows of ``channel``.

    Windows are ``window`` seconds long (or ``n_windows`` equal windows). ``index`` picks what
    is mapped: a correlation measure (default ``srrc``) for correlation designs, ``S1``/``ST``
    (default ``ST``) for Saltelli, ``mu_star`` for Morris. Returns a DataArray over
    (``factor``, ``time``) where ``time`` is the window centre, with ``window_start`` and
    ``window_end`` coords; no bootstrap (use :func:`sensitivity_from_study` on a window for
    intervals). Windows in which the output does not vary give NaN.
    """
    method = check_method(ds, method)
    index = index or {"correlation": "srrc", "sobol": "ST", "morris": "mu_star"}.get(method)
    if method == "correlation" and index not in CORRELATION_MEASURES:
        raise SpecError("<analysis>", "index", f"one of {', '.join(CORRELATION_MEASURES)}", index)
    if method == "sobol" and index not in ("S1", "ST"):
        raise SpecError("<analysis>", "index", "S1 or ST", index)
    if method == "morris" and index not in ("mu_star", "mu", "sigma"):
        raise SpecError("<analysis>", "index", "mu_star, mu or sigma", index)
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size < 2:
        raise SpecError("<dataset>", "time", "a channel with more than one time sample", t.size)
    from .digest import window_edges

    edges = window_edges(t, window, n_windows)  # the windows the runs' digests hold
    names = factor_names(ds)
    groups = run_groups(ds)
    per_group = group is None and len(groups) > 1
    gsel = list(range(len(groups))) if per_group else [group]
    vals = np.full((len(gsel), len(names), edges.size - 1), np.nan)
    sel = None
    if method == "correlation":  # every window and group at once: the numbers of one call per window and group
        sel = _time_resolved_correlation(ds, channel, metric, edges, gsel, names, index, seed, vals)
    if method != "correlation":  # every window's per-run output at once (from the runs' digests in a report)
        yw, sel = _window_outputs(ds, channel, metric, edges)
    for w in range(edges.size - 1 if method != "correlation" else 0):
        yv = yw[w]
        for gi, g in enumerate(gsel):
            try:
                if method == "correlation":
                    r = sensitivity_from_study(ds, channel, metric, method="correlation", y=yv, group=g, measures=(index,),
                                               n_boot=0, seed=seed)
                    vals[gi, :, w] = r["value"].sel(measure=index).values
                else:
                    r = sensitivity_from_study(ds, channel, metric, method=method, y=yv, group=g, n_boot=20, seed=seed)
                    vals[gi, :, w] = r[index].values
            except SpecError as exc:
                if "varies" not in exc.expected:
                    raise
    coords = {"factor": names, "time": 0.5 * (edges[1:] + edges[:-1]), "window_start": ("time", edges[:-1]),
              "window_end": ("time", edges[1:])}
    attrs = {"channel": channel, "metric": metric, "method": method, "index": index, "runs": sel.summary() if sel else ""}
    if per_group:
        return xr.DataArray(vals, dims=("group", "factor", "time"), coords={"group": [g[0] for g in groups], **coords},
                            name=f"{index}", attrs=attrs)
    if len(groups) > 1:
        attrs["group"] = design_rows(ds, group)[1]
    return xr.DataArray(vals[0], dims=("factor", "time"), coords=coords, name=f"{index}", attrs=attrs)


def _window_outputs(ds, channel, metric, edges) -> tuple[np.ndarray, RunSelection]:
    """``study_output(ds, channel, metric, window)`` of every window of ``edges`` (the last one
    closed): an array (window, run), NaN for excluded runs, and the run selection. The same
    reductions as :func:`~stochveh.analysis.reliability.run_metric` on the same rows."""
    from .reliability import reduce_time, valid_runs

    from .digest import METRICS, window_samples
    from .reliability import memo_get

    sel = valid_runs(ds, channel)
    da = ds[channel]
    if [d for d in da.dims if d not in ("run", "time")]:
        raise SpecError("<dataset>", channel, "a channel with dims (run, time)", list(da.dims))
    allruns = np.asarray(ds["run"].values)
    pos = np.flatnonzero(np.isin(allruns, sel.used))
    wins = window_samples(np.asarray(ds["time"].values), edges)
    out = np.full((edges.size - 1, allruns.size), np.nan)
    table = memo_get(ds, ("windows", channel, tuple(float(e) for e in edges)), channel)  # the runs' digests
    if table is not None and metric in METRICS:
        out[:, pos] = table[pos, :, METRICS.index(metric)].T
        return out, sel
    vals = np.asarray(da.transpose("run", "time").values)
    for w, win in enumerate(wins):
        arr = np.asarray(vals[:, win][pos], dtype=float)
        out[w, pos] = reduce_time(arr, metric, axis=1) if arr.size else np.zeros(0)
    return out, sel


def _time_resolved_correlation(ds, channel, metric, edges, gsel, names, index, seed, vals) -> RunSelection:
    """Fill ``vals`` (group, factor, window) with the correlation ``index`` of each window's
    output for the groups ``gsel`` (indices, or [None] for the whole study) -- what
    :func:`sensitivity_from_study` gives per window and group with ``n_boot=0``, computed in one
    batch. A window whose output does not vary stays NaN."""
    yw, sel = _window_outputs(ds, channel, metric, edges)
    if "status" in ds:
        yw[:, status_text(ds) != "done"] = np.nan
    nom = nominal_mask(ds)
    yw[:, nom] = np.nan
    X = _ordered(ds["design"])
    groups = run_groups(ds)
    rows = []
    for g in gsel:
        if g is None and len(groups) == 1:
            pos = np.arange(ds.sizes["run"])
        else:
            pos, _ = design_rows(ds, g)
        rows.append(pos[~nom[pos]])
    items, where = [], []
    for w in range(edges.size - 1):
        for gi, pos in enumerate(rows):
            Xc, yc, _, dropped = _clean_xy(X[pos], yw[w, pos], names)
            items.append((Xc, yc, dropped))
            where.append((gi, w))
    for (gi, w), r in zip(where, _correlation_batch(items, (index,), 0, 0.95, seed)):
        if isinstance(r, SpecError):
            if "varies" not in r.expected:
                raise r
            continue
        vals[gi, :, w] = r["value"][0]
    return sel


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def plot_tornado(res: xr.Dataset, measure: str = "srrc", ax=None):
    """Horizontal bars of one correlation measure per factor, largest |value| on top, with the
    bootstrap interval as error bars."""
    from .reliability import label_margin

    fig, ax = new_axes(ax, (6.5, 1.9 + 0.35 * res.sizes["factor"]), left=label_margin(text_array(res["factor"].values), 10), top=0.75)
    v = res["value"].sel(measure=measure).values
    lo = res["low"].sel(measure=measure).values
    hi = res["high"].sel(measure=measure).values
    names = text_array(res["factor"].values)
    order = np.argsort(np.nan_to_num(np.abs(v), nan=-1.0))
    pos = np.arange(order.size)
    vv = v[order]
    err = np.vstack([np.nan_to_num(vv - lo[order]), np.nan_to_num(hi[order] - vv)])
    colors = ["C3" if x < 0 else "C0" for x in np.nan_to_num(vv)]
    ax.barh(pos, np.nan_to_num(vv), color=colors, alpha=0.8)
    if np.isfinite(lo).any():
        ax.errorbar(np.nan_to_num(vv), pos, xerr=np.maximum(err, 0), fmt="none", ecolor="k", capsize=3, lw=1)
    ax.set_yticks(pos, names[order])
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlim(-1.05, 1.05)
    ax.set_xlabel(measure.upper())
    r2 = float(res["r2"].sel(measure=measure)) if "r2" in res else float("nan")
    extra = f", R² = {r2:.2f}" if np.isfinite(r2) else ""
    import textwrap

    head = f"{measure.upper()} of {res.attrs.get('channel', 'y')} {res.attrs.get('metric', '')}"
    ax.set_title("\n".join(textwrap.wrap(head, 70)) + f"\n(n = {res.attrs.get('n', '?')}{extra})", fontsize=9)
    return ax


def _wrapped(text: str, width: int = 100) -> str:
    import textwrap

    return "<br>".join(textwrap.wrap(text, width)) or text


def _spec(data: list[dict], layout: dict, title: str, height: int = 420) -> dict:
    """:func:`stochveh.figspec.figure` with the title (one or more lines: a group's label is
    long) at the top of the figure and a top margin that holds all its lines."""
    from .. import figspec as fs

    lines = title.count("<br>") + 1
    top = 32 + 18 * lines
    spec = fs.figure(data, layout, title=title, height=height + 18 * (lines - 1))
    lay = spec["layout"]
    lay["margin"] = {**lay["margin"], "t": top}
    lay["title"].update({"yref": "container", "y": 1.0 - 14.0 / lay["height"], "yanchor": "top"})
    return spec


def _bar_errors(v, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Distances from each value down to ``lo`` and up to ``hi`` (0 where undefined)."""
    return np.maximum(np.nan_to_num(v - lo), 0.0), np.maximum(np.nan_to_num(hi - v), 0.0)


def spec_tornado(res: xr.Dataset, measure: str = "srrc") -> dict:
    """:func:`plot_tornado` as a plotly.js spec (:mod:`stochveh.figspec`): the same bars (largest
    |value| on top, negative red, positive blue), the bootstrap interval as error bars, the same
    title; hovering a bar gives the value and its interval ("undefined" where the measure is)."""
    from .. import figspec as fs

    v = np.asarray(res["value"].sel(measure=measure).values, dtype=float)
    lo = np.asarray(res["low"].sel(measure=measure).values, dtype=float)
    hi = np.asarray(res["high"].sel(measure=measure).values, dtype=float)
    names = text_array(res["factor"].values)
    order = np.argsort(np.nan_to_num(np.abs(v), nan=-1.0))  # ascending: plotly draws the first category at the bottom
    vv, lo_o, hi_o = v[order], lo[order], hi[order]
    colors = [fs.color(3) if x < 0 else fs.color(0) for x in np.nan_to_num(vv)]
    text = [("undefined" if not np.isfinite(a) else f"{a:.3f}" + (f" [{b:.2f}, {c:.2f}]" if np.isfinite(b) else ""))
            for a, b, c in zip(vv, lo_o, hi_o)]
    bar = {"type": "bar", "orientation": "h", "x": fs.arr(vv), "y": [fs.esc(n) for n in names[order]], "name": measure.upper(),
           "showlegend": False, "marker": {"color": colors, "opacity": 0.8}, "customdata": text,
           "hovertemplate": "%{y}: %{customdata}<extra></extra>"}
    if np.isfinite(lo).any():
        minus, plus = _bar_errors(vv, lo_o, hi_o)
        bar["error_x"] = {"type": "data", "symmetric": False, "array": fs.arr(plus), "arrayminus": fs.arr(minus),
                          "color": "#000000", "thickness": 1, "width": 3}
    r2 = float(res["r2"].sel(measure=measure)) if "r2" in res else float("nan")
    extra = f", R² = {r2:.2f}" if np.isfinite(r2) else ""
    head = f"{measure.upper()} of {fs.esc(res.attrs.get('channel', 'y'))} {res.attrs.get('metric', '')}"
    layout = {"xaxis": {"title": {"text": measure.upper()}, "range": [-1.05, 1.05], "zeroline": True, "zerolinecolor": "#000000",
                        "zerolinewidth": 1},
              "yaxis": {"title": {"text": "factor"}, "type": "category", "automargin": True}}
    return _spec([bar], layout, _wrapped(head) + f"<br>(n = {res.attrs.get('n', '?')}{extra})", height=int(150 + 32 * res.sizes["factor"]))


def plot_sobol_bars(res: xr.Dataset, ax=None):
    """Grouped bars of ``S1`` and ``ST`` per factor with their confidence half-widths."""
    names = text_array(res["factor"].values)
    fig, ax = new_axes(ax, (6.0, 4.0), bottom=0.5 + (0.07 * max(len(n) for n in names) if names.size > 4 else 0.0))
    pos = np.arange(names.size)
    w = 0.38
    ax.bar(pos - w / 2, res["S1"].values, w, yerr=res["S1_conf"].values, capsize=3, label="S1 (first order)")
    ax.bar(pos + w / 2, res["ST"].values, w, yerr=res["ST_conf"].values, capsize=3, label="ST (total)")
    ax.set_xticks(pos, names, rotation=30 if names.size > 4 else 0, ha="right" if names.size > 4 else "center")
    ax.set_ylabel("Sobol' index")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.legend(fontsize=8)
    ax.set_title(f"Sobol' indices of {res.attrs.get('channel', 'y')} {res.attrs.get('metric', '')} (N = {res.attrs.get('n_base', '?')})", fontsize=9)
    return ax


def spec_sobol_bars(res: xr.Dataset) -> dict:
    """:func:`plot_sobol_bars` as a plotly.js spec: grouped S1 / ST bars per factor with their
    confidence half-widths as error bars."""
    from .. import figspec as fs

    names = [fs.esc(n) for n in text_array(res["factor"].values)]
    data = []
    for k, (var, name) in enumerate((("S1", "S1 (first order)"), ("ST", "ST (total)"))):
        val = np.asarray(res[var].values, dtype=float)
        conf = np.nan_to_num(np.asarray(res[f"{var}_conf"].values, dtype=float))
        data.append({"type": "bar", "x": names, "y": fs.arr(val), "name": name, "marker": {"color": fs.color(k)},
                     "error_y": {"type": "data", "array": fs.arr(np.abs(conf)), "color": "#000000", "thickness": 1, "width": 3},
                     "hovertemplate": f"{var}" + " %{x}: %{y:.3f}<extra></extra>"})
    layout = {"barmode": "group",
              "xaxis": {"title": {"text": "factor"}, "type": "category", "tickangle": -30 if len(names) > 4 else 0, "automargin": True},
              "yaxis": {"title": {"text": "Sobol' index [-]"}, "zeroline": True, "zerolinecolor": "#000000", "zerolinewidth": 1}}
    head = f"Sobol' indices of {fs.esc(res.attrs.get('channel', 'y'))} {res.attrs.get('metric', '')}"
    tail = f"(N = {res.attrs.get('n_base', '?')})"
    return _spec(data, layout, f"{head} {tail}" if len(head) + len(tail) < 100 else f"{_wrapped(head)}<br>{tail}")


def morris_label(name: str, unit: str) -> str:
    """Axis label of a Morris measure: an elementary effect is a change of the output per unit
    step of the (unit-cube) factor, so it carries the output's unit."""
    return f"{name} [{unit}]" if unit and unit != "1" else name


def plot_morris(res: xr.Dataset, ax=None):
    """Morris ``mu*`` against ``sigma`` with the ``mu*`` interval; labels per factor."""
    fig, ax = new_axes(ax, (6.0, 4.0))
    ms, sg, cf = res["mu_star"].values, res["sigma"].values, res["mu_star_conf"].values
    ax.errorbar(ms, sg, xerr=cf, fmt="o", capsize=3)
    for name, a, b in zip(text_array(res["factor"].values), ms, sg):
        ax.annotate(name, (a, b), textcoords="offset points", xytext=(4, 4), fontsize=8)
    hi = float(np.nanmax(np.concatenate([ms + cf, sg]))) if ms.size else 1.0
    ax.plot([0, hi], [0, hi], "k:", lw=0.8, label="sigma = mu*")
    unit = str(res.attrs.get("units", ""))
    ax.set_xlabel(morris_label("mu* (mean |elementary effect|)", unit))
    ax.set_ylabel(morris_label("sigma", unit))
    ax.legend(fontsize=8)
    ax.set_title(f"Morris screening of {res.attrs.get('channel', 'y')} {res.attrs.get('metric', '')}", fontsize=9)
    return ax


def spec_morris(res: xr.Dataset) -> dict:
    """:func:`plot_morris` as a plotly.js spec: ``mu*`` against ``sigma`` per factor (labelled),
    the ``mu*`` interval as error bars and the line ``sigma = mu*``."""
    from .. import figspec as fs

    ms, sg, cf = (np.asarray(res[k].values, dtype=float) for k in ("mu_star", "sigma", "mu_star_conf"))
    names = [fs.esc(n) for n in text_array(res["factor"].values)]
    unit = str(res.attrs.get("units", ""))
    data = [{"type": "scatter", "mode": "markers+text", "x": fs.arr(ms), "y": fs.arr(sg), "text": names,
             "textposition": "top right", "name": "factors", "showlegend": False, "marker": {"color": fs.color(0), "size": 7},
             "error_x": {"type": "data", "array": fs.arr(np.abs(np.nan_to_num(cf))), "color": fs.color(0), "thickness": 1, "width": 3},
             "hovertemplate": "%{text}: mu* %{x:.4g}, sigma %{y:.4g}<extra></extra>"}]
    hi = float(np.nanmax(np.concatenate([ms + cf, sg]))) if ms.size else 1.0
    data.append({"type": "scatter", "mode": "lines", "x": [0.0, hi], "y": [0.0, hi], "name": "sigma = mu*",
                 "line": {"color": "#000000", "width": 0.8, "dash": "dot"}, "hoverinfo": "skip"})
    layout = {"xaxis": {"title": {"text": morris_label("mu* (mean |elementary effect|)", unit)}, "rangemode": "tozero"},
              "yaxis": {"title": {"text": morris_label("sigma", unit)}, "rangemode": "tozero"}}
    return _spec(data, layout, _wrapped(f"Morris screening of {fs.esc(res.attrs.get('channel', 'y'))} {res.attrs.get('metric', '')}"))


def plot_sensitivity_heatmap(da: xr.DataArray, ax=None):
    """Heat map of a time-resolved index (factors x time windows)."""
    from .reliability import label_margin

    fig, ax = new_axes(ax, (7.5, 1.5 + 0.4 * da.sizes["factor"]), left=label_margin(text_array(da["factor"].values), 10),
                       right=0.2, bottom=0.55, top=0.45)
    vals = np.asarray(da.values, dtype=float)
    edges = np.append(da["window_start"].values, da["window_end"].values[-1])
    signed = da.attrs.get("index") in SIGNED
    if signed:
        mesh = ax.pcolormesh(edges, np.arange(vals.shape[0] + 1), vals, cmap="RdBu_r", vmin=-1, vmax=1, shading="flat")
    else:
        top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0
        mesh = ax.pcolormesh(edges, np.arange(vals.shape[0] + 1), vals, cmap="viridis", vmin=0, vmax=max(top, 1e-12), shading="flat")
    fig.colorbar(mesh, ax=ax, label=str(da.attrs.get("index", "")))
    ax.set_yticks(np.arange(vals.shape[0]) + 0.5, text_array(da["factor"].values))
    ax.set_xlabel("time [s]")
    ax.set_title(f"Time-resolved {da.attrs.get('index', '')} of {da.attrs.get('channel', '')} window {da.attrs.get('metric', '')}", fontsize=9)
    return ax


#: matplotlib's ``RdBu_r`` (ColorBrewer RdBu, 11 classes, reversed: blue negative, red positive)
RDBU_R = ["#053061", "#2166ac", "#4393c3", "#92c5de", "#d1e5f0", "#f7f7f7", "#fddbc7", "#f4a582", "#d6604d", "#b2182b", "#67001f"]


def spec_sensitivity_heatmap(da: xr.DataArray) -> dict:
    """:func:`plot_sensitivity_heatmap` as a plotly.js spec: a heatmap of the index per factor
    (rows) and time window (cells spanning each window's start to end), the same colour scales
    (signed measures on [-1, 1] blue-white-red, others from 0, viridis)."""
    from .. import figspec as fs

    vals = np.asarray(da.values, dtype=float)
    edges = np.append(da["window_start"].values, da["window_end"].values[-1]).astype(float)
    index = str(da.attrs.get("index", ""))
    if index in SIGNED:
        scale = {"colorscale": [[k / (len(RDBU_R) - 1), c] for k, c in enumerate(RDBU_R)], "zmin": -1.0, "zmax": 1.0}
    else:
        top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0
        scale = {"colorscale": "Viridis", "zmin": 0.0, "zmax": max(top, 1e-12)}
    names = [fs.esc(n) for n in text_array(da["factor"].values)]
    trace = {"type": "heatmap", "z": fs.arr(vals), "x": fs.arr(edges), "y": names, "name": index, **scale,
             "colorbar": {"title": {"text": index, "side": "right"}},
             "hovertemplate": "%{y}, window at t ≈ %{x:.3g} s: " + index + " %{z:.3f}<extra></extra>"}
    layout = {"xaxis": {"title": {"text": "time [s]"}, "showgrid": False},
              "yaxis": {"title": {"text": "factor"}, "type": "category", "automargin": True, "showgrid": False}}
    title = f"Time-resolved {index} of {fs.esc(da.attrs.get('channel', ''))} window {da.attrs.get('metric', '')}"
    return _spec([trace], layout, _wrapped(title), height=int(170 + 36 * da.sizes["factor"]))
