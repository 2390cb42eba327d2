"""Two studies side by side (e.g. original vs degraded vehicle, thesis §6.4.3-6.4.4).

For each channel the two ensembles are compared through a per-run scalar (``peak`` by
default): sample statistics, the relative change of the mean, and two two-sample tests of
"the same distribution":

* Kolmogorov-Smirnov, ``D = sup |F_A(y) - F_B(y)|`` (sensitive to any difference in shape or
  location; exact p-value for small samples, ``scipy.stats.ks_2samp``);
* Mann-Whitney U (two-sided; a shift in location, i.e. ``P(Y_A > Y_B) != 1/2``).

Both assume independent runs within each study (Monte Carlo or LHS designs; structured
Saltelli/Morris rows are not samples of the input distribution). With many channels some
p-values fall below 0.05 by chance: read them with a multiple-comparison correction (e.g.
Bonferroni: multiply by the number of channels). Fatigue damage of channels with a time
history is compared through the ratio of mean damages ``D_B / D_A`` (the same S-N curve and
transfer for both) and of median damage-equivalent loads. Runs that failed or are not finite
are excluded per study and counted; the nominal runs are left out of the distributions.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from ..errors import SpecError
from .fatigue import GENERIC_STEEL, SNCurve, fatigue_ensemble
from .reliability import channel_names, default_metric, finite_values, new_axes, run_groups, run_metric


def two_sample_tests(a, b) -> dict[str, float]:
    """KS and Mann-Whitney statistics and two-sided p-values of two samples (NaN dropped)."""
    a, _ = finite_values(a)
    b, _ = finite_values(b)
    if a.size < 1 or b.size < 1:
        raise SpecError("<analysis>", "samples", "at least one finite value in each sample", (a.size, b.size))
    if np.ptp(np.concatenate([a, b])) == 0:
        return {"ks_stat": 0.0, "ks_p": 1.0, "mw_stat": 0.5 * a.size * b.size, "mw_p": 1.0}
    ks = ks_two_sample(a, b)
    mw = mann_whitney(a, b)
    return {"ks_stat": ks[0], "ks_p": ks[1], "mw_stat": mw[0], "mw_p": mw[1]}


#: largest n_a * n_b for which :func:`ks_two_sample` counts lattice paths itself
KS_EXACT_CELLS = 40_000


def ks_two_sample(a, b) -> tuple[float, float]:
    """Two-sided two-sample Kolmogorov-Smirnov ``(D, p)``, exact, as ``scipy.stats.ks_2samp``
    (method ``auto``) gives it for these sizes.

    ``D = max_y |F_a(y) - F_b(y)|`` over the pooled sample, rounded to the lattice of the
    ranks: with ``g = gcd(n_a, n_b)``, ``L = n_a n_b / g`` and ``h = round(D L)``, ``D = h / L``.
    Under the null hypothesis every ordering of the pooled sample is equally likely, i.e. every
    monotone lattice path from (0, 0) to (n_a, n_b) (i values of a and j of b below y) among the
    ``C(n_a + n_b, n_a)``; the path stays inside the band ``|i n_b - j n_a| < h g`` exactly
    when its largest ``|F_a - F_b|`` is below ``D``. So ``p = P(D' >= D) = 1 - inside / C``,
    counted with integers (no rounding until the one division; Hodges 1958 for the
    lattice-path form). Larger samples (``n_a n_b >`` :data:`KS_EXACT_CELLS`) are left to scipy."""
    a = np.sort(np.asarray(a, dtype=float))
    b = np.sort(np.asarray(b, dtype=float))
    n1, n2 = a.size, b.size
    if n1 * n2 > KS_EXACT_CELLS:
        from scipy import stats

        res = stats.ks_2samp(a, b)
        return float(res.statistic), float(res.pvalue)
    pooled = np.concatenate([a, b])
    diff = np.searchsorted(a, pooled, side="right") / n1 - np.searchsorted(b, pooled, side="right") / n2
    d = max(float(np.clip(-np.min(diff), 0, 1)), float(np.max(diff)))
    g = math.gcd(n1, n2)
    lcm = (n1 // g) * n2
    h = int(np.round(d * lcm))
    d = h * 1.0 / lcm
    if h == 0:
        return d, 1.0
    band = h * g
    row = [1 if j * n1 < band else 0 for j in range(n2 + 1)]  # i = 0: |0 - j n_a| < band, then blocked
    for j in range(1, n2 + 1):
        row[j] = row[j - 1] if row[j] else 0
    for i in range(1, n1 + 1):
        new = [0] * (n2 + 1)
        for j in range(n2 + 1):
            if abs(i * n2 - j * n1) < band:
                new[j] = row[j] + (new[j - 1] if j else 0)
        row = new
    total = math.comb(n1 + n2, n1)
    p = (total - row[n2]) / total
    return d, min(max(p, 0.0), 1.0)


def mann_whitney(a, b) -> tuple[float, float]:
    """Two-sided Mann-Whitney ``(U_a, p)`` as ``scipy.stats.mannwhitneyu`` (method ``auto``,
    continuity correction) gives it: ``U_a = R_a - n_a (n_a + 1) / 2`` from the average ranks
    of the pooled sample; for samples of more than 8 values each, or with ties, the normal
    approximation with the tie correction, ``z = (max(U_a, U_b) - n_a n_b / 2 - 1/2) / s``,
    ``s^2 = n_a n_b / 12 ((n + 1) - sum(t^3 - t) / (n (n - 1)))`` and ``p = 2 Phi(-z)``
    (clipped to 1). Small samples without ties (scipy's exact distribution) are left to scipy."""
    from scipy.special import ndtr

    from .sensitivity import average_ranks

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n1, n2 = a.size, b.size
    xy = np.concatenate([a, b])
    t = np.unique(xy, return_counts=True)[1].astype(float)
    if not (n1 > 8 and n2 > 8) and not np.any(t > 1):
        from scipy import stats

        res = stats.mannwhitneyu(a, b, alternative="two-sided")
        return float(res.statistic), float(res.pvalue)
    ranks = average_ranks(xy, axis=-1)
    u1 = np.sum(ranks[:n1]) - n1 * (n1 + 1) / 2
    u = np.maximum(u1, n1 * n2 - u1)
    n = n1 + n2
    s = np.sqrt(n1 * n2 / 12 * ((n + 1) - np.sum(t**3 - t) / (n * (n - 1))))
    z = (u - n1 * n2 / 2 - 0.5) / s
    p = np.clip(ndtr(-z) * 2, 0.0, 1.0)
    return float(u1), float(p)


def compare_studies(
    ds_a: xr.Dataset,
    ds_b: xr.Dataset,
    channels=None,
    *,
    metric: str | None = None,
    fatigue: bool = True,
    sn: SNCurve = GENERIC_STEEL,
    transfer: float | dict = 1.0,
    runs_a=None,
    runs_b=None,
) -> xr.Dataset:
    """Per-channel comparison table of study B against study A (module docstring).

    ``runs_a`` / ``runs_b`` (run values) restrict A and B to those runs -- the same result as
    comparing ``ds_a.sel(run=runs_a)`` with ``ds_b.sel(run=runs_b)``, without copying the runs
    out (two populations of one study: pass the study as both).

    ``channels`` defaults to the channels both studies have. ``transfer`` is a load-to-stress
    factor (or callable) for every channel, or a dict by channel name. Returns a Dataset over
    ``channel`` with ``n_a``/``n_b``, ``excluded_a``/``excluded_b``, ``mean_*``, ``median_*``,
    ``std_*``, ``rel_change_mean``, ``ks_stat``, ``ks_p``, ``mw_stat``, ``mw_p`` and, when
    ``fatigue`` and the channel has a history, ``damage_mean_*``, ``damage_ratio``,
    ``del_median_*``, ``del_ratio``.
    """
    common = [c for c in channel_names(ds_a) if c in set(channel_names(ds_b))]
    names = list(channels) if channels is not None else common
    for c in names:
        if c not in common:
            raise SpecError("<analysis>", "channels", f"channels present in both studies ({', '.join(common)})", c)
    if not names:
        raise SpecError("<analysis>", "channels", "at least one channel common to both studies", [])
    metric = metric or default_metric(ds_a)
    cols: dict[str, list[float]] = {}

    def put(k, v):
        cols.setdefault(k, []).append(float(v))

    for c in names:
        ya, sa = run_metric(ds_a, c, metric, runs_subset=runs_a)
        yb, sb = run_metric(ds_b, c, metric, runs_subset=runs_b)
        a, b = ya.values, yb.values
        put("n_a", a.size)
        put("n_b", b.size)
        put("excluded_a", sa.n_excluded)
        put("excluded_b", sb.n_excluded)
        for tag, v in (("a", a), ("b", b)):
            put(f"mean_{tag}", v.mean() if v.size else np.nan)
            put(f"median_{tag}", np.median(v) if v.size else np.nan)
            put(f"std_{tag}", v.std(ddof=1) if v.size > 1 else np.nan)
        ma, mb = cols["mean_a"][-1], cols["mean_b"][-1]
        put("rel_change_mean", (mb - ma) / abs(ma) if ma not in (0.0,) and np.isfinite(ma) else np.nan)
        if a.size and b.size:
            for k, v in two_sample_tests(a, b).items():
                put(k, v)
        else:
            for k in ("ks_stat", "ks_p", "mw_stat", "mw_p"):
                put(k, np.nan)
        has_history = ds_a.sizes.get("time", 1) > 2 and ds_b.sizes.get("time", 1) > 2
        if fatigue and has_history and a.size and b.size:
            tr = transfer.get(c, 1.0) if isinstance(transfer, dict) else transfer
            fa = fatigue_ensemble(ds_a, c, sn, tr, runs_subset=runs_a)
            fb = fatigue_ensemble(ds_b, c, sn, tr, runs_subset=runs_b)
            da, db = float(fa["damage"].mean()), float(fb["damage"].mean())
            la, lb = float(fa["del"].median()), float(fb["del"].median())
            put("damage_mean_a", da)
            put("damage_mean_b", db)
            put("damage_ratio", db / da if da > 0 else np.nan)
            put("del_median_a", la)
            put("del_median_b", lb)
            put("del_ratio", lb / la if la > 0 else np.nan)
        else:
            for k in ("damage_mean_a", "damage_mean_b", "damage_ratio", "del_median_a", "del_median_b", "del_ratio"):
                put(k, np.nan)
    out = xr.Dataset({k: ("channel", np.asarray(v)) for k, v in cols.items()}, coords={"channel": names})
    out.attrs.update({"metric": metric, "sn_curve": sn.describe(), "study_a": ds_a.attrs.get("name", "A"), "study_b": ds_b.attrs.get("name", "B")})
    return out


def compare_by_group(ds_a: xr.Dataset, ds_b: xr.Dataset, channels=None, *, pool: bool = False, **kw) -> list[tuple[str, xr.Dataset]]:
    """:func:`compare_studies` per group: the groups (population x grid cell,
    :func:`~stochveh.analysis.reliability.run_groups`) of the two studies are matched by label
    and each pair compared on its own (pooling would mix the conditions into the change).
    ``pool=True`` compares all runs of A with all runs of B (one entry labelled ``"pooled"``).
    Studies whose groups do not match raise :class:`SpecError` (compare them pooled)."""
    ga, gb = run_groups(ds_a), run_groups(ds_b)
    if pool or (len(ga) == 1 and len(gb) == 1):
        return [("pooled" if pool and (len(ga) > 1 or len(gb) > 1) else "", compare_studies(ds_a, ds_b, channels, **kw))]
    lb = dict(gb)
    common = [(label, runs) for label, runs in ga if label in lb]
    if not common:
        raise SpecError("<analysis>", "groups", "studies with the same groups (population x grid cells) to compare group by group "
                        f"(A: {'; '.join(g[0] for g in ga)}; B: {'; '.join(g[0] for g in gb)}), or --pool", "no common group")
    return [(label, compare_studies(ds_a.sel(run=runs), ds_b.sel(run=lb[label]), channels, **kw)) for label, runs in common]


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def _envelope_stats(ds: xr.Dataset, channel: str, percentiles):
    """Ensemble statistics over the runs the comparison uses (done, finite, nominal left out)."""
    from .reliability import valid_runs
    from .stats import ensemble_stats

    used = valid_runs(ds, channel).used
    idx = np.flatnonzero(np.isin(np.asarray(ds["run"].values), used))
    return ensemble_stats(ds, channel, percentiles, runs=idx)


def _pname(q: float) -> str:
    return f"p{q:g}".replace(".", "_")


def plot_overlaid_envelopes(ds_a: xr.Dataset, ds_b: xr.Dataset, channel: str, labels=("A", "B"), ax=None, percentiles=(5.0, 95.0),
                            title: str = ""):
    """Both ensembles' min-max bands, percentile bands and means over time on one axes (the runs
    the comparison uses: done, finite, nominal runs left out; the run count in the legend)."""
    fig, ax = new_axes(ax, (7.0, 4.0))
    lo, hi = _pname(percentiles[0]), _pname(percentiles[-1])
    for k, (ds, lab) in enumerate(zip((ds_a, ds_b), labels)):
        st = _envelope_stats(ds, channel, percentiles)
        t = np.asarray(st["time"].values)
        col = f"C{k}"
        ax.fill_between(t, st["min"].values, st["max"].values, color=col, alpha=0.12, lw=0, label=f"{lab} min-max ({st.attrs['n_runs']} runs)")
        ax.fill_between(t, st[lo].values, st[hi].values, color=col, alpha=0.25, lw=0, label=f"{lab} p{percentiles[0]:g}-p{percentiles[-1]:g}")
        ax.plot(t, st["mean"].values, color=col, lw=1.2, label=f"{lab} mean")
    units = ds_a[channel].attrs.get("units", "")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{channel} [{units}]" if units else channel)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def spec_overlaid_envelopes(ds_a: xr.Dataset, ds_b: xr.Dataset, channel: str, labels=("A", "B"), percentiles=(5.0, 95.0), *,
                            title: str = "", buckets: int = 600, views: tuple[dict, dict] | None = None) -> dict:
    """:func:`plot_overlaid_envelopes` as an interactive plotly.js spec (:mod:`stochveh.figspec`):
    per study the min-max band, the percentile band and the mean, each history min/max-decimated
    to ``buckets`` per band so that peaks survive (a band drawn holds the band computed). The
    legend (below the time axis) names each element with its study, the percentiles and the run
    count; clicking an entry hides it. Hovering gives the values at a time."""
    from .. import figspec as fs

    data: list[dict] = []
    p0, p1 = percentiles[0], percentiles[-1]
    for k, (ds, raw) in enumerate(zip((ds_a, ds_b), labels)):
        lab = fs.esc(raw)  # user text in plotly text fields
        if views is not None:  # the populations' screen views (stochveh.analysis.digest.screen_view)
            v = views[k]
            bands = {"min": (v["t_band"], v["lo"], v["hi"]), _pname(p0): (v["t_stats"], v[_pname(p0)], v[_pname(p1)])}
            n_runs, mean_line = v["n_runs"], (v["t_stats"], v["mean"])
        else:
            st = _envelope_stats(ds, channel, percentiles)
            t = np.asarray(st["time"].values, dtype=float)
            bands = {"min": fs.minmax_band(t, st["min"].values, st["max"].values, buckets),
                     _pname(p0): fs.minmax_band(t, st[_pname(p0)].values, st[_pname(p1)].values, buckets)}
            n_runs, mean_line = st.attrs["n_runs"], fs.minmax_decimate(t, st["mean"].values, buckets)
        c = fs.color(k)
        common = {"type": "scatter", "mode": "lines"}
        for lo_name, hi_name, text, alpha in (("min", "max", f"min-max ({n_runs} runs)", 0.12),
                                               (_pname(p0), _pname(p1), f"p{p0:g}-p{p1:g}", 0.28)):
            tb, lo, hi = bands[lo_name]
            group = {"legendgroup": f"{lab} {lo_name}"}  # the band's lower edge hides with the band
            data.append({**common, **group, "x": fs.arr(tb), "y": fs.arr(lo), "name": f"{lab} {lo_name}", "showlegend": False,
                         "line": {"width": 0, "color": c},
                         "hovertemplate": f"{lo_name} " + "%{y:.4g}<extra>" + str(lab) + "</extra>"})
            data.append({**common, **group, "x": fs.arr(tb), "y": fs.arr(hi), "name": f"{lab} {text}", "fill": "tonexty",
                         "fillcolor": fs.rgba(c, alpha), "line": {"width": 0, "color": c},
                         "hovertemplate": f"{hi_name} " + "%{y:.4g}<extra>" + str(lab) + "</extra>"})
        tm, ym = mean_line
        data.append({**common, "x": fs.arr(tm), "y": fs.arr(ym), "name": f"{lab} mean", "line": {"color": c, "width": 1.4},
                     "hovertemplate": "mean %{y:.4g}<extra>" + str(lab) + "</extra>"})
    units = ds_a[channel].attrs.get("units", "")
    legend, extra = fs.legend_below([tr["name"] for tr in data if tr.get("showlegend", True)], entrywidth=0.28,
                                    entrywidthmode="fraction")
    layout = {"xaxis": {"title": {"text": "time [s]"}, "showgrid": True, "zeroline": False},
              "yaxis": {"title": {"text": fs.label(channel, units)}, "showgrid": True, "zeroline": False},
              "legend": legend, "margin": {"l": 70, "r": 20, "t": 50, "b": 55 + extra}}
    return fs.figure(data, layout, title=fs.esc(title or f"{channel}: {labels[0]} vs {labels[1]}"), height=400 + extra)


def _ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """The empirical CDF of the finite ``values`` as a post-step line (from 0 at the smallest)."""
    y, _ = finite_values(values)
    y = np.sort(y)
    if not y.size:
        return y, y
    return np.concatenate([[y[0]], y]), np.concatenate([[0.0], np.arange(1, y.size + 1) / y.size])


def plot_metric_distributions(a, b, labels=("A", "B"), ax=None, xlabel: str = "", title: str = ""):
    """Empirical CDFs of a per-run scalar for the two studies (the KS statistic is their
    largest vertical distance)."""
    fig, ax = new_axes(ax, (6.0, 4.0))
    for k, (v, lab) in enumerate(zip((a, b), labels)):
        x, p = _ecdf(v)
        if x.size:
            ax.step(x, p, where="post", color=f"C{k}", label=f"{lab} (n = {x.size - 1})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("empirical CDF")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def spec_metric_distributions(a, b, labels=("A", "B"), xlabel: str = "", title: str = "") -> dict:
    """:func:`plot_metric_distributions` as an interactive plotly.js spec (:mod:`stochveh.figspec`):
    both empirical CDFs as step lines, the sample size of each in the legend."""
    from .. import figspec as fs

    data = []
    for k, (v, raw) in enumerate(zip((a, b), labels)):
        x, p = _ecdf(v)
        lab = fs.esc(raw)  # user text in plotly text fields
        if x.size:
            data.append({"type": "scatter", "mode": "lines", "x": fs.arr(x, "f8"), "y": fs.arr(p), "name": f"{lab} (n = {x.size - 1})",
                         "line": {"color": fs.color(k), "width": 1.5, "shape": "hv"},
                         "hovertemplate": "%{x:.6g}: F = %{y:.3f}<extra>" + str(lab) + "</extra>"})
    layout = {"xaxis": {"title": {"text": fs.esc(xlabel) or "per-run value"}, "showgrid": True, "zeroline": False},
              "yaxis": {"title": {"text": "empirical CDF"}, "range": [0.0, 1.02], "showgrid": True, "zeroline": False}}
    return fs.figure(data, layout, title=fs.esc(title or f"{labels[0]} vs {labels[1]}: empirical CDFs"), height=400)
