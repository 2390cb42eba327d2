"""The ``stochveh`` command. Every command is a thin call of a public function (STYLE.md rule 11).

Exit codes: 0 success; 1 the study ran but some runs failed; 2 bad input (one line naming the
file, the key and what was expected; no traceback); 3 the study folder is locked by another
run; 130 interrupted (Ctrl-C; rerun the same command to resume).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from .errors import SpecError, StochvehError, StudyLocked

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                  help="stochveh: stochastic ground-vehicle simulation (studies of many runs, with reports).")


def _err(msg: str, code: int) -> None:
    typer.echo(f"stochveh: error: {msg}", err=True)
    raise typer.Exit(code)


def _guard(fn):
    import functools

    @functools.wraps(fn)
    def wrapper(*a, **k):
        try:
            return fn(*a, **k)
        except SpecError as exc:
            _err(str(exc), 2)
        except StudyLocked as exc:
            _err(str(exc), 3)
        except StochvehError as exc:
            _err(str(exc), 2)
        except KeyError as exc:  # registry lookups
            _err(str(exc.args[0]) if exc.args else str(exc), 2)
        except OSError as exc:  # a folder that cannot be written (disk full, read-only): one line
            from .runner.core import storage_problem

            problem = storage_problem(exc)
            if problem is None:
                raise
            _err(f"cannot write: {problem}; results are kept — free some space (or make the folder writable) "
                 "and run the command again", 2)
    return wrapper


SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="Override PATH=VALUE (repeatable), e.g. --set spring.rate='954 lbf/in'")]


def _version(value: bool) -> None:
    if value:
        from . import __version__

        typer.echo(f"stochveh {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the stochveh version and exit")] = False) -> None:
    """stochveh: stochastic ground-vehicle simulation (studies of many runs, with reports)."""


def _progress_mode(quiet: bool):
    """Rich progress bar on a terminal; periodic one-line progress on stderr when the output goes
    to a file or pipe (a batch job's log); nothing with --quiet."""
    if quiet:
        return False
    return True if sys.stdout.isatty() and sys.stderr.isatty() else "log"


@app.command()
@_guard
def run(study: Annotated[Path, typer.Argument(help="Study file (TOML)")],
        out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Study folder (default studies/<name>)")] = None,
        jobs: Annotated[Optional[int], typer.Option("--jobs", "-j", help="Parallel worker processes")] = None,
        executor: Annotated[Optional[str], typer.Option(help="serial | process | dask | slurm | pbs (default from the study)")] = None,
        scheduler: Annotated[Optional[str], typer.Option(help="Dask scheduler address tcp://HOST:PORT")] = None,
        set_: SetOpt = None,
        timeout: Annotated[Optional[str], typer.Option(help="Per-run time limit [s], a number of seconds or a duration (e.g. '10 min')")] = None,
        retries: Annotated[Optional[int], typer.Option(help="Retries of a failed run")] = None,
        retry_failed: Annotated[bool, typer.Option("--retry-failed", help="Run failed runs again on resume")] = False,
        force: Annotated[bool, typer.Option("--force", help="Start the folder over if it holds another study")] = False,
        no_report: Annotated[bool, typer.Option("--no-report", help="Do not write report/index.html (stochveh report writes it later)")] = False,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or progress lines")] = False,
        verify: Annotated[bool, typer.Option("--verify", help="Re-read every done run's chunk against its checksum "
                                             "(default: only chunks changed since last verified)")] = False):
    """Prepare (or resume) a study, run every member, write the report."""
    if timeout is not None:
        from .units import to_si

        try:
            timeout = float(timeout)
        except ValueError:
            timeout = to_si(timeout, "s", file="<command line>", key="--timeout")
    if not (force or verify or executor or scheduler or timeout is not None) and (jobs is None or jobs >= 1) \
            and (retries is None or 0 <= retries <= 100):  # nothing new: done without loading the study
        from .runner.noop import try_noop

        summary = try_noop(study, out, set_ or None, report=not no_report, retries=retries, retry_failed=retry_failed)
        if summary is not None:
            _finish(summary)
    from .runner.core import run_study

    opts = {"scheduler": scheduler} if scheduler else {}
    if retry_failed:
        opts["retry_failed"] = True
    if verify:
        opts["verify"] = "full"
    summary = _run(study, out, set_, jobs, executor, timeout, retries, force, not no_report, quiet, opts, run_study)
    _finish(summary)


def _run(study, out, set_, jobs, executor, timeout, retries, force, report, quiet, opts, run_study):
    retry_failed = opts.pop("retry_failed", False)
    opts.setdefault("verify", True)
    if retry_failed:
        from .runner import core

        core._rerun_failed = lambda sr: True  # noqa: SLF001 - CLI flag for this process
    return run_study(study, out, overrides=set_ or None, jobs=jobs, executor=executor, progress=_progress_mode(quiet),
                     report=report, force=force, timeout=timeout, retries=retries, **opts)


def _finish(summary) -> None:
    if summary.extra.get("notes"):  # what was put back in the folder (one line)
        typer.echo(f"stochveh: note: {summary.dir}: {'; '.join(summary.extra['notes'])}", err=True)
    c = summary.counts
    typer.echo(f"study folder: {summary.dir}")
    typer.echo(f"runs: {c['done']} done, {c['failed']} failed, {c['pending'] + c['running']} pending "
               f"({summary.executed} executed in {summary.wall:.1f} s)")
    for idx, reason in summary.failures[:20]:
        typer.echo(f"  failed r{idx:06d}: {reason}")
    if len(summary.failures) > 20:
        typer.echo(f"  ... and {len(summary.failures) - 20} more (stochveh status {summary.dir})")
    if summary.interrupted:
        typer.echo("interrupted: finished runs are kept; run the same command again to resume", err=True)
        raise typer.Exit(130)
    if summary.report:
        took = summary.extra.get("report_seconds")
        typer.echo(f"report: {summary.report}" + (f" (written in {took:.2f} s)" if took is not None else ""))
    raise typer.Exit(1 if c["failed"] else 0)


@app.command()
@_guard
def resume(study_dir: Annotated[Path, typer.Argument(help="Study folder")],
           jobs: Annotated[Optional[int], typer.Option("--jobs", "-j", help="Parallel worker processes")] = None,
           executor: Annotated[Optional[str], typer.Option(help="serial | process | dask | slurm | pbs (default from the study)")] = None,
           retry_failed: Annotated[bool, typer.Option("--retry-failed", help="Run failed runs again")] = False,
           no_report: Annotated[bool, typer.Option("--no-report", help="Do not write the report after the runs")] = False,
           quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or progress lines")] = False,
           verify: Annotated[bool, typer.Option("--verify", help="Re-read every done run's chunk against its checksum")] = False):
    """Resume a study folder from its own copy of the study (and its recorded --set overrides)."""
    if not (verify or executor) and (jobs is None or jobs >= 1):  # nothing new: done without loading the study
        from .runner.noop import try_noop_folder

        summary = try_noop_folder(study_dir, report=not no_report, retry_failed=retry_failed)
        if summary is not None:
            _finish(summary)
    from .runner.core import folder_spec, read_manifest, run_study

    # the folder's own copy of the study (the source file may have been edited since), with its
    # recorded --set overrides, resolved where the source was
    study = folder_spec(study_dir, read_manifest(study_dir))
    opts = {"retry_failed": True} if retry_failed else {}
    if verify:
        opts["verify"] = "full"
    _finish(_run(study, study_dir, None, jobs, executor, None, None, False, not no_report, quiet, opts, run_study))


@app.command()
@_guard
def prepare(study: Annotated[Path, typer.Argument(help="Study file (TOML)")],
            out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Study folder (default studies/<name>)")] = None,
            set_: SetOpt = None,
            force: Annotated[bool, typer.Option("--force", help="Start the folder over if it holds another study")] = False):
    """Lay out the study folder (design, run specs, catalog, empty store) without running."""
    from .runner.core import prepare_study

    sr = prepare_study(study, out, overrides=set_ or None, force=force)
    typer.echo(f"prepared {sr.n_runs} runs in {sr.dir}")


@app.command()
@_guard
def validate(study: Annotated[Path, typer.Argument(help="Study file (TOML)")], set_: SetOpt = None):
    """Check a study file and everything it names (every run's model, scenario and terrain; files
    opened and parsed), without running anything."""
    from .spec.study import load_study

    spec = load_study(study, set_ or None)
    runs = spec.runs()
    checked = spec.check_runs(runs) or {}
    typer.echo(f"{study}: ok — template {spec.template}, terrain {spec.terrain_kind}, {len(spec.columns)} design "
               f"columns, {len(runs)} runs")
    if checked:
        typer.echo(f"  checked: {checked['runs']} run parameter sets, {checked['scenarios']} distinct model/scenario "
                   f"pair(s), {checked['terrains']} terrain table(s)")
    for line in spec.population_summary():  # what a [degrade] population changes, factor by factor
        typer.echo(f"  {line}")


@app.command()
@_guard
def status(study_dir: Annotated[Path, typer.Argument(help="Study folder")]):
    """Counts of runs by status, and the failures with their reasons."""
    from .results.store import run_table, verify_rows
    from .runner.core import open_study_run

    sr = open_study_run(study_dir)
    rows, note = run_table(sr.dir, sr.n_runs)  # never creates a catalog
    verify_rows(sr.dir, rows)  # a done run whose chunk fails its checksum is not done
    if note:
        typer.echo(f"stochveh: note: {note}", err=True)
    c = {s: 0 for s in ("done", "failed", "running", "pending", "damaged")}
    for r in rows:
        c[r["status"]] = c.get(r["status"], 0) + 1
    typer.echo(f"{sr.manifest['name']}: {sr.n_runs} runs — {c['done']} done, {c['failed']} failed, "
               f"{c['running']} running, {c['pending']} pending" + (f", {c['damaged']} damaged" if c["damaged"] else ""))
    for r in rows:
        if r["status"] in ("failed", "damaged"):
            typer.echo(f"  {r['status']} r{r['idx']:06d}: {r['error'] or ''}")


@app.command()
@_guard
def repair(study_dir: Annotated[Path, typer.Argument(help="Study folder")]):
    """Rebuild what a damage removed: the catalog from the results (a run whose chunk passes its
    checksum is done), store metadata, run specs, design.csv and study.json; no verified result is lost."""
    from .runner.core import repair_study

    res = repair_study(study_dir)
    c = res["counts"]
    typer.echo(f"{study_dir}: " + (f"written again: {', '.join(res['fixed'])}" if res["fixed"] else "nothing to repair"))
    typer.echo(f"runs: {c['done']} done, {c['failed']} failed, {c['pending'] + c['running']} pending"
               + (f" (run `stochveh resume {study_dir}` for the rest)" if c["pending"] + c["running"] else ""))


@app.command()
@_guard
def report(study_dir: Annotated[Path, typer.Argument(help="Study folder")],
           force: Annotated[bool, typer.Option("--force", help="Redraw even when the report is current")] = False,
           figures: Annotated[Optional[str], typer.Option("--figures", help="interactive (plotly.js figures drawn by the "
                                                          "browser, each with a PNG download button) | png (matplotlib PNG "
                                                          "files, for documents) | both; default: the study's [outputs] figures, "
                                                          "else interactive")] = None):
    """(Re)write report/index.html and its figures from the store (nothing is redrawn when the
    report is current: same runs, settings, figure mode and code)."""
    from .report.html import write_report

    if figures is not None and figures not in ("interactive", "png", "both"):
        raise SpecError("<command line>", "--figures", "interactive, png or both", figures)
    typer.echo(f"report: {write_report(study_dir, force=force, figures=figures)}")


@app.command()
@_guard
def export(study_dir: Annotated[Path, typer.Argument(help="Study folder")],
           format: Annotated[str, typer.Option("--format", "-f", help="dat | csv (a file per run and channel) | "
                                               "run-csv | mdf (ASAM MDF4) | uff (UFF 58) (a file per run, all "
                                               "channels) | table (inputs + per-run responses, one CSV)")] = "dat",
           channel: Annotated[Optional[list[str]], typer.Option("--channel", "-c", help="Channel to export (repeatable; default all)")] = None,
           out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder (default <study>/exports)")] = None):
    """Write load histories (time in s, values in SI units) for FEA/durability tools, or the study's table."""
    from .results.export import export_study

    typer.echo(f"exported to {export_study(study_dir, format, channel or None, out=out)}")


design_app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                         help="Exchange designs with SALib (problem dict + sample matrix).")
app.add_typer(design_app, name="design")


@design_app.command("export")
@_guard
def design_export(study: Annotated[Path, typer.Argument(help="Study file (TOML)")],
                  salib: Annotated[bool, typer.Option("--salib", help="SALib problem + sample matrix (the only format)")] = True,
                  out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Folder (default: salib_<study name>)")] = None,
                  set_: SetOpt = None):
    """Write a study's design as a SALib problem (problem.json, problem.txt) and sample matrix (samples.txt)."""
    from .spec.study import load_study
    from .uq.salib_designs import export_salib

    spec = load_study(study, set_ or None)
    paths = export_salib(spec, out or Path(f"salib_{spec.name}"))
    for p in paths.values():
        typer.echo(f"wrote {p}")


@design_app.command("import")
@_guard
def design_import(problem: Annotated[Path, typer.Argument(help="SALib problem: .json dict or SALib parameter file")],
                  samples: Annotated[Path, typer.Argument(help="SALib sample matrix X (np.savetxt)")],
                  out: Annotated[Path, typer.Option("--out", "-o", help="Design CSV to write")] = Path("design_salib.csv"),
                  structure: Annotated[Optional[str], typer.Option(help="saltelli | morris: the rows' structure (for Sobol'/Morris analysis)")] = None,
                  second_order: Annotated[bool, typer.Option("--second-order/--no-second-order", help="Saltelli rows with second order")] = True):
    """Turn a SALib problem + sample matrix into a matrix design CSV; prints the [design] table to use."""
    from .uq.salib_designs import import_salib

    info = import_salib(problem, samples, out, structure=structure, calc_second_order=second_order)
    typer.echo(f"wrote {out}: {info['rows']} rows of {', '.join(info['names'])}\n"
               f"use in the study (factor names as above):\n{info['toml']}")


@app.command("list")
@_guard
def list_(what: Annotated[str, typer.Argument(help="templates | presets | terrains | designs | distributions | executors | channels | params")] = "templates",
          name: Annotated[Optional[str], typer.Argument(help="template name (for presets/channels/params)")] = None,
          preset: Annotated[Optional[str], typer.Option(help="preset (for params/channels)")] = None,
          model: Annotated[Optional[Path], typer.Option("--model", help="model file (for params/channels; required for the external template)")] = None):
    """List registered plug-ins, or a template's presets / channels / parameter paths."""
    from .runner.executors import EXECUTORS
    from .terrain import TERRAINS
    from .uq import designs
    from .uq.distributions import DISTRIBUTIONS
    from .vehicles import TEMPLATES, get_template

    regs = {"templates": TEMPLATES, "terrains": TERRAINS, "distributions": DISTRIBUTIONS, "executors": EXECUTORS}
    if what in regs:
        for n in regs[what]:
            typer.echo(f"{n:16s} {regs[what].doc(n)}")
        if what == "templates":
            typer.echo(f"{'python:MOD:FUNC':16s} A user Python function of the factors (docs/analysis.md)")
    elif what == "designs":
        designs._ensure_plugins()
        for n in designs.DESIGNS:
            typer.echo(f"{n:16s} {designs.DESIGNS.doc(n)}")
        typer.echo(f"{'matrix':16s} Rows given in a CSV file (design.file).")
    elif what in ("presets", "channels", "params"):
        if model is not None and what != "presets":
            tpl, tree = _model_file_tree(model, name)
        else:
            if not name:
                raise SpecError("<command line>", what, "a template name after it (stochveh list templates)")
            tpl = get_template(name)
            if what == "presets":
                if not tpl.presets():
                    typer.echo(f"{name}: no presets (a model file describes each model; see `stochveh list params "
                               f"{name} --model FILE`)")
                for p in tpl.presets():
                    info = tpl.preset_info(p)
                    typer.echo(f"{p:24s} {info['description']}")
                    typer.echo(f"{'':24s} source: {info['source']}")
                return
            if not tpl.presets():
                raise SpecError("<command line>", "--model", f"a model file for the {name} template (it has no presets; "
                                f"stochveh list {what} {name} --model FILE)")
            if preset is not None and preset not in tpl.presets():
                raise SpecError("<command line>", "--preset", f"one of the {name} presets: {', '.join(tpl.presets())}", preset)
            tree = tpl.nominal(preset or tpl.presets()[0])
        if what == "channels":
            for c in tpl.channels(tree):
                typer.echo(f"{c.name:28s} [{c.unit}] {c.description}")
        else:
            info = tpl.parameter_info() if hasattr(tpl, "parameter_info") else {}
            for k, v in tree.items():
                meta = info.get(k, ())
                text = f"  {meta[1]}" if len(meta) > 1 else ""
                text += f"  (tags: {', '.join(meta[2])})" if len(meta) > 2 and meta[2] else ""
                typer.echo(f"{k:36s} {v!r} [{tree.unit(k)}]{text}")
    else:
        raise SpecError("<command line>", "list", "templates, presets, terrains, designs, distributions, executors, channels or params", what)


def _model_file_tree(path: Path, name: str | None):
    """(template, nominal tree) of a model file (external models: their targets included)."""
    from .spec.model import load_model_file
    from .vehicles.base import get_template

    if not path.is_file():
        raise SpecError("<command line>", "--model", "an existing model file", str(path))
    ms = load_model_file(path)
    if name and name != ms.template:
        raise SpecError("<command line>", "NAME", f"the model file's template {ms.template!r} (or no name)", name)
    if ms.template == "external":
        from .external.model import load_external_model

        return load_external_model(path)
    return get_template(ms.template), ms.params


def _own_commands() -> set[str]:
    names = {c.name or c.callback.__name__.replace("_", "-") for c in app.registered_commands}
    return names | {g.name for g in app.registered_groups if g.name}


def _mount(argv: list[str] | None = None) -> None:
    """Sub-commands of the libraries (road, soil, analysis, solve), when present. Not imported for
    one of this module's own commands (``run``, ``report``...): they cost ~0.5 s of imports."""
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    if words and words[0] in _own_commands():
        return
    for mod, name, help_ in (("stochveh.terrain.road.cli", "road", "Road library: analyze measured roads, make synthetic roads."),
                             ("stochveh.terrain.soil.cli", "soil", "Soil library: stress fields, pressure-sinkage and shear plots."),
                             ("stochveh.tire.cli", "tire", "Tire library: .tir info, force curves, cleat rollover, wheel on soil."),
                             ("stochveh.analysis.cli", "analyze", "Fatigue, sensitivity, reliability and comparisons on a study.")):
        try:
            sub = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        app.add_typer(sub.app, name=name, help=help_)
    try:
        solve = importlib.import_module("stochveh.external.solve")
    except ModuleNotFoundError as exc:
        if exc.name != "stochveh.external.solve":
            raise
    else:
        app.command("solve")(_guard(solve.solve_command))


def _usage_error_types() -> tuple[type, ...]:
    types = []
    for mod in ("typer._click.exceptions", "click.exceptions"):  # typer >= 0.20 vendors click
        try:
            types.append(importlib.import_module(mod).UsageError)
        except (ImportError, AttributeError):
            pass
    return tuple(types)


def _usage_line(exc) -> str:
    """A command-line syntax error (bad option value, unknown option/command, missing argument) as
    one line ``<command line>: KEY: ...`` like every other bad input."""
    param = getattr(exc, "param", None)
    key, text = "", " ".join(str(getattr(exc, "message", exc)).split())
    if getattr(exc, "option_name", None):  # no such option
        key = exc.option_name
        near = sorted(getattr(exc, "possibilities", None) or [])
        text = "expected a known option" + (f" (did you mean {', '.join(near)}?)" if near else "")
    elif param is not None:
        opts = [o for o in (getattr(param, "opts", None) or []) if o.startswith("-")]
        key = opts[0] if opts else str(getattr(param, "human_readable_name", "") or param.name or "").upper()
        if type(exc).__name__ == "MissingParameter":
            text = "expected a value (it is required)"
        else:
            text = "expected " + text[len("Input should be "):] if text.startswith("Input should be ") else text
    elif text.startswith("No such command"):
        key = text.split("'")[1] if text.count("'") >= 2 else ""
        text = "expected a command"
    cmd = getattr(getattr(exc, "ctx", None), "command_path", "") or "stochveh"
    return f"<command line>: {key + ': ' if key else ''}{text} (see `{cmd} --help`)"


def main() -> None:
    _mount()
    try:
        code = app(standalone_mode=False)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except _usage_error_types() as exc:
        if type(exc).__name__ != "NoArgsIsHelpError":  # (no arguments: the help was shown)
            typer.echo(f"stochveh: error: {_usage_line(exc)}", err=True)
        sys.exit(2)
    except (SpecError, StochvehError) as exc:  # raised outside a guarded command (a sub-app's callback)
        typer.echo(f"stochveh: error: {exc}", err=True)
        sys.exit(2)
    except Exception as exc:  # a bug: one line, the traceback only on request
        import os

        if os.environ.get("STOCHVEH_TRACEBACK"):
            raise
        text = " ".join(str(exc).split())
        typer.echo(f"stochveh: error: internal error {type(exc).__name__}: {text} (this is a bug; rerun with "
                   "STOCHVEH_TRACEBACK=1 for the traceback and report it)", err=True)
        sys.exit(1)
    sys.exit(code if isinstance(code, int) else 0)
