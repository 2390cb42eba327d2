"""report/index.html: study summary, design table, failed runs with reasons, figures, analysis."""

from __future__ import annotations

import html
import json
import time
import traceback
from pathlib import Path

from ..folder import atomic_write


def _table(header: list[str], rows: list[list], cls: str = "") -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    head = f"<thead><tr>{h}</tr></thead>" if any(str(c) for c in header) else ""
    return f'<div class="tbl"><table class="{cls}">{head}<tbody>{body}</tbody></table></div>'


def _num(text: str):
    """A design.csv cell as a number when it is one (shown with 6 significant digits)."""
    try:
        return float(text) if any(ch in text for ch in ".eE") else int(text)
    except ValueError:
        return text


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def preload(figures: str = "interactive"):
    """Import what :func:`write_report` needs (xarray and pandas, the analysis sections, scipy's
    quantile functions; matplotlib for PNG figures) in a daemon thread, and return the thread.

    ``stochveh run`` calls it when a report will follow the runs: the imports (about 0.35 s of
    CPU) are done while the parent process waits for its run workers, instead of on the report's
    critical path. Run workers are separate processes (spawned, or forked from the fork server,
    never from this process), so a thread here cannot hold an import lock in a worker. An import
    that fails here is left to fail where the report imports the module (with its message)."""
    import threading

    def work() -> None:
        import importlib

        names = ["stochveh.results.store", "stochveh.results.chunkio", "numcodecs.blosc", "numcodecs.zstd",
                 "stochveh.analysis.sections", "stochveh.analysis.digest", "stochveh.report.plots", "stochveh.figspec",
                 "scipy.special"]
        if figures != "interactive":
            names.append("matplotlib.figure")
        for name in names:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 - reported by the report's own import
                return

    global _PRELOAD
    t = threading.Thread(target=work, name="stochveh-report-preload", daemon=True)
    t.start()
    _PRELOAD = t
    return t


_PRELOAD = None  # the preload thread; write_report waits for it (it forks: no import may be half done)


def figure_mode(manifest: dict, figures: str | None = None) -> str:
    """The report's figure mode: ``figures`` when given, else the study's ``[outputs] figures``,
    else ``"interactive"``."""
    return figures or (manifest.get("outputs") or {}).get("figures") or "interactive"


def report_key(study_dir: Path | str, channels: list[str] | None = None, figures: str | None = None) -> str:
    """Hash of everything the report shows: the catalog (status, checksum, error, wall time of
    every run), the study's manifest (design, factors, outputs and analysis settings), the
    requested channels, the figure mode (:func:`figure_mode`) and the package's sources (any
    code change redraws). Equal keys mean the report on disk is current."""
    import hashlib
    import sqlite3

    study_dir = Path(study_dir)
    h = hashlib.sha256()
    raw = (study_dir / "study.json").read_bytes()
    h.update(raw)
    h.update(json.dumps(channels).encode())
    try:
        h.update(figure_mode(json.loads(raw), figures).encode())
    except (ValueError, AttributeError):
        h.update(str(figures).encode())
    try:
        con = sqlite3.connect(f"file:{study_dir / 'catalog.sqlite'}?mode=ro", uri=True)
        try:
            for row in con.execute("SELECT idx, hash, status, error, checksum, wall, scalars FROM runs ORDER BY idx"):
                h.update(repr(row).encode())
        finally:
            con.close()
    except sqlite3.Error as exc:  # missing or damaged: the report shows the status rebuilt from the results
        h.update(f"catalog: {exc}".encode())
    # every chunk file's size and time: a chunk damaged since the last report is verified again
    chunks = study_dir / "results.zarr" / "data" / "c"
    if chunks.is_dir():
        for p in sorted(chunks.rglob("*")):
            st = p.stat()
            h.update(f"{p.relative_to(chunks)}:{st.st_size}:{st.st_mtime_ns};".encode())
    for rec in sorted((study_dir / "runs").glob("r*/done.json")):
        h.update(f"{rec.parent.name}:{rec.stat().st_mtime_ns};".encode())
    root = Path(__file__).resolve().parents[1]
    for src in sorted(root.rglob("*.py")):
        st = src.stat()
        h.update(f"{src.relative_to(root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


_KEY_FILE = ".report_key"


def write_report(study_dir: Path | str, channels: list[str] | None = None, *, force: bool = False, jobs: int | None = None,
                 figures: str | None = None) -> Path:
    """Write the figures and ``report/index.html``; returns the path of index.html.

    The report is keyed by :func:`report_key`: when ``report/index.html`` was written for the
    same key (nothing new in the store, same settings and code) nothing is written and the
    existing page is returned (``force=True`` redraws). Otherwise the store is read once
    (:func:`stochveh.results.store.load_channels`), every statistic is computed once per group
    and channel. ``figures`` (default: the study's ``[outputs] figures``, else ``"interactive"``)
    chooses plotly.js figures that the page draws (:mod:`stochveh.figspec`), matplotlib PNGs
    drawn by ``jobs`` worker processes (default: up to 2) while the analysis goes on, or both."""
    from ..folder import read_manifest

    study_dir = Path(study_dir)
    manifest = read_manifest(study_dir)  # not a study folder, or a damaged study.json: one line
    mode = figure_mode(manifest, figures)
    rep = study_dir / "report"
    out = rep / "index.html"
    key = report_key(study_dir, channels, mode)
    if not force and out.exists() and (rep / _KEY_FILE).exists() and (rep / _KEY_FILE).read_text().strip() == key:
        return out
    if _PRELOAD is not None:
        _PRELOAD.join()
    from ..analysis.sections import FigureWriter
    from ..results.store import open_study

    started = time.time_ns()
    ds = open_study(study_dir, lazy=True)  # histories read only if something needs them (PNG figures)
    figs = rep / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    from ..analysis.digest import install, load_digests, template_analysis_channels
    from ..analysis.reliability import cached_analysis

    writer = FigureWriter(figs, rep, jobs=jobs, mode=mode)
    if mode != "interactive":
        ds = ds.load()  # the PNG figure workers get the histories
    writer.share(ds)
    try:
        with cached_analysis(ds):  # the report only reads ds: per-run scalars etc. computed once
            install(ds, load_digests(study_dir, ds, template_analysis_channels(manifest)))  # what the runs' digests hold
            page = _page(study_dir, manifest, ds, channels, figs, writer)
            writer.close()
    finally:
        writer.close()
    if writer.specs:
        from ..figspec import LOADER_JS, install_plotly_js

        install_plotly_js(rep)
        page = page.replace("</body>", f'<script src="plotly.min.js"></script><script>{LOADER_JS}</script>\n</body>')
    keep = {p.name for p in writer.written}
    for old in [*figs.glob("*.png"), *figs.glob("*.js")]:  # figures of an earlier report that this one does not show
        try:
            if old.name not in keep and old.stat().st_mtime_ns < started:
                old.unlink()
        except OSError:
            pass
    atomic_write(out, page)
    atomic_write(rep / _KEY_FILE, key + "\n")
    return out


def _page(study_dir: Path, manifest: dict, ds, channels, figs: Path, writer) -> str:
    import numpy as np

    from ..analysis.reliability import run_groups
    from ..analysis.stats import run_scalars, valid_runs
    from ..results.store import safe_file_name
    from .plots import channel_spec, plot_channel

    outputs = manifest.get("outputs", {})
    names = channels or [c["name"] for c in manifest["channels"]]
    status = ds["status"].values
    counts = {s: int((status == s).sum()) for s in ("done", "failed", "pending", "running", "damaged")}
    parts = [f"<h1>Study {html.escape(manifest['name'])}</h1>"]
    if manifest.get("description"):
        parts.append(f"<p>{html.escape(manifest['description'])}</p>")
    wall = ds["wall_time"].values
    summary = [
        ["template", manifest["template"]], ["terrain", manifest.get("terrain_kind", "")],
        ["runs", manifest["n_runs"]], ["done", counts["done"]], ["failed", counts["failed"]],
        ["pending", counts["pending"] + counts["running"] + counts["damaged"]], ["design", f"{manifest['design_method']} {manifest['design_options']}"],
        ["populations", ", ".join(manifest.get("populations", []))],
        ["grid", "; ".join(f"{k} = {v}" for k, v in manifest.get("grid", {}).items()) or "none"],
        ["seed", manifest["seed"]], ["study hash", manifest["study_hash"]], ["stochveh", manifest["stochveh_version"]],
        ["output rate", f"{manifest['output_rate']:g} Hz"],
        ["total run time", f"{np.nansum(wall):.2f} s (sum over runs)" if np.isfinite(wall).any() else "-"],
        ["report written", time.strftime("%Y-%m-%d %H:%M:%S")],
        ["per-run values", "multipliers of the nominal (kind multiply) or SI values (kind absolute); the SI values applied are "
                           "in exports/table.csv (stochveh export --format table) and open_study's parameter_value"],
    ]
    parts.append("<h2>Summary</h2>" + _table(["", ""], summary, "kv"))
    if manifest["factors"]:
        parts.append("<h2>Factors</h2>" + _table(["column", "paths", "kind", "distribution", "tags"],
                     [[f["name"], ", ".join(f["paths"]), f["kind"], f["dist"], ", ".join(f["tags"])] for f in manifest["factors"]]))
    # design table (first rows) ---------------------------------------------------------------
    import csv

    try:
        with open(study_dir / "design.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        shown = rows[1:101]
        table = _table(rows[0][:-1] + ["status"], [[_num(c) for c in r[:-1]] + [status[int(r[0])]] for r in shown], "design")
    except (OSError, UnicodeDecodeError, csv.Error, ValueError, IndexError) as exc:
        rows, table = [[], *range(manifest["n_runs"])], (f"<p class='err'>design.csv cannot be read ({html.escape(type(exc).__name__)}); "
                                                         f"<code>stochveh repair</code> writes it again.</p>")
    parts.append(f"<h2>Design</h2><p>{len(rows) - 1} runs; full table in <code>design.csv</code>"
                 f"{' (first 100 shown)' if len(rows) > 101 else ''}.</p>" + table)
    # failures ---------------------------------------------------------------------------------
    failed = np.flatnonzero(status == "failed")
    if failed.size:
        parts.append(f"<h2>Failed runs ({failed.size})</h2><p>Failed runs are excluded from every statistic below.</p>"
                     + _table(["run", "reason"], [[int(i), ds["error"].values[i]] for i in failed], "fail"))
    damaged = np.flatnonzero(status == "damaged")
    if damaged.size:
        parts.append(f"<h2>Damaged results ({damaged.size})</h2><p>These runs are not done: their stored results fail "
                     "their checksum and are excluded below; <code>stochveh resume</code> runs them again.</p>"
                     + _table(["run", "reason"], [[int(i), ds["error"].values[i]] for i in damaged], "fail"))
    hooks = manifest.get("template_hooks")
    tpl = None
    if isinstance(hooks, dict) and not hooks.get("report_sections"):  # study.json says all the report needs
        default_channels = hooks.get("analysis_channels")
    else:
        try:
            from ..vehicles.base import get_template

            tpl = get_template(manifest["template"])
        except Exception:  # noqa: BLE001 - a template that cannot be loaded here only loses its own section
            tpl = None
        default_channels = getattr(tpl, "analysis_channels", lambda _p: None)(None) if tpl is not None else None
    pct, max_runs = outputs.get("percentiles", [5, 95]), outputs.get("max_plot_runs", 200)
    plotted = [ch for ch in names if ch in ds and outputs.get("plots", True) and valid_runs(ds, ch).size]
    analysis = _Analysis.start(ds, manifest, default_channels, figs, writer, plotted, pct, max_runs) if counts["done"] else None
    theirs_specs = analysis.spec_channels if analysis is not None else ()
    # channels ---------------------------------------------------------------------------------
    parts.append("<h2>Channels</h2>")
    groups = run_groups(ds)
    multi = len(groups) > 1
    for ch in names:
        if ch not in ds:
            continue
        idx = valid_runs(ds, ch)
        unit = ds[ch].attrs.get("units", "")
        parts.append(f"<h3>{html.escape(ch)} [{html.escape(unit)}]</h3><p>{html.escape(ds[ch].attrs.get('description', ''))}"
                     f" — {idx.size} runs with finite values.</p>")
        if idx.size and outputs.get("plots", True):
            if writer.mode in ("interactive", "both"):
                if ch in theirs_specs:  # drawn by the forked process: its HTML is put here when it is back
                    parts.append(_SpecSlot(ch))
                else:
                    parts.append(writer.add_spec(channel_spec(ds, ch, pct, max_runs), f"{safe_file_name(ch)}_runs"))
            if writer.mode in ("png", "both"):
                for p in plot_channel(ds, ch, figs, pct, max_runs, writer=writer):
                    parts.append(f'<img src="figures/{html.escape(p.name, quote=True)}" alt="{html.escape(p.stem, quote=True)}">')
        if idx.size:
            sc = run_scalars(ds, ch, keys=("peak", "rms"))  # the two the table shows
            rows = []
            for label, gruns in groups:
                gi = idx[np.isin(np.asarray(ds["run"].values)[idx], gruns)]
                if not gi.size:
                    continue
                for name, key in (("peak |x|", "peak"), ("rms", "rms")):
                    v = sc[key].values[gi]
                    rows.append(([label] if multi else []) + [name, int(gi.size), v.min(), v.mean(), v.max(),
                                                              v.std(ddof=1) if v.size > 1 else 0.0])
            note = (f"<p>Per-run scalars per group ({len(groups)} groups: population x grid cell; the nominal run of each "
                    "group is included).</p>" if multi else "")
            parts.append(note + _table((["group"] if multi else []) + ["per-run scalar", "runs", "min", "mean", "max", "std"], rows))
    # template-specific sections (e.g. the tracked vehicle's thesis Chapter 7 figures) ----------
    if tpl is not None and hasattr(tpl, "report_sections") and counts["done"]:
        try:
            for sec in tpl.report_sections(study_dir, figs):
                parts.append(f"<h2>{html.escape(sec['title'])}</h2>{sec['html']}")
        except Exception as exc:
            parts.append(f"<h2>{html.escape(manifest['template'])}</h2><p class='err'>template section failed: "
                         f"{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</p>")
    # analysis sections (fatigue, sensitivity, reliability, compare) ----------------------------
    # (interactive figures: fatigue and reliability are computed in a forked process meanwhile)
    if analysis is not None:
        try:
            secs = list(analysis.mine())
            secs += analysis.theirs()
            order = {k: i for i, k in enumerate(analysis.keys)}
            for sec in sorted(secs, key=lambda s: order.get(s.get("key"), 99)):
                parts.append(f"<h2>{html.escape(sec['title'])}</h2>{sec['html']}")
        except Exception as exc:  # the report still shows everything else, and says what failed
            parts.append(f"<h2>Analysis</h2><p class='err'>analysis failed: {html.escape(type(exc).__name__)}: "
                         f"{html.escape(str(exc))}</p><pre>{html.escape(traceback.format_exc(limit=3))}</pre>")
        finally:
            analysis.close()
        got = analysis.spec_html  # the channel figures the fork drew; any it did not are drawn here
        parts = [(got.get(p.channel) or writer.add_spec(channel_spec(ds, p.channel, pct, max_runs),
                                                       f"{safe_file_name(p.channel)}_runs"))
                 if isinstance(p, _SpecSlot) else p for p in parts]
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(manifest['name'])} — stochveh report</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:0.85em}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}
th{{background:#f0f0f0}}table.kv td:first-child{{font-weight:600;text-align:left}}table.fail td{{text-align:left}}
img{{max-width:100%;display:block;margin:0.5em 0}}div.plot{{width:100%;margin:0.5em 0}}h2{{border-bottom:2px solid #ddd;margin-top:2em}}.err{{color:#b00}}
div.tbl{{overflow-x:auto}}</style></head><body>
{''.join(parts)}
</body></html>"""
    return page


_FORKED: dict = {}


class _SpecSlot:
    """The place of a channel figure that the forked analysis process draws."""

    def __init__(self, channel: str):
        self.channel = channel


class _Analysis:
    """The report's analysis sections (:func:`stochveh.analysis.sections.report_sections`). With
    interactive figures and more than one core, fatigue and reliability are computed in a forked
    process (it inherits the loaded Dataset; nothing is copied) while this process builds the
    channel figures, sensitivity and the comparison; each side writes its own figure files. With
    PNG figures the figure workers already use the cores, so everything runs here."""

    def __init__(self, ds, cfg, writer, split, plotted=(), pct=(5, 95), max_runs=200):
        import sys

        from ..analysis.sections import SECTIONS

        self.ds, self.cfg, self.writer = ds, cfg, writer
        self.keys = SECTIONS
        self.pool = self.future = None
        self.here = SECTIONS
        self.spec_channels: tuple = ()
        self.spec_html: dict = {}
        if split:
            # Fatigue, reliability and the comparison take about as long as the sensitivity section
            # once scipy.special is imported (by the preload of `stochveh run`); then the fork also
            # draws every second channel figure, so that both processes finish together. When the
            # fork must import scipy.special first (a separate `stochveh report`), that import is
            # its share of the channel figures.
            warm = "scipy.special" in sys.modules
            spec_channels = tuple(plotted[1::2]) if warm and writer.mode == "interactive" else ()
            try:
                import multiprocessing as mp
                from concurrent.futures import ProcessPoolExecutor

                from ..analysis.reliability import memo_get

                _FORKED["ds"] = ds
                _FORKED["digests"] = memo_get(ds, ("digests",))
                self.pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
                self.future = self.pool.submit(_forked_sections, cfg, str(writer.out_dir), str(writer.html_dir),
                                               writer.mode, ("fatigue", "reliability", "compare"),
                                               spec_channels, tuple(pct), max_runs)
                self.here = ("sensitivity",)  # the comparison's damage ratios reuse the fork's fatigue pass
                self.spec_channels = spec_channels
            except (OSError, ValueError, ImportError):
                self.pool = self.future = None
            finally:
                _FORKED.clear()

    @classmethod
    def start(cls, ds, manifest, default_channels, figs, writer, plotted=(), pct=(5, 95), max_runs=200):
        try:
            from ..analysis.sections import report_sections  # noqa: F401
        except ModuleNotFoundError:
            return None
        cfg = dict(manifest.get("analysis") or {})
        if "channels" not in cfg and default_channels:  # the template's default analysis channels
            picked = [c for c in default_channels if c in ds]
            if picked:
                cfg["channels"] = picked
        cfg["html_dir"] = str(figs.parent)
        split = writer.mode == "interactive" and writer.jobs > 1
        return cls(ds, cfg, writer, split, plotted, pct, max_runs)

    def mine(self) -> list[dict]:
        from ..analysis.sections import report_sections

        return report_sections(self.ds, self.writer, self.cfg, only=self.here)

    def theirs(self) -> list[dict]:
        if self.future is None:
            return []
        secs, written, specs, spec_html = self.future.result()
        self.writer.written.extend(Path(p) for p in written)
        self.writer.specs.extend(specs)
        self.spec_html = spec_html
        return secs

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


def _forked_sections(cfg, out_dir, html_dir, mode, only, spec_channels=(), pct=(5, 95), max_runs=200):
    from ..analysis.digest import install
    from ..analysis.reliability import cached_analysis
    from ..analysis.sections import FigureWriter, report_sections
    from ..results.store import safe_file_name
    from .plots import channel_spec

    ds, dg = _FORKED["ds"], _FORKED.get("digests")
    writer = FigureWriter(Path(out_dir), Path(html_dir), jobs=1, mode=mode)
    spec_html = {}
    try:
        with cached_analysis(ds):
            if dg is not None:
                install(ds, dg)
            for ch in spec_channels:
                spec_html[ch] = writer.add_spec(channel_spec(ds, ch, pct, max_runs), f"{safe_file_name(ch)}_runs")
            secs = report_sections(ds, writer, cfg, only=only)
    finally:
        writer.close()
    return secs, [str(p) for p in writer.written], list(writer.specs), spec_html
