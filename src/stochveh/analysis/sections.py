"""Report sections (fatigue, sensitivity, reliability) as HTML fragments with PNG figures.

:func:`report_sections` is called by :mod:`stochveh.report.html` with the study's Dataset,
the figures folder and the study's ``[analysis]`` table. Every default is automatic and shown
in the section it shapes; the table overrides it::

    [analysis]
    channels = ["body_acc", "tire_force"]   # default: every channel (at most max_channels)
    max_channels = 4
    metric = "peak"                         # per-run scalar: peak max min mean rms std range last
    [analysis.fatigue]
    enabled = true                          # default: channels with a time history
    channels = ["tire_force"]
    sn = { m = 5.0, C = 1e40 }              # or { sf = "900 MPa", b = -0.09 } or { detail_category = "71 MPa" }
    transfer = { tire_force = 2.0e4 }       # Pa per channel unit (or one number for all)
    repeating = false
    eq_frequency = 1.0                      # Hz, for the damage-equivalent load
    [analysis.sensitivity]
    enabled = true
    method = "auto"                         # auto | correlation | sobol | morris
    measure = "srrc"                        # shown in the tornado chart
    n_boot = 500
    time_resolved = true
    n_windows = 20
    [analysis.reliability]
    enabled = true
    thresholds = { tire_force = "8 kN" }    # default: threshold_factor x the nominal run's value
    threshold_factor = 1.2
    conf = 0.95
    extreme = "gumbel"                      # gumbel | gev | none
    n_boot = 200

Defaults: the S-N curve is :data:`~stochveh.analysis.fatigue.GENERIC_STEEL` (a placeholder,
labelled as such in the report) with a load-to-stress factor of 1 Pa per channel unit; the
threshold is 1.2 x the nominal run's per-run value (1.2 x the median when the study has no
nominal run). A channel whose analysis cannot be done (too few runs, an output that does not
vary, an incomplete Saltelli design) gets a one-line note instead of its table.
"""

from __future__ import annotations

import html
import os
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import SpecError
from . import fatigue as fat
from . import reliability as rel
from . import sensitivity as sens

_TOP = {"channels", "max_channels", "metric", "fatigue", "sensitivity", "reliability", "compare", "html_dir"}
_CMP = {"enabled", "channels", "metric"}
_FAT = {"enabled", "channels", "sn", "transfer", "repeating", "eq_frequency", "n_eq", "duration"}
_SEN = {"enabled", "channels", "method", "measure", "n_boot", "time_resolved", "n_windows", "window", "metric"}
_REL = {"enabled", "channels", "thresholds", "threshold_factor", "conf", "extreme", "n_boot", "metric", "side"}
_SRC = "study [analysis]"


def _check_keys(table, allowed: set[str], where: str) -> dict:
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise SpecError(_SRC, where, "a table", table)
    for k in table:
        if k not in allowed:
            raise SpecError(_SRC, f"{where}.{k}" if where else k, f"one of {', '.join(sorted(allowed))}", k)
    return dict(table)


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return "–"
        return f"{float(v):.4g}"
    return str(v)


def _table(header, rows) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<div class="tbl"><table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table></div>'


class FigureWriter:
    """Writes report figures as PNG, in parallel worker processes when it pays.

    :meth:`save` takes a built matplotlib Figure (or an Axes of one) and returns its ``<img>``
    tag at once; drawing and PNG encoding -- most of a report's time -- happen in a pool of
    ``jobs`` forked processes (the figure is pickled to a worker) while the caller goes on
    computing, or in this process when ``jobs <= 1`` or no pool can be started.
    :meth:`close` waits for every figure (and re-raises a drawing error). Files are written
    atomically (temporary name, then rename)."""

    DPI = 90
    MODES = ("interactive", "png", "both")

    def __init__(self, out_dir: Path, html_dir: Path | None = None, jobs: int | None = None, mode: str = "png"):
        if mode not in self.MODES:
            raise SpecError("<report>", "figures", ", ".join(self.MODES), mode)
        self.mode = mode
        if mode != "interactive":
            report_style()
        self.out_dir = Path(out_dir)
        self.html_dir = Path(html_dir) if html_dir is not None else self.out_dir.parent
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.jobs = (min(2, os.cpu_count() or 1) if jobs is None else int(jobs))
        self._pool = None
        self._futures: list = []
        self.written: list[Path] = []
        self.specs: list[str] = []  # names of the interactive figures, in page order

    def figure(self, name: str, *, spec=None, png=None) -> str:
        """One figure of the page by name, in the writer's mode: ``spec()`` returns its plotly.js
        spec (:mod:`stochveh.figspec`; interactive), ``png()`` its matplotlib Figure or Axes (drawn
        to ``<name>.png``). Only the builder the mode needs is called. A figure type without a
        spec builder is drawn as PNG in every mode. Returns the HTML for the page."""
        out = []
        if spec is not None and self.mode in ("interactive", "both"):
            out.append(self.add_spec(spec(), name))
        if png is not None and (self.mode in ("png", "both") or spec is None):
            out.append(self.save(png(), name))
        return "".join(out)

    def add_spec(self, spec: dict, name: str) -> str:
        """The page HTML of one interactive figure: an empty ``div.plot`` that the page's loader
        (:data:`stochveh.figspec.LOADER_JS`) fills when it comes into view, from the spec written
        (atomically) to ``<name>.js`` in the figures folder. A ``<script>`` file, unlike a
        fetched JSON file, loads from a page opened as a local file; and the page itself stays
        small however many runs its figures draw."""
        from ..figspec import dumps
        from ..folder import atomic_write

        path = self.out_dir / (self.path(name).stem + ".js")
        el = f"fig-{len(self.specs)}-{path.stem}"
        self.specs.append(name)
        atomic_write(path, f"stochvehFigure({dumps(el)},{dumps(spec)});\n", fsync=False)
        self.written.append(path)
        src = os.path.relpath(path, self.html_dir).replace(os.sep, "/")
        height = int(spec.get("layout", {}).get("height", 420))
        return (f'<div class="plot" id="{el}" data-name="{html.escape(path.stem, quote=True)}" '
                f'data-src="{html.escape(src, quote=True)}" style="height:{height}px"></div>')

    def path(self, name: str) -> Path:
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
        return self.out_dir / f"{safe}.png"

    def tag(self, path: Path) -> str:
        src = os.path.relpath(path, self.html_dir).replace(os.sep, "/")
        return f'<img src="{html.escape(src)}" alt="{html.escape(path.stem)}">'

    def _get_pool(self):
        if self._pool is None and self.jobs > 1:
            try:
                import multiprocessing as mp
                from concurrent.futures import ProcessPoolExecutor

                self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=mp.get_context("fork"))
            except (OSError, ValueError, ImportError):
                self.jobs = 1
        return self._pool

    def save(self, fig_or_ax, name: str) -> str:
        fig = getattr(fig_or_ax, "figure", fig_or_ax)
        path = self.path(name)
        pool = self._get_pool()
        if pool is not None:
            import pickle

            try:
                blob = pickle.dumps(fig)
            except Exception:  # noqa: BLE001 - an unpicklable artist: draw here
                blob = None
            if blob is not None:
                self._futures.append(pool.submit(_render_pickled, blob, str(path), self.DPI))
                self.written.append(path)
                return self.tag(path)
        _render(fig, str(path), self.DPI)
        self.written.append(path)
        return self.tag(path)

    def share(self, obj) -> None:
        """Make ``obj`` (the study's in-memory Dataset) available to :meth:`build` jobs. Call it
        before the first figure: the pool's processes are forked then and inherit it (no
        copy of the data is sent)."""
        global _SHARED
        _SHARED = obj

    def build(self, name: str, fn, *args) -> str:
        """Build *and* draw ``fn(shared, *args)`` (a module-level function returning a Figure)
        in a worker, so that building many-panel figures also leaves this process free."""
        path = self.path(name)
        pool = self._get_pool()
        if pool is not None:
            self._futures.append(pool.submit(_build_render, fn, args, str(path), self.DPI))
        else:
            _render(fn(_SHARED, *args), str(path), self.DPI)
        self.written.append(path)
        return self.tag(path)

    def close(self) -> None:
        try:
            for f in self._futures:
                f.result()
        finally:
            self._futures = []
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None


def report_style() -> None:
    """Matplotlib settings of the report's figures, for speed at the same look: titles sit at the
    top of their axes (``axes.titley = 1``; no figure has x ticks on top, so matplotlib's
    automatic title placement -- a bounding-box pass over every axis, a fifth of the drawing time
    of a many-panel figure -- would put them there too)."""
    import matplotlib

    matplotlib.rcParams["axes.titley"] = 1.0


def _render(fig, path: str, dpi: int) -> None:
    tmp = f"{path}.tmp{os.getpid()}.png"
    fig.savefig(tmp, dpi=dpi, pil_kwargs={"compress_level": 1})
    os.replace(tmp, path)


_SHARED = None


def _build_render(fn, args, path: str, dpi: int) -> None:
    _render(fn(_SHARED, *args), path, dpi)


def _render_pickled(blob: bytes, path: str, dpi: int) -> None:
    import pickle

    _render(pickle.loads(blob), path, dpi)


_Figures = FigureWriter


def _note(text: str) -> str:
    return f"<p><em>{html.escape(text)}</em></p>"


def _channels(ds: xr.Dataset, cfg: dict, sub: dict, need_history: bool = False) -> list[str]:
    from .digest import pick_channels  # the rule the run workers' digests follow

    return pick_channels(rel.channel_names(ds), ds.sizes.get("time", 1), cfg, sub, need_history, src=_SRC)


def _group_parts(ds: xr.Dataset, res: xr.Dataset):
    """``[(label, res restricted to the group's runs)]``: one entry ``("", res)`` for a study
    with a single population and grid cell."""
    groups = rel.run_groups(ds)
    if len(groups) == 1:
        return [("", res)]
    used = np.asarray(res["run"].values)
    return [(label, res.sel(run=used[np.isin(used, runs)])) for label, runs in groups]


def _default_metric(ds: xr.Dataset) -> str:
    return rel.default_metric(ds)


# ---------------------------------------------------------------------------------------------


def _transfer_of(transfer, ch: str):
    tr = transfer.get(ch, 1.0) if isinstance(transfer, dict) else transfer
    if isinstance(tr, str):
        from ..units import to_si

        tr = to_si(tr, None, file=_SRC, key=f"fatigue.transfer.{ch}")
    return tr


def fatigue_settings(cfg: dict) -> dict:
    sub = _check_keys(cfg.get("fatigue"), _FAT, "fatigue")
    out = {"sub": sub, "sn": fat.SNCurve.from_config(sub.get("sn"), file=_SRC), "transfer": sub.get("transfer", 1.0),
           "repeating": bool(sub.get("repeating", False)), "eq_frequency": float(sub.get("eq_frequency", 1.0)),
           "n_eq": sub.get("n_eq"), "duration": None}
    if "duration" in sub:
        from ..units import to_si

        out["duration"] = to_si(sub["duration"], "s", file=_SRC, key="fatigue.duration")
    return out


def fatigue_cached(ds: xr.Dataset, ch: str, fs: dict, cache: dict) -> xr.Dataset:
    """One fatigue pass per channel over every valid run (reused by the populations section)."""
    key = ("fatigue", ch)
    if key not in cache:
        cache[key] = fat.fatigue_ensemble(ds, ch, fs["sn"], _transfer_of(fs["transfer"], ch), repeating=fs["repeating"],
                                          eq_frequency=fs["eq_frequency"], n_eq=fs["n_eq"], duration=fs["duration"])
    return cache[key]


def fatigue_section(ds: xr.Dataset, figs: FigureWriter, cfg: dict, cache: dict | None = None) -> dict | None:
    cache = {} if cache is None else cache
    fs = fatigue_settings(cfg)
    sub, sn = fs["sub"], fs["sn"]
    if not sub.get("enabled", True):
        return None
    names = _channels(ds, cfg, sub, need_history=True)
    if not names:
        return {"title": "Fatigue", "html": _note("No channel has a time history (one sample per run): no rainflow counting.")}
    placeholder = "sn" not in sub or "transfer" not in sub
    groups = rel.run_groups(ds)
    parts = [
        f"<p>Rainflow counting per ASTM E1049-85 (residue counted as half cycles{'' if not fs['repeating'] else '; history closed as a repeating block'}), "
        f"Palmgren-Miner damage with {html.escape(sn.describe())}. Damage-equivalent stress range at "
        f"{fs['eq_frequency']:g} Hz over the run duration. Nominal, failed and non-finite runs are excluded and counted. "
        + (f"Each of the {len(groups)} groups (population x grid cell) is summarised on its own." if len(groups) > 1 else "")
        + "</p>"
    ]
    if placeholder:
        parts.append(
            "<p><strong>Placeholder material data:</strong> the S-N curve and/or the load-to-stress transfer are the defaults "
            "(generic steel, 1 Pa per channel unit); absolute damage values are not meaningful, ratios between runs and studies are. "
            "Set <code>[analysis.fatigue] sn</code> and <code>transfer</code>.</p>"
        )
    rows = []
    for ch in names:
        try:
            res = fatigue_cached(ds, ch, fs, cache)
        except SpecError as exc:
            parts.append(_note(f"{ch}: {exc}"))
            continue
        per_group = []
        for label, sub_res in _group_parts(ds, res):
            dg = sub_res["damage"].values
            if dg.size == 0:
                continue
            per_group.append((label, sub_res))
            rows.append([
                ch if not label else f"{ch} ({label})", res.attrs["transfer"], dg.size, float(np.median(sub_res["n_cycles"].values)),
                float(np.median(dg)), float(np.mean(dg)), float(np.max(dg)), float(np.median(sub_res["del"].values)),
                float(np.percentile(sub_res["del"].values, 95)), 1.0 / float(np.max(dg)) if np.max(dg) > 0 else float("inf"),
            ])
        parts.append(f"<h3>{html.escape(ch)}</h3><p>{html.escape(res.attrs['excluded'])}.</p>")
        parts.append(figs.figure(f"fatigue_cycles_{ch}", spec=lambda: fat.spec_cycle_spectra(ds, res, per_group),
                                 png=lambda: fat.plot_cycle_spectra(ds, res, per_group)))
        parts.append(figs.figure(f"fatigue_damage_{ch}", spec=lambda: fat.spec_damage_by_group(per_group, channel=ch),
                                 png=lambda: fat.plot_damage_by_group(per_group, channel=ch)))
    if rows:
        parts.insert(2 if placeholder else 1, _table(
            ["channel", "transfer", "runs", "cycles (median)", "damage median", "damage mean", "damage max",
             "DEL median [Pa]", "DEL p95 [Pa]", "repeats to failure (worst run)"], rows))
    return {"title": "Fatigue", "html": "".join(parts)}


def sensitivity_section(ds: xr.Dataset, figs: FigureWriter, cfg: dict, cache: dict | None = None) -> dict | None:
    sub = _check_keys(cfg.get("sensitivity"), _SEN, "sensitivity")
    if not sub.get("enabled", True):
        return None
    if "design" not in ds or ds.sizes.get("factor", 0) == 0:
        return {"title": "Sensitivity", "html": _note("The study has no design factors.")}
    metric = str(sub.get("metric", cfg.get("metric", _default_metric(ds))))
    try:
        method = sens.check_method(ds, str(sub.get("method", "auto")))
    except SpecError as exc:
        raise SpecError(_SRC, "sensitivity.method", exc.expected, exc.got) from None
    measure = str(sub.get("measure", "srrc"))
    n_boot = sub.get("n_boot")
    names = _channels(ds, cfg, sub)
    what = {
        "correlation": "correlation and regression measures (Pearson, Spearman, PCC, PRCC, SRC, SRRC) with bootstrap percentile intervals",
        "sobol": "Sobol' first-order (S1) and total (ST) indices from the Saltelli design (SALib), with bootstrap half-widths",
        "morris": "Morris elementary-effect screening (mu*, sigma) from the Morris design (SALib)",
    }.get(method, method)
    parts = [f"<p>Per-run <code>{html.escape(metric)}</code> of each channel against the design factors: {html.escape(what)}.</p>"]
    groups = rel.run_groups(ds)
    multi = len(groups) > 1
    if multi:
        parts.append(_note(f"The study has {len(groups)} groups of runs (populations x grid conditions); each is analysed on its own "
                           "with its own run count (pooling them would mix the conditions' effect into the factors'). "
                           "Figures show the first group."))
    for ch in names:
        try:
            res = sens.sensitivity_from_study(ds, ch, metric, method=method, n_boot=None if n_boot is None else int(n_boot),
                                              measures=(measure,) if (multi and method == "correlation") else sens.CORRELATION_MEASURES)
        except SpecError as exc:
            parts.append(_note(f"{ch}: {exc}"))
            continue
        res.attrs["units"] = str(ds[ch].attrs.get("units", ""))  # of the output: the Morris axes carry it
        if multi:
            parts.append(_grouped_table(res, ch, metric, method, measure, figs))
            continue
        parts.append(f"<h3>{html.escape(ch)} {html.escape(metric)}</h3><p>{html.escape(res.attrs['runs'])}.</p>")
        factors = [str(f) for f in res["factor"].values]
        if method == "correlation":
            ms = [str(m) for m in res["measure"].values]
            cells = [_cells(res, m) for m in ms]
            rows = [[f] + [c[j] for c in cells] for j, f in enumerate(factors)]
            r2 = res["r2"].values
            parts.append(_table(["factor"] + [m.upper() for m in ms], rows))
            parts.append(f"<p>R² of the linear regression {_fmt(r2[ms.index('src')]) if 'src' in ms else '–'}, of the rank regression "
                         f"{_fmt(r2[ms.index('srrc')]) if 'srrc' in ms else '–'} (SRC/SRRC explain little when it is low; "
                         "'undefined' = a PCC of a factor without effect on an exact function of the others).</p>")
            if measure in ms:
                parts.append(figs.figure(f"sensitivity_tornado_{ch}", spec=lambda r=res: sens.spec_tornado(r, measure),
                                         png=lambda r=res: sens.plot_tornado(r, measure)))
        elif method == "sobol":
            rows = [[f, res["S1"].sel(factor=f).item(), res["S1_conf"].sel(factor=f).item(), res["ST"].sel(factor=f).item(),
                     res["ST_conf"].sel(factor=f).item()] for f in factors]
            parts.append(_table(["factor", "S1", "± (S1)", "ST", "± (ST)"], rows))
            parts.append(figs.figure(f"sensitivity_sobol_{ch}", spec=lambda r=res: sens.spec_sobol_bars(r),
                                     png=lambda r=res: sens.plot_sobol_bars(r)))
        else:
            rows = [[f, res["mu_star"].sel(factor=f).item(), res["mu_star_conf"].sel(factor=f).item(), res["mu"].sel(factor=f).item(),
                     res["sigma"].sel(factor=f).item()] for f in factors]
            parts.append(_table(["factor", "mu*", "± (mu*)", "mu", "sigma"], rows))
            parts.append(figs.figure(f"sensitivity_morris_{ch}", spec=lambda r=res: sens.spec_morris(r),
                                     png=lambda r=res: sens.plot_morris(r)))
    if sub.get("time_resolved", True) and ds.sizes.get("time", 1) > 20:
        for ch in names:
            try:
                tr = sens.time_resolved_sensitivity(
                    ds, ch, window=sub.get("window"), n_windows=int(sub.get("n_windows", 20)),
                    metric="rms" if metric == "peak" else metric, method=method,
                    index=measure if method == "correlation" else None, group=0 if multi else None,
                )
                parts.append(f"<h3>{html.escape(ch)}: time-resolved{' (' + html.escape(groups[0][0]) + ')' if multi else ''}</h3>")
                parts.append(figs.figure(f"sensitivity_time_{ch}", spec=lambda d=tr: sens.spec_sensitivity_heatmap(d),
                                         png=lambda d=tr: sens.plot_sensitivity_heatmap(d)))
            except SpecError as exc:
                parts.append(_note(f"{ch} (time-resolved): {exc}"))
    return {"title": "Sensitivity", "html": "".join(parts)}


def _cell(v: float, lo: float, hi: float) -> str:
    if not np.isfinite(v):
        return "undefined"
    return f"{v:.3f} [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else f"{v:.3f}"


def _cells(res, m) -> list[str]:
    """The table cells of measure ``m`` per factor: value [interval], or "undefined" (the arrays
    taken once: a label lookup per cell was a tenth of a second per report)."""
    v, lo, hi = (np.asarray(res[k].sel(measure=m).values, dtype=float) for k in ("value", "low", "high"))
    return [_cell(a, b, c) for a, b, c in zip(v, lo, hi)]


def _by_group(res, name: str) -> np.ndarray:
    """``res[name]`` as a (group, factor) array."""
    return np.asarray(res[name].transpose("group", "factor").values, dtype=float)


def _grouped_table(res, ch, metric, method, measure, figs) -> str:
    """One table (factors x groups) with each group's run count; the first group's figure."""
    labels = [str(g) for g in res["group"].values]
    factors = [str(f) for f in res["factor"].values]
    rows = []
    if method == "correlation":
        one = res.sel(measure=measure)
        v, lo, hi = (_by_group(one, k) for k in ("value", "low", "high"))
        for j, f in enumerate(factors):
            rows.append([f] + [_cell(v[k, j], lo[k, j], hi[k, j]) for k in range(len(labels))])
        if measure in ("src", "srrc"):
            r2 = np.asarray(one["r2"].transpose("group").values, dtype=float)
            rows.append(["R²"] + [_fmt(float(x)) for x in r2])
        title = measure.upper()
    elif method == "sobol":
        s1, st = _by_group(res, "S1"), _by_group(res, "ST")
        for j, f in enumerate(factors):
            rows.append([f] + [f"S1 {s1[k, j]:.3f}, ST {st[k, j]:.3f}" for k in range(len(labels))])
        title = "Sobol' S1, ST"
    else:
        mu = _by_group(res, "mu_star")
        for j, f in enumerate(factors):
            rows.append([f] + [f"{mu[k, j]:.4g}" for k in range(len(labels))])
        title = "Morris mu*"
    rows.append(["runs"] + [str(int(n)) for n in res["n_runs"].transpose("group").values])
    out = f"<h3>{html.escape(ch)} {html.escape(metric)}: {html.escape(title)} by group</h3>"
    out += _table(["factor"] + labels, rows)
    first = res.isel(group=0)
    first.attrs.update(res.attrs)
    first.attrs["channel"] = f"{ch} ({labels[0]})"
    first.attrs["n"] = int(res["n_runs"].isel(group=0))
    if method == "correlation":
        out += figs.figure(f"sensitivity_tornado_{ch}", spec=lambda: sens.spec_tornado(first, measure),
                           png=lambda: sens.plot_tornado(first, measure))
    elif method == "sobol":
        out += figs.figure(f"sensitivity_sobol_{ch}", spec=lambda: sens.spec_sobol_bars(first), png=lambda: sens.plot_sobol_bars(first))
    else:
        out += figs.figure(f"sensitivity_morris_{ch}", spec=lambda: sens.spec_morris(first), png=lambda: sens.plot_morris(first))
    return out


def reliability_section(ds: xr.Dataset, figs: FigureWriter, cfg: dict, cache: dict | None = None) -> dict | None:
    from ..units import to_si

    sub = _check_keys(cfg.get("reliability"), _REL, "reliability")
    if not sub.get("enabled", True):
        return None
    metric = str(sub.get("metric", cfg.get("metric", _default_metric(ds))))
    conf = float(sub.get("conf", 0.95))
    factor = float(sub.get("threshold_factor", 1.2))
    extreme = str(sub.get("extreme", "gumbel"))
    if extreme not in ("gumbel", "gev", "none"):
        raise SpecError(_SRC, "reliability.extreme", "gumbel, gev or none", extreme)
    side = str(sub.get("side", "above"))
    thresholds = sub.get("thresholds", {}) or {}
    if not isinstance(thresholds, dict):
        raise SpecError(_SRC, "reliability.thresholds", "a table {channel = threshold}", thresholds)
    names = _channels(ds, cfg, sub)
    parts = [
        f"<p>Probability that a run's <code>{html.escape(metric)}</code> exceeds a threshold: the fraction k/n of valid runs with "
        f"Wilson and Clopper-Pearson {conf:.0%} intervals (valid for random designs: MC, LHS). "
        + (f"Tail model: {extreme.upper()} fitted by maximum likelihood to the per-run values, {int(sub.get('n_boot', 200))}-sample parametric "
           "bootstrap interval — it extrapolates where few runs exceed the threshold." if extreme != "none" else "")
        + "</p>"
    ]
    dm = str(ds.attrs.get("design_method", "")).lower()
    if dm in ("saltelli", "morris"):
        parts.append(_note(f"The runs of a {dm} design are not independent draws of the inputs (Saltelli rows are cross-combined, "
                           "Morris rows lie on a grid): k/n and its binomial intervals are indicative only."))
    rows = []
    groups = rel.run_groups(ds)
    multi = len(groups) > 1
    has_pops = "population" in ds.variables and len(set(rel.text_array(ds["population"].values))) > 1
    if multi:
        parts.append(_note(f"{len(groups)} groups of runs (populations x grid conditions), each with its own estimate. "
                           + ("The default threshold of every population is the original vehicle's limit in the same grid cell "
                              "(threshold_factor x the original population's nominal run there), so a derived (degraded) vehicle is "
                              "judged against the original vehicle's limit. " if has_pops else
                              "The default threshold uses each group's nominal run. ")
                           + "Figures show the first group."))
    warnings = []
    for ch, (label, gruns) in ((c, g) for c in names for g in groups):
        first = label == groups[0][0]
        try:
            y, sel = rel.run_metric(ds, ch, metric, runs_subset=gruns if multi else None)
            if ch in thresholds:
                unit = str(ds[ch].attrs.get("units", ""))
                u = to_si(thresholds[ch], unit if unit not in ("", "1") else None, file=_SRC, key=f"reliability.thresholds.{ch}")
                how = "given"
            else:
                ref_runs, ref_label = rel.reference_runs(ds, gruns) if multi else (gruns, "")
                nom = rel.nominal_run(ds, ref_runs if multi else None)
                if nom is not None and rel.run_is_finite(ds, ch, nom):
                    base = rel.run_metric_value(ds, ch, nom, metric)
                    how = f"{factor:g} × nominal" + (f" of {ref_label}" if has_pops else "")
                else:
                    yr, _ = rel.run_metric(ds, ch, metric, runs_subset=ref_runs if multi else None)
                    base = float(np.median(yr.values)) if yr.size else float("nan")
                    how = f"{factor:g} × median" + (f" of {ref_label}" if has_pops else "") + " (no nominal run)"
                u = factor * base
            ex = rel.exceedance_probability(y.values, u, side=side, conf=conf)
        except SpecError as exc:
            parts.append(_note(f"{ch}: {exc}"))
            continue
        row = [ch if not multi else f"{ch} ({label})", f"{u:.4g} ({how})", ex.n, sel.n_excluded, ex.k, ex.p, f"[{ex.wilson[0]:.3g}, {ex.wilson[1]:.3g}]",
               f"[{ex.clopper_pearson[0]:.3g}, {ex.clopper_pearson[1]:.3g}]"]
        fit = None
        if extreme != "none" and side == "above" and ex.n >= 10:
            try:
                fit = rel.fit_extremes(y.values, extreme)
                te = fit.tail_estimate(u, conf=conf, n_boot=int(sub.get("n_boot", 200)), seed=0)
                row += [te.p, f"[{te.low:.3g}, {te.high:.3g}]", f"{te.p_fit:.3g}" + (" poor fit" if te.poor_fit else "")]
                if te.poor_fit:
                    warnings.append(f"{ch} ({label})" if multi else ch)
            except SpecError as exc:
                row += [float("nan"), str(exc.expected), "–"]
        else:
            row += [float("nan"), "–", "–"]
        rows.append(row)
        if first:
            kw = {"label": f"{ch} {metric}", "units": str(ds[ch].attrs.get("units", "")), "title": f"{ch}: {label}" if multi else ""}
            parts.append(figs.figure(f"reliability_{ch}", spec=lambda v=y.values, f=fit, u=u, kw=kw: rel.spec_exceedance(v, f, u, **kw),
                                     png=lambda v=y.values, f=fit, u=u, kw=kw: _exceedance_png(v, f, u, **kw)))
    if warnings:
        parts.insert(1, _note(f"The {extreme.upper()} tail model fits poorly (Anderson-Darling bootstrap p < 0.05) for "
                              f"{len(warnings)} of {len(rows)} estimates ({', '.join(warnings[:6])}{', ...' if len(warnings) > 6 else ''}): "
                              "their tail probabilities are not reliable; read k/n and its intervals there."))
    if rows:
        parts.insert(1, _table(["channel", "threshold", "runs", "excluded", "exceed", "p = k/n", "Wilson", "Clopper-Pearson",
                                f"p ({extreme})", "tail-model interval", "fit p (A-D)"], rows))
    return {"title": "Reliability", "html": "".join(parts)}


def _exceedance_png(values, fit, u, *, label, units, title):
    """The reliability section's exceedance PNG (:func:`rel.plot_exceedance`, titled by group)."""
    ax = rel.plot_exceedance(values, fit, u, label=label, units=units)
    if title:
        ax.set_title(title, fontsize=8)
    return ax


def populations_section(ds: xr.Dataset, figs: FigureWriter, cfg: dict, cache: dict | None = None) -> dict | None:
    """Original vs derived populations (e.g. the degraded vehicle, thesis §6.4.3-6.4.4), per grid cell.

    Each population of a cell is compared with the first one (``original``) by
    :func:`stochveh.analysis.compare.compare_studies` on the per-run metric: means, relative
    change, KS and Mann-Whitney p-values and, for histories, the damage ratio with the fatigue
    section's S-N curve and transfer. Both populations share their design points (common random
    numbers), so the comparison isolates the population change.
    """
    from . import compare as cmp

    sub = _check_keys(cfg.get("compare"), _CMP, "compare")
    if not sub.get("enabled", True) or "population" not in ds:
        return None
    pops = list(dict.fromkeys(str(v) for v in ds["population"].values))
    if len(pops) < 2:
        return None
    names = _channels(ds, cfg, sub)
    metric = sub.get("metric", cfg.get("metric", _default_metric(ds)))
    cache = {} if cache is None else cache
    fs = fatigue_settings(cfg)
    cols = [c for c in rel.group_columns(ds) if c != "population"]
    lv = [rel._label_values(ds, c) for c in cols]
    cell_keys = [tuple(v[i] for v in lv) for i in range(ds.sizes["run"])]
    cells = list(dict.fromkeys(cell_keys))
    popv = np.asarray([str(v) for v in ds["population"].values])
    keyv = np.asarray([" ".join(k) for k in cell_keys], dtype=object)
    rows, img = [], ""
    for cell in cells:
        label = ", ".join(f"{c} = {v}" for c, v in zip(cols, cell)) or "all runs"
        in_cell = keyv == " ".join(cell)
        a_idx = np.flatnonzero(in_cell & (popv == pops[0]))
        for other in pops[1:]:
            b_idx = np.flatnonzero(in_cell & (popv == other))
            ra, rb = ds["run"].values[a_idx], ds["run"].values[b_idx]
            try:  # on the study itself, restricted to the two populations' runs (no copy of their data)
                res = cmp.compare_studies(ds, ds, names, metric=metric, fatigue=False, runs_a=ra, runs_b=rb)
            except SpecError as exc:
                rows.append([label, other, "-", "-", "-", "-", "-", "-", f"not compared: {exc.expected}"])
                continue
            ds_a, ds_b = (ds.isel(run=a_idx), ds.isel(run=b_idx)) if not img and names else (None, None)
            for k, ch in enumerate(res["channel"].values):
                r = res.isel(channel=k)
                dr = float("nan")
                if ds.sizes.get("time", 1) > 2:
                    try:
                        fr = fatigue_cached(ds, str(ch), fs, cache)
                        dmg = dict(zip(fr["run"].values.tolist(), fr["damage"].values.tolist()))
                        da_ = [dmg[x] for x in ra.tolist() if x in dmg]
                        db_ = [dmg[x] for x in rb.tolist() if x in dmg]
                        if da_ and db_ and np.mean(da_) > 0:
                            dr = float(np.mean(db_) / np.mean(da_))
                    except SpecError:
                        pass
                rows.append([label, other, str(ch), float(r["mean_a"]), float(r["mean_b"]), f"{100.0 * float(r['rel_change_mean']):+.1f} %",
                             float(r["ks_p"]), float(r["mw_p"]), dr])
            if not img and names:
                img = _compare_figure(figs, ds_a, ds_b, str(names[0]), (pops[0], other), label, metric, parent=ds)
    text = (f"<p>Each population is compared with <code>{html.escape(pops[0])}</code> within each grid cell, on the per-run "
            f"<code>{html.escape(str(metric))}</code> (nominal runs left out): relative change of the mean, two-sided KS and "
            "Mann-Whitney p-values (read them with a multiple-comparison correction), and the ratio of mean fatigue damage "
            "(same S-N curve and transfer as the fatigue section).</p>")
    table = _table(["cell", "population", "channel", f"mean {pops[0]}", "mean other", "change of mean", "KS p", "MW p",
                    "damage ratio"], rows)
    return {"title": "Populations compared", "html": text + table + img}


def _compare_figure(figs: FigureWriter, ds_a: xr.Dataset, ds_b: xr.Dataset, ch: str, labels: tuple, cell: str, metric,
                    parent: xr.Dataset | None = None) -> str:
    """The populations' figure of ``ch`` in one cell: the overlaid envelopes over time, or for
    one sample per run (a python-template study) the empirical CDFs of the per-run value."""
    from . import compare as cmp

    if ds_a.sizes.get("time", 1) > 1:
        title = f"{ch}: {labels[0]} vs {labels[1]} ({cell})"
        views = None
        if parent is not None:  # from the study's runs' digests (no history read): the runs the comparison uses
            from .digest import screen_view

            allruns = np.asarray(parent["run"].values)
            views = tuple(screen_view(parent, ch, np.flatnonzero(np.isin(allruns, rel.valid_runs(parent, ch, runs_subset=r).used)))
                          for r in (np.asarray(ds_a["run"].values), np.asarray(ds_b["run"].values)))
        return figs.figure(f"compare_{ch}", spec=lambda: cmp.spec_overlaid_envelopes(ds_a, ds_b, ch, labels, title=title, views=views),
                           png=lambda: cmp.plot_overlaid_envelopes(ds_a, ds_b, ch, labels, title=title))
    (ya, _), (yb, _) = rel.run_metric(ds_a, ch, metric), rel.run_metric(ds_b, ch, metric)
    units = ds_a[ch].attrs.get("units", "")
    xlabel = f"{ch} ({ya.attrs.get('metric', metric)})" + (f" [{units}]" if units else "")
    title = f"{ch}: {labels[0]} vs {labels[1]} ({cell}), empirical CDFs"
    return figs.figure(f"compare_{ch}", spec=lambda: cmp.spec_metric_distributions(ya.values, yb.values, labels, xlabel, title),
                       png=lambda: cmp.plot_metric_distributions(ya.values, yb.values, labels, xlabel=xlabel, title=title))


SECTIONS = ("fatigue", "sensitivity", "reliability", "compare")


def report_sections(ds: xr.Dataset, out_dir: Path | FigureWriter, config: dict | None = None,
                    only: tuple[str, ...] | None = None) -> list[dict]:
    """Fatigue, sensitivity and reliability sections: ``[{"title": str, "html": str}, ...]``.

    Figures are written as PNG into ``out_dir`` (or through the given :class:`FigureWriter`,
    whose pool the caller closes); ``<img>`` paths are relative to the folder of the HTML page,
    ``config["html_dir"]`` (default: the parent of ``out_dir``, as for ``report/figures`` under
    ``report/index.html``). ``config`` is the study's ``[analysis]`` table (module docstring);
    unknown keys raise :class:`SpecError`. Per-channel results (fatigue passes) are computed
    once and shared by the sections. ``only`` (names from :data:`SECTIONS`) computes just those
    (the report computes them in two processes); each section dict carries its ``"key"``.
    """
    cfg = _check_keys(config or {}, _TOP, "")
    own = not isinstance(out_dir, FigureWriter)
    figs = FigureWriter(Path(out_dir), Path(cfg.get("html_dir", Path(out_dir).parent))) if own else out_dir
    cache: dict = {}
    out = []
    try:
        fns = dict(zip(SECTIONS, (fatigue_section, sensitivity_section, reliability_section, populations_section)))
        for key, fn in fns.items():
            if only is not None and key not in only:
                continue
            sec = fn(ds, figs, cfg, cache)
            if sec is not None:
                out.append({**sec, "key": key})
    finally:
        if own:
            figs.close()
    return out
