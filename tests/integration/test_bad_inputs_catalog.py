"""A catalogue of malformed inputs — study files, model files, CSV designs, command-line arguments —
through the real `stochveh` entry point: each gives exit code 2 and exactly one line on stderr,
``stochveh: error: FILE: KEY: expected ...``, naming the file (or ``<command line>``) and the key;
never a traceback.

Every case runs ``stochveh.cli.main()`` in its own process: one interpreter imports stochveh
once, then forks a child per case with its own argv, working folder, stdout and stderr (file
descriptors 1 and 2), and reports the child's exit status — what a shell would see, at a
fraction of the cost of 40 interpreter start-ups. Two cases also run as plain subprocesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

STUDY = """\
type = "study"
name = "cat"
seed = 3
[model]
{model}
[scenario]
duration = "0.2 s"
output_rate = "100 Hz"
[terrain]
kind = "flat"
[design]
{design}
[[factors]]
path = "spring.rate"
{factor}
{tail}
"""
MODEL = 'template = "quarter_car"\npreset = "truck_front_corner"'
DESIGN = 'method = "lhs"\nsamples = 3'
FACTOR = 'dist = "normal"\nstd = 0.05'
MATRIX = 'method = "matrix"\nfile = "rows.csv"\ninclude_nominal = false'
ABS = 'kind = "absolute"\ndist = "uniform"\nlow = "900 lbf/in"\nhigh = "1000 lbf/in"'

MODEL_FILE = """\
type = "model"
template = "quarter_car"
preset = "truck_front_corner"
{extra}
[parameters]
{params}
"""


def study(model=MODEL, design=DESIGN, factor=FACTOR, tail="") -> str:
    return STUDY.format(model=model, design=design, factor=factor, tail=tail)


def model_file(extra="", params='"spring.rate" = "954 lbf/in"') -> str:
    return MODEL_FILE.format(extra=extra, params=params)


def with_model_file(**kw) -> dict:
    return {"s.toml": study(model='file = "m.toml"'), "m.toml": model_file(**kw)}


def with_rows(rows: str, columns: str = "value") -> dict:
    design = MATRIX + (f'\ncolumns = "{columns}"' if columns != "value" else "")
    factor = ABS if columns == "value" else FACTOR
    return {"s.toml": study(design=design, factor=factor), "rows.csv": rows}


RUN = ["run", "s.toml", "--out", "out", "-q", "--no-report"]
FIFO = object()  # a named pipe in place of a file (reading it would block forever)
OK = {"s.toml": study()}
# (id, files, argv, file named in the message, key named in the message, exact text after "KEY: " or None)
CASES = [
    # -- study files -----------------------------------------------------------------------------
    ("study: TOML syntax", {"s.toml": "type = \"study\"\nname = \n"}, ["validate", "s.toml"], "s.toml", None, None),
    ("study: not UTF-8", {"s.toml": b"type = \"study\"\nname = \"\xff\xfe\"\n"}, ["validate", "s.toml"], "s.toml", None,
     "expected a UTF-8 text file"),
    ("study: missing file", {}, ["validate", "nope.toml"], "nope.toml", None, "expected an existing file"),
    ("study: a folder", {"d/x": ""}, ["validate", "d"], "d", None, "expected a TOML file, not a folder"),
    ("study: type of a model file", {"s.toml": study().replace('type = "study"', 'type = "model"')},
     ["validate", "s.toml"], "s.toml", "type", "expected 'study', got 'model'"),
    ("study: name with a space", {"s.toml": study().replace('name = "cat"', 'name = "my cat"')},
     ["validate", "s.toml"], "s.toml", "name", None),
    ("study: negative seed", {"s.toml": study().replace("seed = 3", "seed = -3")}, ["validate", "s.toml"], "s.toml",
     "seed", "expected greater than or equal to 0, got -3"),
    ("study: model file and template", {"s.toml": study(model=MODEL + '\nfile = "m.toml"'), "m.toml": model_file()},
     ["validate", "s.toml"], "s.toml", "model", "expected either file = '...' or template/preset, not both"),
    ("study: model file missing", {"s.toml": study(model='file = "gone.toml"')}, ["validate", "s.toml"], "s.toml",
     "model.file", "expected an existing model file (relative to the study file), got 'gone.toml'"),
    ("study: absolute bound in the wrong unit", {"s.toml": study(factor=ABS.replace('"900 lbf/in"', '"900 kg"'))},
     ["validate", "s.toml"], "s.toml", "factors[0].low", None),
    ("study: empty grid", {"s.toml": study(tail='[grid]\n"scenario.speed" = []')}, ["validate", "s.toml"], "s.toml",
     "grid.scenario.speed", "expected a non-empty list of values"),
    ("study: percentile above 100", {"s.toml": study(tail="[outputs]\npercentiles = [5, 150]")},
     ["validate", "s.toml"], "s.toml", "outputs.percentiles", None),
    ("study: figures svg", {"s.toml": study(tail='[outputs]\nfigures = "svg"')},
     ["validate", "s.toml"], "s.toml", "outputs.figures", "expected 'interactive', 'png' or 'both', got 'svg'"),
    ("study: zero degrade variance", {"s.toml": study(factor=FACTOR + '\ntags = ["k"]',
                                                      tail="[degrade]\nnominal = { k = 0.9 }\nvariance = 0")},
     ["validate", "s.toml"], "s.toml", "degrade.variance", None),
    ("study: unknown terrain realisation", {"s.toml": study().replace('kind = "flat"', 'kind = "flat"\nrealisation = "often"')},
     ["validate", "s.toml"], "s.toml", "terrain.realisation", "expected 'shared', 'per_sample' or 'per_run', got 'often'"),
    ("study: unknown executor", {"s.toml": study(tail='[execution]\nexecutor = "cluster"')}, RUN, "s.toml",
     "execution.executor", "expected one of auto, dask, pbs, process, serial, slurm, got 'cluster'"),
    ("study: timeout in the wrong unit", {"s.toml": study(tail='[execution]\ntimeout = "10 kg"')}, RUN, "s.toml",
     "execution.timeout", None),
    ("study: negative timeout", {"s.toml": study(tail='[execution]\ntimeout = "-5 s"')}, RUN, "s.toml",
     "execution.timeout", "expected a positive duration (e.g. '10 min'), got '-5 s'"),
    ("study: bad scheduler address", {"s.toml": study(tail='[execution]\nscheduler = "my laptop"')}, RUN, "s.toml",
     "execution.scheduler", "expected a Dask scheduler address tcp://HOST:PORT, got 'my laptop'"),
    ("study: zero jobs", {"s.toml": study(tail="[execution]\njobs = 0")}, ["validate", "s.toml"], "s.toml",
     "execution.jobs", "expected greater than or equal to 1, got 0"),
    ("study: batch walltime of two fields", {"s.toml": study(tail='[execution.batch]\nwalltime = "30:00"')},
     ["validate", "s.toml"], "s.toml", "execution.batch.walltime",
     "expected a wall time 'HH:MM:SS', 'D-HH:MM:SS' or a duration such as '2 h', got '30:00'"),
    ("study: batch memory without a unit we know", {"s.toml": study(tail='[execution.batch]\nmemory = "4 gallons"')},
     ["validate", "s.toml"], "s.toml", "execution.batch.memory",
     "expected an amount of memory such as '4 GB', '16G' or '500 MiB', got '4 gallons'"),
    ("study: batch processes not dividing cores", {"s.toml": study(tail="[execution.batch]\ncores = 8\nprocesses = 3")},
     ["validate", "s.toml"], "s.toml", "execution.batch.processes",
     "expected a number of worker processes that divides cores (8), got 3"),
    ("study: batch unknown key", {"s.toml": study(tail='[execution.batch]\nnodes = 2')},
     ["validate", "s.toml"], "s.toml", "execution.batch.nodes", None),
    # -- model files -----------------------------------------------------------------------------
    ("model: unknown key", with_model_file(extra='colour = "red"'), ["validate", "s.toml"], "m.toml", "colour", None),
    ("model: type of a study", {"s.toml": study(model='file = "m.toml"'),
                                "m.toml": model_file().replace('type = "model"', 'type = "study"')},
     ["validate", "s.toml"], "m.toml", "type", "expected 'vehicle' (a preset) or 'model', got 'study'"),
    ("model: no template", {"s.toml": study(model='file = "m.toml"'),
                            "m.toml": model_file().replace('template = "quarter_car"\n', "")},
     ["validate", "s.toml"], "m.toml", "template", None),
    ("model: unknown preset", {"s.toml": study(model='file = "m.toml"'),
                               "m.toml": model_file().replace('"truck_front_corner"', '"sedan"')},
     ["validate", "s.toml"], "m.toml", "preset", "expected one of the quarter_car presets: truck_front_corner, got 'sedan'"),
    ("model: wrong unit", with_model_file(params='"spring.rate" = "3 kg"'), ["validate", "s.toml"], "m.toml",
     "parameters.spring.rate", "expected a quantity in N/m, not kg, got '3 kg'"),
    ("model: unknown parameter", with_model_file(params='"spring.rat" = "954 lbf/in"'), ["validate", "s.toml"],
     "m.toml", "parameters.spring.rat", None),
    ("model: parameters not a table", {"s.toml": study(model='file = "m.toml"'),
                                       "m.toml": 'type = "model"\ntemplate = "quarter_car"\nparameters = 5\n'},
     ["validate", "s.toml"], "m.toml", "parameters", "expected a table of parameter values, got 5"),
    ("model: include missing", with_model_file(extra='include = "base.toml"'), ["validate", "s.toml"], "m.toml",
     "include", "expected an existing file (relative to this file), got 'base.toml'"),
    ("model: include cycle", {"s.toml": study(model='file = "m.toml"'),
                              "m.toml": model_file(extra='include = "b.toml"'),
                              "b.toml": model_file(extra='include = "m.toml"')},
     ["validate", "s.toml"], "m.toml", "include", None),
    ("model: TOML syntax", {"s.toml": study(model='file = "m.toml"'), "m.toml": "type = model\n"},
     ["validate", "s.toml"], "m.toml", None, None),
    # -- CSV designs -----------------------------------------------------------------------------
    ("csv: factor column missing", with_rows("sample,damper\n1,2\n"), ["validate", "s.toml"], "rows.csv", "header", None),
    ("csv: unknown column", with_rows("spring.rate,colour\n160000,red\n"), ["validate", "s.toml"], "rows.csv", "header",
     None),
    ("csv: not a number", with_rows("spring.rate\n160000\nstiff\n"), ["validate", "s.toml"], "rows.csv",
     "line 3, column 'spring.rate'", "expected a number, got 'stiff'"),
    ("csv: ragged row", with_rows("sample,spring.rate\n1,160000\n2,170000,5\n"), ["validate", "s.toml"], "rows.csv",
     "line 3", None),
    ("csv: empty file", with_rows(""), ["validate", "s.toml"], "rows.csv", None, None),
    ("csv: header only", with_rows("spring.rate\n"), ["validate", "s.toml"], "rows.csv", None,
     "expected at least one data row after the header"),
    ("csv: not finite", with_rows("spring.rate\nnan\n"), ["validate", "s.toml"], "rows.csv",
     "line 2, column 'spring.rate'", "expected a finite number, got 'nan'"),
    ("csv: unit column out of (0, 1)", with_rows("spring.rate\n1.5\n", columns="unit"), ["validate", "s.toml"],
     "rows.csv", "line 2", None),
    ("csv: negative stiffness", with_rows("spring.rate\n-160000\n"), ["validate", "s.toml"], "s.toml", "factors[0]",
     None),
    # -- command line ----------------------------------------------------------------------------
    ("cli: zero jobs", OK, [*RUN, "--jobs", "0"], "<command line>", "--jobs", "expected a whole number of workers >= 1, got 0"),
    ("cli: jobs not a number", OK, [*RUN, "--jobs", "two"], "<command line>", "--jobs", None),
    ("cli: unknown option", OK, [*RUN, "--colour", "red"], "<command line>", "--colour", None),
    ("cli: missing study argument", OK, ["run"], "<command line>", "STUDY", None),
    ("cli: unknown command", OK, ["frobnicate"], "<command line>", "frobnicate", None),
    ("cli: unknown executor", OK, [*RUN, "--executor", "kubernetes"], "<command line>", "--executor",
     "expected one of auto, dask, pbs, process, serial, slurm, got 'kubernetes'"),
    ("cli: bad scheduler address", OK, [*RUN, "--scheduler", "localhost"], "<command line>", "--scheduler",
     "expected a Dask scheduler address tcp://HOST:PORT, got 'localhost'"),
    ("cli: scheduler with the process executor", OK, [*RUN, "--executor", "process", "--scheduler", "tcp://127.0.0.1:8786"],
     "<command line>", "--scheduler", "expected --executor dask (a scheduler address is used by the dask executor only, "
     "not 'process'), got 'tcp://127.0.0.1:8786'"),
    ("cli: negative timeout", OK, [*RUN, "--timeout", "-1"], "<command line>", "--timeout",
     "expected a positive number of seconds, got -1.0"),
    ("cli: negative retries", OK, [*RUN, "--retries", "-1"], "<command line>", "--retries",
     "expected a whole number from 0 to 100, got -1"),
    ("cli: --set without =", OK, [*RUN, "--set", "spring.rate"], "<command line>", "--set", None),
    ("cli: --set unknown path", OK, [*RUN, "--set", "spring.rat=1"], "<command line>", "--set model.spring.rat",
     "expected a known parameter path (did you mean spring.rate?), got 'spring.rat'"),
    ("cli: --set wrong unit", OK, [*RUN, "--set", "spring.rate=3 kg"], "<command line>", "--set model.spring.rate",
     "expected a quantity in N/m, not kg, got '3 kg'"),
    ("cli: status of a non-study folder", {"d/x": ""}, ["status", "d"], "d", None, None),
    # -- hostile inputs (issue 14): each one line, exit 2, nothing created, bounded time --------------
    ("study: arrays nested 5000 deep", {"s.toml": study(tail="[analysis]\nx = " + "[" * 5000 + "]" * 5000)},
     ["validate", "s.toml"], "s.toml", None, "expected TOML nested at most 32 arrays/tables deep"),
    ("study: tables nested 3000 deep", {"s.toml": study(tail="[analysis]\n" + ".".join(f"k{i}" for i in range(3000)) + " = 1")},
     RUN, "s.toml", "analysis.k0.k1...", "expected values nested at most 32 arrays/tables deep"),
    ("study: duration of 1e308 s", {"s.toml": study().replace('duration = "0.2 s"', 'duration = "1e308 s"')},
     ["validate", "s.toml"], "s.toml", "scenario.duration", None),
    ("study: ten million samples", {"s.toml": study(design='method = "lhs"\nsamples = 10000000')}, RUN, "s.toml",
     "design.samples", "expected at most 100,000 runs in all (10,000,001 design rows make 10,000,001; set "
     "design.max_runs to allow more)"),
    ("study: a grid of 10^12 runs", {"s.toml": study(tail="[grid]\n" + "".join(
        f'"{k}" = [{", ".join(str(1.0 + i / 1000) for i in range(1000))}]\n'
        for k in ("damper.scale", "bumpstop.scale", "motion_ratio", "tire.damping")))},
     ["validate", "s.toml"], "s.toml", "grid", None),
    ("study: no factors and no nominal run", {"s.toml": study(design='method = "lhs"\nsamples = 3\ninclude_nominal = false')
                                              .split("[[factors]]")[0]},
     ["validate", "s.toml"], "s.toml", "design.include_nominal", None),
    ("study: infinite degrade variance", {"s.toml": study(factor=FACTOR + '\ntags = ["k"]',
                                                         tail="[degrade]\nnominal = { k = 0.9 }\nvariance = inf")},
     ["validate", "s.toml"], "s.toml", "degrade.variance", "expected a finite number, got inf"),
    ("study: a string for a boolean", {"s.toml": study(design=DESIGN + '\ninclude_nominal = "yes"')},
     ["validate", "s.toml"], "s.toml", "design.include_nominal", "expected a valid boolean, got 'yes'"),
    ("study: a string for a number", {"s.toml": study().replace("seed = 3", 'seed = "3"')}, ["validate", "s.toml"],
     "s.toml", "seed", "expected a valid integer, got '3'"),
    ("study: name '..'", {"s.toml": study().replace('name = "cat"', 'name = ".."')}, ["run", "s.toml", "-q"], "s.toml",
     "name", None),
    ("study: a FIFO", {"s.toml": FIFO}, ["validate", "s.toml"], "s.toml", None,
     "expected a regular TOML file (not a pipe, socket or device)"),
    ("study: python: a file that is not Python", {"s.toml": study(model='template = "python:/etc/passwd:x"')},
     ["validate", "s.toml"], "s.toml", "model.template", None),
    ("study: python: a built-in function", {"s.toml": study(model='template = "python:os:abort"')},
     ["validate", "s.toml"], "s.toml", "model.template", None),
    ("csv: a binary file", with_rows(b"\x89PNG\r\n\x1a\n\x00\xff\xfe"), ["validate", "s.toml"], "rows.csv", None,
     "expected a UTF-8 text CSV file (this one is binary or in another encoding)"),
    ("csv: a folder", {**with_rows(""), "rows.csv": None, "rows.csv/x": ""}, ["validate", "s.toml"], "rows.csv", None,
     "expected a CSV file, not a folder"),
    ("cli: --set terrain.realisation=often", OK, [*RUN, "--set", "terrain.realisation=often"], "<command line>",
     "--set terrain.realisation", "expected 'shared', 'per_sample' or 'per_run', got 'often'"),
    ("cli: retries 10^13", OK, [*RUN, "--retries", "10000000000000"], "<command line>", "--retries",
     "expected a whole number from 0 to 100, got 10000000000000"),
    ("cli: report of a non-study folder", {"d/x": ""}, ["report", "d"], "d", None, None),
    ("cli: report --figures svg", {"d/x": ""}, ["report", "d", "--figures", "svg"], "<command line>", "--figures",
     "expected interactive, png or both, got 'svg'"),
    ("cli: repair of a non-study folder", {"d/x": ""}, ["repair", "d"], "d", None, None),
    ("cli: tire file with an unknown coefficient",
     {"bad.tir": "[MODEL]\nPROPERTY_FILE_FORMAT = 'PAC2002'\n[LONGITUDINAL_COEFFICIENTS]\nPDX9 = 1 $typo\n"},
     ["tire", "info", "bad.tir"], "bad.tir", "[LONGITUDINAL_COEFFICIENTS] PDX9", None),
    ("cli: tire cleat with a negative speed", {}, ["tire", "cleat", "hmmwv_pac02", "--speed", "-3 m/s"], "<command line>",
     "--speed", None),
]

RUNNER = textwrap.dedent('''
    import json, os, selectors, sys, traceback

    def run_case(argv, cwd):
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        sys.stdout.flush(); sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                os.chdir(cwd)
                os.dup2(out_w, 1); os.dup2(err_w, 2)
                for fd in (out_r, out_w, err_r, err_w):
                    os.close(fd)
                sys.argv = ["stochveh", *argv]
                from stochveh.cli import main
                try:
                    main()
                    code = 0
                except SystemExit as exc:  # what the interpreter does with it
                    c = exc.code
                    code = 0 if c is None else c if isinstance(c, int) else 1
                    if not isinstance(c, (int, type(None))):
                        print(c, file=sys.stderr)
                except BaseException:
                    traceback.print_exc()
                    code = 1
            finally:
                try:
                    sys.stdout.flush(); sys.stderr.flush()
                finally:
                    os._exit(code)
        os.close(out_w); os.close(err_w)
        chunks = {out_r: [], err_r: []}
        sel = selectors.DefaultSelector()
        for fd in chunks:
            sel.register(fd, selectors.EVENT_READ)
        left = set(chunks)
        while left:
            for key, _ in sel.select():
                data = os.read(key.fd, 65536)
                if data:
                    chunks[key.fd].append(data)
                else:
                    sel.unregister(key.fd); left.discard(key.fd); os.close(key.fd)
        _, status = os.waitpid(pid, 0)
        return {"code": os.waitstatus_to_exitcode(status), "stdout": b"".join(chunks[out_r]).decode(errors="replace"),
                "stderr": b"".join(chunks[err_r]).decode(errors="replace")}

    def main():
        cases = json.load(open(sys.argv[1]))
        import importlib
        import stochveh.cli, stochveh.runner.core, stochveh.spec.study  # noqa: F401  (imported once)
        from stochveh.terrain import TERRAINS
        from stochveh.vehicles import TEMPLATES

        TEMPLATES.load_plugins()
        TERRAINS.load_plugins()
        for mod in ("stochveh.terrain.road.cli", "stochveh.terrain.soil.cli", "stochveh.analysis.cli",
                    "stochveh.external.solve", "stochveh.runner.executors_dask", "stochveh.results.store",
                    "stochveh.report.html", "stochveh.report.plots", "stochveh.tire.cli", "xarray", "zarr", "pandas",
                    "matplotlib.pyplot"):
            try:
                importlib.import_module(mod)
            except ImportError:
                pass
        json.dump([run_case(c["argv"], c["cwd"]) for c in cases], open(sys.argv[2], "w"))

    if __name__ == "__main__":
        main()
''')


def _write_case(root: Path, files: dict) -> None:
    for name, content in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if content is None:  # (a folder made by the entries below it)
            continue
        if content is FIFO:
            os.mkfifo(p)
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)


def run_cases(base: Path, case_list) -> dict:
    """Write every case's files under ``base`` and run all cases through the real entry point in
    one forking interpreter (:data:`RUNNER`); returns {case id: result (+ its cwd)}."""
    cases = []
    for i, (cid, files, argv, *_rest) in enumerate(case_list):
        d = base / f"case{i:02d}"
        d.mkdir()
        _write_case(d, files)
        cases.append({"argv": argv, "cwd": str(d)})
    (base / "cases.json").write_text(json.dumps(cases))
    (base / "runner.py").write_text(RUNNER)
    res = subprocess.run([sys.executable, str(base / "runner.py"), str(base / "cases.json"), str(base / "out.json")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads((base / "out.json").read_text())
    return {c[0]: {**r, "cwd": case["cwd"]} for c, r, case in zip(case_list, out, cases)}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return run_cases(tmp_path_factory.mktemp("catalog"), CASES)


def test_catalogue_is_big_enough():
    kinds = {cid.split(":")[0] for cid, *_ in CASES}
    assert kinds == {"study", "model", "csv", "cli"} and len(CASES) >= 25
    assert len({c[0] for c in CASES}) == len(CASES)


def check_one_line(r: dict, file: str, key: str | None, text: str | None) -> str:
    """Assert a case's result is exit 2 with one line ``stochveh: error: FILE: KEY: ...`` and no
    traceback; ``text``: the exact rest after ``KEY: `` (None: it starts with ``expected ``).
    Returns that rest."""
    err = r["stderr"]
    assert "Traceback" not in err + r["stdout"], err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert r["code"] == 2, (r["code"], err, r["stdout"])
    assert len(lines) == 1, err
    line = lines[0]
    cwd = Path(r["cwd"])
    names = [file] if file == "<command line>" else [file, str(cwd / file)]
    shown = next((n for n in sorted(names, key=len, reverse=True) if line.startswith(f"stochveh: error: {n}:")), None)
    assert shown is not None, f"{line!r} does not start by naming {names}"
    rest = line[len(f"stochveh: error: {shown}"):]
    if key is not None:
        assert rest.startswith(f": {key}: "), line
        rest = rest[len(f": {key}: "):]
    else:
        rest = rest.lstrip(": ")
    if text is not None:
        assert rest == text, line
    else:
        assert rest.startswith("expected "), line
    return rest


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(results, case):
    cid, files, argv, file, key, text = case
    r = results[cid]
    cwd = Path(r["cwd"])
    check_one_line(r, file, key, text)
    if "hostile" in cid or cid in HOSTILE:  # nothing created: no study folder, no catalog
        assert not (cwd / "out").exists() and not (cwd / "studies").exists() and not (cwd / "d" / "catalog.sqlite").exists()


HOSTILE = {c[0] for c in CASES[CASES.index(next(c for c in CASES if c[0] == "study: arrays nested 5000 deep")):]}


def test_csv_with_a_byte_order_mark_is_accepted(tmp_path):
    """A CSV design saved by a spreadsheet program (UTF-8 with a BOM) reads like any other."""
    from stochveh.spec.study import load_study

    _write_case(tmp_path, with_rows("\ufeffspring.rate\n160000\n170000\n"))
    spec = load_study(tmp_path / "s.toml")
    runs = spec.runs()
    assert [r.design["spring.rate"] for r in runs] == [160000.0, 170000.0]


@pytest.mark.parametrize("argv,needle", [(["validate", "nope.toml"], "nope.toml: expected an existing file"),
                                         (["run", "s.toml", "--jobs", "0"], "--jobs: expected a whole number")])
def test_real_subprocess(tmp_path, argv, needle):
    (tmp_path / "s.toml").write_text(study())
    res = subprocess.run([sys.executable, "-m", "stochveh", *argv], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.stderr
