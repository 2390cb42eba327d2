"""Ensemble figures per channel: all runs overlaid with the envelope; std over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..analysis.stats import ensemble_stats, valid_runs


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def group_labels(ds: xr.Dataset) -> np.ndarray:
    """Label of each run's group (population and grid conditions), '' when there is one group."""
    cols = [c for c in ds.attrs.get("group_columns", "").split(",") if c and c in ds]
    if not cols:
        cols = [c for c in ("population",) if c in ds and len(set(ds[c].values)) > 1]
    if not cols:
        return np.full(ds.sizes["run"], "", dtype=object)
    labels = [" ".join(f"{c}={v}" for c, v in zip(cols, vals)) for vals in zip(*(ds[c].values for c in cols))]
    return np.asarray(labels, dtype=object)


def _minmax_decimate(t: np.ndarray, y: np.ndarray, buckets: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """Each bucket's min and max (:func:`stochveh.figspec.minmax_decimate`), so peaks survive drawing."""
    from ..figspec import minmax_decimate

    return minmax_decimate(t, y, buckets)


def _band(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, buckets: int):
    """A min-max band at screen resolution (:func:`stochveh.figspec.minmax_band`)."""
    from ..figspec import minmax_band

    return minmax_band(t, lo, hi, buckets)


def channel_figure(ds: xr.Dataset, channel: str, percentiles=(5.0, 95.0), max_runs: int = 200, buckets: int = 400,
                   reuse: bool = False):
    """One figure per channel: a panel per group (population x grid condition) with every run
    as a thin line (min/max-decimated to ``buckets`` per run, so peaks survive), the min-max
    envelope as a band, the mean as a thick line and the percentiles dashed, all in the
    legend; a last panel with the ensemble standard deviation over time, one line per group.
    Returns a pyplot-free matplotlib Figure (picklable, drawn by the caller).

    ``reuse=True`` (the report's figure workers) keeps the last figure of this layout (same
    groups and percentiles) in this process and only replaces its data, titles and labels:
    building the panels and their ticks is most of the cost of a figure, and every channel of
    a study has the same layout. The returned Figure is then changed by the next call."""
    from ..analysis.reliability import run_group_labels

    t = ds["time"].values
    unit = ds[channel].attrs.get("units", "")
    idx = valid_runs(ds, channel)
    x = np.asarray(ds[channel].values)
    labels = run_group_labels(ds) if ds.attrs.get("group_columns") else group_labels(ds)
    groups = list(dict.fromkeys(labels[idx])) if idx.size else []
    key = (tuple(groups), tuple(float(q) for q in percentiles))
    canvas = _CANVAS.get(key) if reuse else None
    if canvas is None:
        canvas = _ChannelCanvas(groups, percentiles)
        if reuse:
            _CANVAS.clear()
            _CANVAS[key] = canvas
    canvas.fill(ds, channel, unit, t, x, idx, labels, percentiles, max_runs, buckets)
    return canvas.fig


_CANVAS: dict = {}


class _ChannelCanvas:
    """The panels and artists of :func:`channel_figure` for one layout; :meth:`fill` sets the data."""

    def __init__(self, groups: list[str], percentiles):
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure

        self.groups = groups
        colors = [f"C{k}" for k in range(10)]
        n = max(1, len(groups))
        ncol = 2 if n > 2 else 1
        nrow = -(-n // ncol)
        h = 1.0 + 1.75 * nrow + 1.9
        fig = Figure(figsize=(10 if ncol == 2 else 9, h))
        gs = fig.add_gridspec(nrow + 1, ncol, height_ratios=[1.0] * nrow + [1.0])
        axes = []
        for k in range(n):
            share = axes[0] if axes else None
            axes.append(fig.add_subplot(gs[k // ncol, k % ncol], sharex=share, sharey=share))
        axes.append(fig.add_subplot(gs[nrow, :], sharex=axes[0]))
        self.fig, self.axes, self.ncol = fig, axes, ncol
        self.panels = []
        for ax, (gi, g) in zip(axes, enumerate(groups)):
            c = colors[gi % len(colors)]
            runs = LineCollection([], colors="0.55", linewidths=0.4, alpha=0.35, antialiaseds=False, label="runs")
            ax.add_collection(runs, autolim=False)
            band = ax.fill_between([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], color=c, alpha=0.18, lw=0, label="min-max envelope")
            mean, = ax.plot([], [], color=c, lw=1.2, label="mean")
            pct = [ax.plot([], [], color=c, lw=0.7, ls=ls, label=f"p{q:g} percentile")[0]
                   for q, ls in zip(percentiles, ("--", ":", "-.", (0, (1, 1))))]
            if gi % ncol != 0:
                ax.tick_params(labelleft=False)
            if gi // ncol < nrow - 1 or (gi + ncol) < n:
                ax.tick_params(labelbottom=False)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            self.panels.append((ax, runs, band, mean, pct))
        self.legend = axes[0].legend(fontsize=6.5, loc="upper right", ncol=3) if groups else None
        sax = axes[-1]
        self.std = [sax.plot([], [], color=colors[gi % len(colors)], lw=0.9, label=g or None)[0] for gi, g in enumerate(groups)]
        if len(groups) > 1:
            sax.legend(fontsize=6, ncol=2)
        sax.grid(alpha=0.3)
        sax.set_xlabel("time [s]")
        sax.tick_params(labelsize=7)
        fig.subplots_adjust(left=0.09, right=0.98, bottom=0.5 / h, top=1 - 0.55 / h, hspace=0.45, wspace=0.06)

    def fill(self, ds, channel, unit, t, x, idx, labels, percentiles, max_runs, buckets) -> None:
        from matplotlib.transforms import Bbox

        ylab = f"{channel} [{unit}]" if unit else channel
        stats = {g: ensemble_stats(ds, channel, percentiles, runs=idx[labels[idx] == g]) for g in self.groups}
        for gi, (g, (ax, runs, band, mean, pct)) in enumerate(zip(self.groups, self.panels)):
            gidx = idx[labels[idx] == g]
            shown = gidx[:: max(1, int(np.ceil(gidx.size / max_runs)))]
            td, xd = _minmax_decimate(t, x[shown], buckets) if shown.size else (t, x[shown])
            runs.set_segments([np.column_stack([td, xi]) for xi in xd])
            runs.set_label(f"runs ({shown.size}{' shown' if shown.size < gidx.size else ''})")
            st = stats[g]
            tb, lo, hi = _band(t, st["min"].values, st["max"].values, buckets)
            band.set_data(tb, lo, hi)
            mean.set_data(*_minmax_decimate(t, st["mean"].values, buckets))
            for q, line in zip(percentiles, pct):
                line.set_data(*_minmax_decimate(t, st[f"p{q:g}".replace(".", "_")].values, buckets))
            ax.set_title((g + ": " if g else "") + f"{gidx.size} runs", fontsize=7, loc="left")
            if gi % self.ncol == 0:
                ax.set_ylabel(ylab, fontsize=8)
            # data limits as add_collection/fill_between/plot would set them: every line lies in the band
            lo_, hi_ = np.nanmin(lo) if lo.size else np.nan, np.nanmax(hi) if hi.size else np.nan
            if t.size and np.isfinite(lo_) and np.isfinite(hi_):
                ax.dataLim.set(Bbox.from_extents(float(np.min(t)), lo_, float(np.max(t)), hi_))
                ax.ignore_existing_data_limits = False
        for ax, *_ in self.panels:
            ax.autoscale_view()
        if self.legend is not None:
            self.legend.get_texts()[0].set_text(self.panels[0][1].get_label())
        sax = self.axes[-1]
        for g, line in zip(self.groups, self.std):
            line.set_data(*_minmax_decimate(t, stats[g]["std"].values, buckets))
        sax.relim()
        sax.autoscale_view()
        sax.set_ylabel(f"std of {channel}" + (f" [{unit}]" if unit else ""), fontsize=8)
        sax.set_title("standard deviation over the ensemble" + (", one line per group" if len(self.groups) > 1 else ""),
                      fontsize=8, loc="left")
        self.fig.suptitle(f"{channel}: runs, envelope, mean and {', '.join(f'p{q:g}' for q in percentiles)} percentiles",
                          fontsize=10)


def plot_channel(ds: xr.Dataset, channel: str, out_dir: Path, percentiles=(5.0, 95.0), max_runs: int = 200,
                 writer=None) -> list[Path]:
    """Write ``<channel>_runs.png`` (:func:`channel_figure`); through ``writer`` (a
    :class:`~stochveh.analysis.sections.FigureWriter`) when given, else drawn here."""
    from ..results.store import safe_file_name

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{safe_file_name(channel)}_runs"  # a channel name is never a path
    if writer is not None:
        writer.build(stem, _reused_channel_figure, channel, tuple(percentiles), max_runs)
        return [writer.path(stem)]
    fig = channel_figure(ds, channel, percentiles, max_runs)
    p = out_dir / f"{stem}.png"
    fig.savefig(p, dpi=90)
    return [p]


def _reused_channel_figure(ds, channel, percentiles, max_runs):
    return channel_figure(ds, channel, percentiles, max_runs, reuse=True)


def channel_spec(ds: xr.Dataset, channel: str, percentiles=(5.0, 95.0), max_runs: int = 200) -> dict:
    """:func:`channel_figure` as an interactive plotly.js spec (:mod:`stochveh.figspec`): the same
    panels (one per group, every run min/max-decimated to 250 buckets so peaks survive, the
    min-max envelope as a band holding every run, the mean and the percentiles dashed) and the
    last panel with the ensemble standard deviation per group. Mean, percentiles and standard
    deviation are computed over the runs at 2 samples per bucket
    (:func:`stochveh.analysis.digest.screen_view`: from the runs' digests in a report, so the
    histories are not read). The legend names each element once; clicking an entry hides that
    element in every panel. Hovering gives the values; zooming one time axis zooms all."""
    from .. import figspec as fs
    from ..analysis.digest import screen_view
    from ..analysis.reliability import run_group_labels

    unit = ds[channel].attrs.get("units", "")
    idx = valid_runs(ds, channel)
    labels = run_group_labels(ds) if ds.attrs.get("group_columns") else group_labels(ds)
    groups = list(dict.fromkeys(labels[idx])) if idx.size else []
    shown_label = {g: fs.esc(g) for g in groups}  # user text in plotly text fields (fs.esc)
    n = max(1, len(groups))
    ncol = 2 if n > 2 else 1
    nrow = -(-n // ncol)
    layout, refs = fs.grid(n, ncol, extra_full_row=True, share_x=True, share_y=True, vgap=0.35 / (nrow + 1))
    ylab = fs.label(channel, unit)
    data: list[dict] = []
    notes = []
    dashes = ("dash", "dot", "dashdot", "longdash")
    for gi, g in enumerate(groups):
        xr_, yr_ = refs[gi]
        c = fs.color(gi)
        gidx = idx[labels[idx] == g]
        first = gi == 0
        shown = gidx[:: max(1, int(np.ceil(gidx.size / max_runs)))]
        st = screen_view(ds, channel, gidx, percentiles, shown=shown)
        common = {"xaxis": xr_, "yaxis": yr_, "type": "scatter", "mode": "lines"}
        if shown.size:
            rx, ry = fs.many_lines(st["t_runs"], st["runs"])
            data.append({**common, "x": rx, "y": ry, "name": "runs", "legendgroup": "runs", "showlegend": first,
                         "line": {"color": "rgba(140,140,140,0.45)", "width": 0.6}, "hoverinfo": "skip"})
        tb, lo, hi = st["t_band"], st["lo"], st["hi"]
        data.append({**common, "x": fs.arr(tb), "y": fs.arr(lo), "name": "min", "legendgroup": "band", "showlegend": False,
                     "line": {"width": 0, "color": c}, "hovertemplate": "min %{y:.4g}<extra>" + shown_label[g] + "</extra>"})
        data.append({**common, "x": fs.arr(tb), "y": fs.arr(hi), "name": "min-max envelope", "legendgroup": "band",
                     "showlegend": first, "fill": "tonexty", "fillcolor": fs.rgba(c, 0.18), "line": {"width": 0, "color": c},
                     "hovertemplate": "max %{y:.4g}<extra>" + shown_label[g] + "</extra>"})
        tm, ym = st["t_stats"], st["mean"]
        data.append({**common, "x": fs.arr(tm), "y": fs.arr(ym), "name": "mean", "legendgroup": "mean", "showlegend": first,
                     "line": {"color": c, "width": 1.6}, "hovertemplate": "mean %{y:.4g}<extra>" + shown_label[g] + "</extra>"})
        for q, dash in zip(percentiles, dashes):
            tq, yq = st["t_stats"], st[f"p{q:g}".replace(".", "_")]
            data.append({**common, "x": fs.arr(tq), "y": fs.arr(yq), "name": f"p{q:g} percentile", "legendgroup": f"p{q:g}",
                         "showlegend": first, "line": {"color": c, "width": 1.0, "dash": dash},
                         "hovertemplate": f"p{q:g} " + "%{y:.4g}<extra>" + shown_label[g] + "</extra>"})
        notes.append(fs.panel_title((shown_label[g] + ": " if g else "") + f"{gidx.size} runs"
                                    + (f" ({shown.size} drawn)" if shown.size < gidx.size else ""), xr_, yr_, layout))
        layout[fs.axis_name("y", gi)]["title"] = {"text": ylab, "font": {"size": 10}}
        if gi + ncol >= n:  # the bottom panel of each column; the others share (match) its time axis
            layout[fs.axis_name("x", gi)]["title"] = {"text": "time [s]", "font": {"size": 10}}
        else:
            layout[fs.axis_name("x", gi)]["showticklabels"] = False
        ts, ys = st["t_stats"], st["std"]
        data.append({"type": "scatter", "mode": "lines", "xaxis": refs[-1][0], "yaxis": refs[-1][1], "x": fs.arr(ts),
                     "y": fs.arr(ys), "name": shown_label[g] or "std", "legend": "legend2", "line": {"color": c, "width": 1.1},
                     "hovertemplate": "std %{y:.4g}<extra>" + shown_label[g] + "</extra>"})
    k = len(refs) - 1
    layout[fs.axis_name("x", k)]["title"] = {"text": "time [s]", "font": {"size": 10}}
    layout[fs.axis_name("y", k)]["title"] = {"text": "std of " + ylab, "font": {"size": 10}}
    notes.append(fs.panel_title("standard deviation over the ensemble" + (", one line per group" if len(groups) > 1 else ""),
                                *refs[-1], layout))
    layout["annotations"] = notes
    height = int(190 + 190 * (nrow + 1) + 16 * len(groups))
    # title, then the legend of the elements on the line below it, both above the panels; the
    # groups' legend under the standard-deviation panel
    layout["legend"] = {"orientation": "h", "x": 0.0, "xanchor": "left", "yref": "container", "y": 1.0 - 34.0 / height,
                        "yanchor": "top", "font": {"size": 10}}
    layout["legend2"] = {"orientation": "h", "x": 0.0, "xanchor": "left", "yref": "container", "y": 0.0, "yanchor": "bottom",
                         "font": {"size": 9}}
    layout["margin"] = {"l": 70, "r": 20, "t": 90, "b": 60 + 16 * len(groups)}
    title = f"{fs.esc(channel)}: runs, envelope, mean and {', '.join(f'p{q:g}' for q in percentiles)} percentiles"
    spec = fs.figure(data, layout, title=title, height=height)
    spec["layout"]["title"].update({"yref": "container", "y": 1.0 - 8.0 / height, "yanchor": "top"})
    return spec
