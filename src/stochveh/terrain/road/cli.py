"""``stochveh road ...``: analyse road files, make synthetic roads, convert and repair files.

Every command is a thin call of a public function of :mod:`stochveh.terrain.road`.
Exit code 2 (one line naming the file and what was expected) for bad input.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from ...errors import SpecError, StochvehError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                  help="Road library: analyze measured roads, make synthetic roads (OpenCRG), convert, repair.")


def _guard(fn):
    @functools.wraps(fn)
    def wrapper(*a, **k):
        from .crg import CrgDamaged

        try:
            return fn(*a, **k)
        except (SpecError, StochvehError, CrgDamaged) as exc:
            typer.echo(f"stochveh: error: {exc}", err=True)
            raise typer.Exit(2)
        except FileNotFoundError as exc:
            typer.echo(f"stochveh: error: {exc.filename or exc}: expected an existing file", err=True)
            raise typer.Exit(2)
        except (ValueError, OSError) as exc:  # a file whose content a reader refused
            typer.echo(f"stochveh: error: {' '.join(str(exc).split())}", err=True)
            raise typer.Exit(2)
    return wrapper


def _si(text: str | None, unit: str, key: str, **checks) -> float | None:
    from ...cli_helpers import quantity

    return quantity(text, unit, key, **checks)


@app.command()
@_guard
def analyze(file: Annotated[Path, typer.Argument(help="Road file: .crg, .rdf, or profile .csv/.txt")],
            out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Folder for the plots (default: beside the file name, ./<stem>_analysis)")] = None,
            offset: Annotated[Optional[list[str]], typer.Option("--offset", help="Lateral offset [m] of a track to analyse, a quantity (e.g. '0.8 m'); repeatable; default: up to 10 long sections")] = None,
            du: Annotated[Optional[str], typer.Option(help="Grid spacing [m] for .rdf meshes (e.g. '5 cm')")] = None,
            segment: Annotated[Optional[str], typer.Option(help="Welch segment length [m] (e.g. '50 m'; default: a quarter of the road, >= 20 m)")] = None,
            repair: Annotated[bool, typer.Option(help="Undo CR-LF damage of a binary OpenCRG file")] = False,
            as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON")] = False,
            plots: Annotated[bool, typer.Option(help="Write the height-map and PSD plots (also those of --export)")] = True,
            export: Annotated[Optional[Path], typer.Option(help="Folder for the statistics a synthesis can reproduce: PSD per track and mean, coherence for every track spacing, marginal and quantile function, sections (CSV + JSON + PNG); 'road make --like' and terrain kind 'like' read it")] = None,
            section: Annotated[Optional[str], typer.Option(help="Section length of the stationarity check with --export (default: a tenth of the road), e.g. '50 m'")] = None,
            trend_cutoff: Annotated[Optional[str], typer.Option(help="With --export: split off a deterministic trend (Gaussian low-pass, half power at this spatial frequency, e.g. '0.16 1/m') and export the residual's statistics too; 'like' then adds the measured trend to synthesised residuals (and to the trend-residual cross term of the PSD)")] = None):
    """Print ISO 8608 class, Gd(n0), waviness, IRI, rms, skewness, kurtosis; write plots."""
    from .analyze import analyze_road, plot_analysis
    from .files import load_road

    du_m = _si(du, "m", "--du", positive=True, what="grid spacing")
    seg = _si(segment, "m", "--segment", positive=True, what="segment length")
    sec_len = _si(section, "m", "--section", positive=True, what="section length")
    n_trend = _si(trend_cutoff, "1/m", "--trend-cutoff", positive=True, what="spatial frequency")
    offs = [_si(o, "m", "--offset") for o in offset] if offset else None
    road = load_road(file, du=du_m, repair=repair)
    for o in offs or []:
        if not road.v[0] <= o <= road.v[-1]:
            raise SpecError("<command line>", "--offset", f"a lateral offset on the road ({road.v[0]:g} m .. "
                            f"{road.v[-1]:g} m for {file.name})", o)
    if seg is not None and seg > road.length:
        raise SpecError("<command line>", "--segment", f"a segment no longer than the road ({road.length:g} m)", segment)
    if sec_len is not None and sec_len > road.length:
        raise SpecError("<command line>", "--section", f"a section no longer than the road ({road.length:g} m)", section)
    res = analyze_road(road, offsets=offs, segment_length=seg)
    summary = {k: (None if isinstance(v, float) and v != v else v) for k, v in res.summary().items()}  # NaN: null
    if as_json:
        typer.echo(json.dumps(summary, indent=1))
    else:
        typer.echo(f"{file.name}: {road.nu} x {road.nv} grid, {res.length:.2f} m long, "
                   f"{len(res.tracks)} track(s) analysed")
        typer.echo(f"  ISO 8608 class   {res.road_class}")
        typer.echo(f"  Gd(n0)           {res.gd_n0 * 1e6:.4g}e-6 m^3 at n0 = 0.1 cycles/m")
        typer.echo(f"  waviness w       {res.waviness:.3f}   (fit over {res.band[0]:.3g}..{res.band[1]:.3g} cycles/m)")
        if res.iri_mean == res.iri_mean:  # not NaN
            typer.echo(f"  IRI              {res.iri_mean:.3f} m/km (max over tracks {res.iri_max:.3f})")
        else:
            typer.echo(f"  IRI              n/a ({res.iri_note})")
        typer.echo(f"  rms              {res.rms * 1000:.3f} mm")
        typer.echo(f"  skewness         {res.skewness:.3f}")
        typer.echo(f"  kurtosis         {res.kurtosis:.3f}")
        for w in res.warnings:
            typer.echo(f"  warning: {w}")
    if plots:
        folder = out or Path(f"{file.stem}_analysis")
        for p in plot_analysis(road, res, folder, stem=file.stem):
            typer.echo(f"  wrote {p}")
    if export is not None:
        from .statistics import export_statistics, plot_statistics, road_statistics

        try:
            stats = road_statistics(road, offsets=offs, segment_length=seg, section_length=sec_len, source=file,
                                    trend_cutoff=n_trend)
        except ValueError as exc:
            raise SpecError(file, "--export", str(exc)) from None
        written = export_statistics(stats, export)
        if plots:  # --no-plots: the CSV/JSON statistics only
            written += plot_analysis(road, res, export, stem=file.stem)
            written += plot_statistics(stats, export, stem=file.stem)
        typer.echo(f"  exported {len(written)} files to {export}: PSD ({stats.n.size} frequencies x "
                   f"{stats.offsets.size} tracks), coherence ({stats.spacings.size} spacings), marginal, "
                   f"{stats.section_rms.size} sections (rms cov {stats.stationarity_cov:.2f})")


@app.command()
@_guard
def make(out: Annotated[Path, typer.Argument(help="Output OpenCRG file (.crg)")],
         road_class: Annotated[str, typer.Option("--class", help="ISO 8608 class A..H")] = "C",
         gd_n0: Annotated[Optional[str], typer.Option(help="Gd(n0) [m^3] at n0 = 0.1 cycles/m instead of a class (e.g. '256e-6 m^3')")] = None,
         waviness: Annotated[float, typer.Option(help="PSD waviness w [-] (> 0)")] = 2.0,
         length: Annotated[str, typer.Option(help="Road length [m], a quantity (e.g. '200 m')")] = "200 m",
         width: Annotated[str, typer.Option(help="Road width [m]")] = "4 m",
         tracks: Annotated[int, typer.Option(help="Parallel track lines (long sections), >= 2")] = 10,
         dx: Annotated[str, typer.Option(help="Grid spacing along the road [m]")] = "5 cm",
         correlation: Annotated[str, typer.Option(help="LC | HC | isotropic | exponential")] = "LC",
         correlation_length: Annotated[Optional[str], typer.Option(help="Correlation length [m] for 'exponential'")] = None,
         skewness: Annotated[float, typer.Option(help="Target skewness [-] (positive: bumps)")] = 0.0,
         kurtosis: Annotated[float, typer.Option(help="Target kurtosis [-] (3: Gaussian; >= 3)")] = 3.0,
         obstacle_rate: Annotated[str, typer.Option(help="Obstacles per metre [1/m]")] = "0 1/m",
         obstacle_height: Annotated[str, typer.Option(help="Mean obstacle height [m]")] = "3 cm",
         hills: Annotated[str, typer.Option(help="Centreline elevation std [m] (topography)")] = "0 m",
         curvature: Annotated[str, typer.Option(help="Centreline curvature std [1/m]")] = "0 1/m",
         lead_in: Annotated[str, typer.Option(help="Smooth lead-in length [m]")] = "5 m",
         seed: Annotated[int, typer.Option(help="Random seed (>= 0)")] = 0,
         fmt: Annotated[str, typer.Option("--format", help="OpenCRG encoding: KRBI | KDBI | LRFI | LDFI")] = "KRBI",
         like: Annotated[Optional[Path], typer.Option(help="A measured road file or a 'road analyze --export' folder: synthesise a statistically equivalent realisation (its PSD, marginal, coherence, sections); --length/--dx/--tracks/--width default to the measurement's")] = None,
         stationary: Annotated[bool, typer.Option(help="With --like: no measured section levels (a stationary road)")] = False,
         gaussian: Annotated[bool, typer.Option(help="With --like: Gaussian marginal instead of the measured one")] = False,
         like_method: Annotated[str, typer.Option("--like-method", help="With --like: iaaft (amplitude-adjusted: exact marginal, measured PSD) | translation")] = "iaaft",
         trend: Annotated[bool, typer.Option(help="With --like: add the measured trend when the statistics carry one (road analyze --trend-cutoff)")] = True,
         psd_file: Annotated[Optional[Path], typer.Option(help="Target PSD: a CSV (n [cycles/m], G_d [m^3], e.g. psd.csv of --export) or a road file whose measured PSD is used; overrides --class/--gd-n0")] = None,
         section_classes: Annotated[Optional[str], typer.Option(help="Non-stationary sections: ISO 8608 classes, comma separated (e.g. 'B,D,C')")] = None,
         section_lengths: Annotated[Optional[str], typer.Option(help="Lengths [m] of those sections, comma separated (e.g. '100 m,200 m,100 m'; the last one extends to the end)")] = None,
         transition: Annotated[str, typer.Option(help="Blend length [m] between sections")] = "10 m",
         n_min: Annotated[Optional[str], typer.Option(help="Lowest spatial frequency synthesised [1/m] (e.g. '0.011 1/m')")] = None,
         n_max: Annotated[Optional[str], typer.Option(help="Highest spatial frequency synthesised [1/m] (default: Nyquist 1/(2 dx), or the measured band with --like)")] = None):
    """Synthesise a road and write it as an OpenCRG file."""
    from ...cli_helpers import choice, count, number, quantity_list
    from .crg import FORMATS

    fmt = choice(fmt, "--format", FORMATS, case=False)  # before any synthesis
    if out.suffix.lower() != ".crg":
        raise SpecError("<command line>", "OUT", "an output file name ending in .crg", str(out))
    count(seed, "--seed", minimum=0)
    if like is not None:
        like_method = choice(like_method, "--like-method", ("iaaft", "translation"))
        _make_like(out, like, stationary=stationary, gaussian=gaussian, length=length, width=width, tracks=tracks,
                   dx=dx, n_min=n_min, n_max=n_max, lead_in=lead_in, seed=seed, fmt=fmt, correlation=correlation,
                   method=like_method, trend=trend)
        return
    from . import iso8608
    from .crg import write_crg
    from .synthesis import (COHERENCE_PRESETS, ObstacleSpec, RoadSpec, RoadSpecError, TargetPsd, TopographySpec,
                            check_road_spec, make_road)

    if correlation in COHERENCE_PRESETS:
        coh, lc = COHERENCE_PRESETS[correlation]["coherence"], COHERENCE_PRESETS[correlation]["correlation_length"]
    elif correlation in ("isotropic", "exponential"):
        coh = correlation
        lc = _si(correlation_length, "m", "--correlation-length", positive=True, what="length") or 0.0
    else:
        raise SpecError("<command line>", "--correlation", "LC, HC, isotropic or exponential", correlation)
    sec_cls: tuple = ()
    sec_len: tuple = ()
    if section_classes or section_lengths:
        if not (section_classes and section_lengths):
            raise SpecError("<command line>", "--section-classes/--section-lengths", "both, with as many lengths as classes")
        classes = [c.strip().upper() for c in section_classes.split(",")]
        for c in classes:
            choice(c, "--section-classes", list(iso8608.CLASSES))
        sec_cls = tuple(iso8608.class_gd(c) for c in classes)
        sec_len = tuple(quantity_list(section_lengths, "m", "--section-lengths", positive=True, what="length"))
        if len(sec_len) != len(sec_cls):
            raise SpecError("<command line>", "--section-lengths", f"{len(sec_cls)} positive lengths (one per class)",
                            section_lengths)
    lo = _si(n_min, "1/m", "--n-min", positive=True, what="spatial frequency")
    hi = _si(n_max, "1/m", "--n-max", positive=True, what="spatial frequency")
    if lo is not None and hi is not None and not lo < hi:
        raise SpecError("<command line>", "--n-max", f"a spatial frequency above --n-min ({lo:g} 1/m)", n_max)
    if psd_file is not None:
        try:
            psd = _psd_from_file(psd_file)
        except ValueError as exc:
            raise SpecError(psd_file, "", f"a PSD table or a road file ({exc})") from None
    else:
        gd = _si(gd_n0, "m^3", "--gd-n0", positive=True, what="Gd(n0)")
        if gd is None:
            road_class = choice(road_class.upper(), "--class", list(iso8608.CLASSES))
            gd = iso8608.class_gd(road_class)
        number(waviness, "--waviness", minimum=0.0, strict_minimum=True, what="waviness")
        psd = TargetPsd(gd, waviness)
    extra = {}
    if lo is not None:
        extra["n_min"] = lo
    if hi is not None:
        extra["n_max"] = hi
    if sec_cls:
        extra.update(section_lengths=sec_len, section_gd=sec_cls,
                     transition=_si(transition, "m", "--transition", nonnegative=True, what="length"))
    spec = RoadSpec(**extra, length=_si(length, "m", "--length", positive=True, what="length"),
                    width=_si(width, "m", "--width", positive=True, what="width"),
                    tracks=count(tracks, "--tracks", minimum=2, what="number of track lines"),
                    du=_si(dx, "m", "--dx", positive=True, what="grid spacing"), psd=psd,
                    coherence=coh, correlation_length=lc,
                    skewness=number(skewness, "--skewness", what="skewness"),
                    kurtosis=number(kurtosis, "--kurtosis", minimum=3.0, what="kurtosis"),
                    obstacles=ObstacleSpec(rate=_si(obstacle_rate, "1/m", "--obstacle-rate", nonnegative=True, what="rate"),
                                           height=_si(obstacle_height, "m", "--obstacle-height", nonnegative=True,
                                                      what="height")),
                    topography=TopographySpec(elevation_std=_si(hills, "m", "--hills", nonnegative=True, what="std"),
                                              curvature_std=_si(curvature, "1/m", "--curvature", nonnegative=True,
                                                                what="std")),
                    lead_in=_si(lead_in, "m", "--lead-in", nonnegative=True, what="length"))
    try:
        check_road_spec(spec)
    except RoadSpecError as exc:
        option = _MAKE_OPTIONS.get(exc.field, "--" + exc.field.split(".")[-1].replace("_", "-"))
        raise SpecError("<command line>", option, exc.expected, exc.got) from None
    try:
        road = make_road(spec, seed)
    except ValueError as exc:
        raise SpecError("<command line>", "make", str(exc)) from None
    write_crg(road, out, fmt=fmt)
    typer.echo(f"wrote {out}: {road.nu} x {road.nv} grid, {road.length:.1f} m x {road.v[-1] - road.v[0]:.2f} m, {fmt}")


#: RoadSpec field -> option of `road make`
_MAKE_OPTIONS = {"du": "--dx", "gd_n0": "--gd-n0", "obstacles.rate": "--obstacle-rate",
                 "obstacles.height": "--obstacle-height", "topography.amplitude": "--hills",
                 "topography.curvature": "--curvature", "lead_in": "--lead-in",
                 "correlation_length": "--correlation-length", "n_min": "--n-min", "n_max": "--n-max",
                 "transition": "--transition", "sections": "--section-lengths"}


def _psd_from_file(path: Path):
    """A tabulated target PSD from a CSV (n, G_d; further columns ignored) or a road file."""
    from .synthesis import TargetPsd

    if not path.is_file():
        raise SpecError("<command line>", "--psd-file", "an existing CSV or road file", str(path))
    if path.suffix.lower() in (".crg", ".rdf"):
        from .analyze import analyze_road
        from .files import load_road

        res = analyze_road(load_road(path, repair=True))
        return TargetPsd(table=(res.n, res.psd))
    from .files import read_profile_table

    n, g = read_profile_table(path)
    return TargetPsd(table=(n, g[0]))


def _make_like(out: Path, source: Path, *, stationary: bool, gaussian: bool, length: str, width: str, tracks: int,
               dx: str, n_min, n_max, lead_in: str, seed: int, fmt: str, correlation: str, method: str = "iaaft",
               trend: bool = True) -> None:
    """``road make --like``: options left at their defaults follow the measurement."""
    import numpy as np

    from .crg import write_crg
    from .like import LikeSpec, make_like
    from .statistics import load_statistics

    if not source.exists():
        raise SpecError("<command line>", "--like", "an existing road file or 'road analyze --export' folder", str(source))
    stats = load_statistics(source)
    defaults = {"length": "200 m", "width": "4 m", "tracks": 10, "dx": "5 cm", "lead_in": "5 m", "correlation": "LC"}
    ln = _si(length, "m", "--length") if length != defaults["length"] else None
    step = _si(dx, "m", "--dx") if dx != defaults["dx"] else None
    for key, val in (("--length", ln), ("--dx", step)):
        if val is not None and not val > 0:
            raise SpecError("<command line>", key, "a positive length", val)
    offsets = None
    if tracks != defaults["tracks"] or width != defaults["width"]:
        w = _si(width, "m", "--width")
        if tracks < 2 or not w > 0:
            raise SpecError("<command line>", "--tracks/--width", "at least 2 tracks over a positive width", (tracks, width))
        offsets = np.linspace(-0.5 * w, 0.5 * w, tracks)
    coh = "measured" if correlation == defaults["correlation"] else correlation
    if coh not in ("measured", "LC", "HC"):
        raise SpecError("<command line>", "--correlation", "LC or HC with --like (default: the measured coherence)", correlation)
    spec = LikeSpec(length=ln, du=step, offsets=offsets, n_min=_si(n_min, "1/m", "--n-min"), n_max=_si(n_max, "1/m", "--n-max"),
                    marginal="gaussian" if gaussian else "measured", coherence=coh,
                    sections="stationary" if stationary else "measured",
                    lead_in=_si(lead_in, "m", "--lead-in") if lead_in != defaults["lead_in"] else 0.0,
                    method=method, trend="measured" if trend else "none")
    try:
        road = make_like(stats, spec, seed)
    except ValueError as exc:
        raise SpecError("<command line>", "--like", str(exc)) from None
    write_crg(road, out, fmt=fmt)
    typer.echo(f"wrote {out}: {road.nu} x {road.nv} grid, {road.length:.1f} m x {road.v[-1] - road.v[0]:.2f} m, {fmt}, "
               f"like {stats.name} (seed {seed})")


@app.command()
@_guard
def convert(src: Annotated[Path, typer.Argument(help="Road file: .crg, .rdf or profile .csv")],
            dst: Annotated[Path, typer.Argument(help="Output: .crg (OpenCRG), .rdf (3-D mesh) or .csv (centre profile)")],
            du: Annotated[Optional[str], typer.Option(help="Grid spacing [m] when reading .rdf (e.g. '5 cm')")] = None,
            fmt: Annotated[str, typer.Option("--format", help="OpenCRG encoding of a .crg output: KRBI | KDBI | LRFI | LDFI")] = "KRBI",
            repair: Annotated[bool, typer.Option(help="Undo CR-LF damage of a binary OpenCRG input")] = False):
    """Convert between road formats (mesh -> grid by rasterisation)."""
    from .crg import write_crg
    from .files import load_road, write_profile
    from .mesh import grid_to_mesh
    from .rdf import write_rdf

    from ...cli_helpers import choice
    from .crg import FORMATS

    fmt = choice(fmt, "--format", FORMATS, case=False)
    ext = dst.suffix.lower()
    if ext not in (".crg", ".rdf", ".csv", ".txt"):
        raise SpecError("<command line>", "DST", "a .crg, .rdf or .csv file name", str(dst))
    road = load_road(src, du=_si(du, "m", "--du", positive=True, what="grid spacing"), repair=repair)
    if ext == ".crg":
        write_crg(road, dst, fmt=fmt)
    elif ext == ".rdf":
        write_rdf(grid_to_mesh(road), dst)
    elif ext in (".csv", ".txt"):
        s, h = road.track(0.0)
        write_profile(dst, s, h)
    else:
        raise SpecError("<command line>", "DST", "a .crg, .rdf or .csv file name", str(dst))
    typer.echo(f"wrote {dst}")


@app.command()
@_guard
def repair(src: Annotated[Path, typer.Argument(help="Binary OpenCRG file damaged by a CR-LF -> LF conversion")],
           dst: Annotated[Path, typer.Argument(help="Repaired copy")]):
    """Re-insert the CR bytes a text-mode transfer removed from a binary OpenCRG file."""
    from .crg import repair_line_endings

    n = repair_line_endings(src, dst)
    typer.echo(f"wrote {dst}: {n} byte(s) re-inserted")
