"""Report time against simulation time, and the no-op resume.

For each study (the default study ``examples/quarter_car_rough_road.toml``, 128 runs x 10 s, and
the same study with 64 design rows x 60 s = 512 runs) this runs, each in a fresh process as a user
would::

    stochveh run STUDY --out DIR --no-report     # simulation: wall time of the command
    stochveh report DIR                           # the report (first time: everything drawn)
    stochveh run STUDY --out DIR                  # no-op resume: nothing to run, report current
    stochveh run STUDY --out DIR2                 # simulation + report in one process (make run)

and prints the report / simulation wall-time ratio (the target is <= 0.20) and the no-op resume
time (target <= 2 s), with the CPU time of the report and of the resume (every process the
command waited for, figure workers included) and the runs' summed run times from the catalog. Both commands of a ratio run back to back in the same conditions; on a
shared machine read the ratio, not the absolute times. The store size and the report's CPU split
(this process / figure workers) are printed too::

    python benchmarks/report.py                  # both studies
    python benchmarks/report.py --only default   # or: --only 512
    python benchmarks/report.py --duration "20 s" # a shorter 512-run study
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "examples" / "quarter_car_rough_road.toml"
CLI = [sys.executable, "-m", "stochveh"]


_CPU: dict[str, float] = {}


def _run(args: list[str], label: str = "") -> tuple[float, str]:
    """Wall time and stdout of one command; its CPU time (user + system of the command and every
    process it waited for: run workers, figure workers) goes to ``_CPU[label]``."""
    import resource

    env = {**os.environ, "MPLBACKEND": "Agg"}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(CLI + args, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    _CPU[label] = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if p.returncode not in (0, 1):
        raise SystemExit(f"stochveh {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return wall, p.stdout


def _size(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e6


def _study_512(tmp: Path, duration: str) -> Path:
    """The default study with 63 LHS rows + the nominal (x 8 groups = 512 runs) of ``duration``."""
    text = DEFAULT.read_text()
    text = re.sub(r"(?m)^samples = \d+", "samples = 63", text)
    text = re.sub(r'(?m)^duration = "[^"]*"', f'duration = "{duration}"', text)
    text = re.sub(r'(?m)^name = "[^"]*"', 'name = "qc-rough-512"', text)
    p = tmp / "qc512.toml"
    p.write_text(text)
    return p


def measure(label: str, study: Path, out: Path) -> dict:
    load0 = os.getloadavg()[0]
    sim, text = _run(["run", str(study), "--out", str(out), "--no-report", "-q"], "sim")
    m = re.search(r"(\d+) executed in ([\d.]+) s", text)
    executed = float(m.group(2)) if m else float("nan")
    rep, _ = _run(["report", str(out)], "report")
    noop, text2 = _run(["run", str(study), "--out", str(out), "-q"], "noop")
    # the report inside `stochveh run` (what `make run` does): the same study in a fresh folder with
    # the report; its report part is that command's time less the simulation-only command's time
    with_rep, _ = _run(["run", str(study), "--out", str(out) + "-with-report", "-q"], "with_report")
    shutil.rmtree(str(out) + "-with-report", ignore_errors=True)
    cpu = dict(_CPU)
    import sqlite3

    con = sqlite3.connect(out / "catalog.sqlite")
    cpu["runs"] = float(con.execute("SELECT SUM(wall) FROM runs WHERE status = 'done'").fetchone()[0] or 0.0)
    con.close()
    (out / "report" / ".report_key").unlink(missing_ok=True)
    import resource

    from stochveh.results.store import chunk_codec, open_study

    t0, c0 = time.perf_counter(), time.process_time()
    open_study(out)  # the store read alone: every done run's chunk decoded and checked
    read = (time.perf_counter() - t0, time.process_time() - c0)
    t0 = time.perf_counter()

    from stochveh.report.html import write_report

    ru0, rc0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    write_report(out)
    inproc = time.perf_counter() - t0
    ru1, rc1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"label": label, "sim": sim, "executed": executed, "report": rep, "report_inproc": inproc, "cpu": cpu,
            "with_report": with_rep,
            "load": (load0, os.getloadavg()[0]),
            "cpu_main": ru1.ru_utime - ru0.ru_utime, "cpu_workers": rc1.ru_utime - rc0.ru_utime, "noop": noop,
            "store_mb": _size(out / "results.zarr"), "runs": int(m.group(1)) if m else -1,
            "codec": chunk_codec(out / "results.zarr") or "?", "read": read}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("default", "512"))
    ap.add_argument("--duration", default="60 s", help="run duration of the 512-run study")
    ap.add_argument("--keep", action="store_true", help="keep the study folders")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="stochveh-bench-report-"))
    results = []
    extra = None
    try:
        if args.only in (None, "default"):
            results.append(measure("default study (128 runs x 10 s)", DEFAULT, tmp / "default"))
        if args.only in (None, "512"):
            extra = _study_512(tmp, args.duration)
            results.append(measure(f"512 runs x {args.duration}", extra, tmp / "s512"))
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (shared: read the ratios; "
          "CPU times are less sensitive to the load than wall times)")
    for r in results:
        c = r["cpu"]
        print(f"\n{r['label']}: {r['runs']} runs, store {r['store_mb']:.0f} MB ({r['codec']}), load average {r['load'][0]:.1f} -> {r['load'][1]:.1f}")
        print(f"  store read   open_study (decode + crc32)  {r['read'][0]:7.2f} s wall {r['read'][1]:7.2f} s CPU (in-process, after imports)")
        print(f"  simulation   `stochveh run --no-report` {r['sim']:7.2f} s wall  (runs executed in {r['executed']:.2f} s; "
              f"the runs' own times sum to {c['runs']:.2f} s; coordinator CPU {c['sim']:.2f} s, the forkserver run workers' CPU is not seen here)")
        print(f"  report       `stochveh report`          {r['report']:7.2f} s wall {c['report']:7.2f} s CPU  "
              f"(in-process write_report {r['report_inproc']:.2f} s: CPU {r['cpu_main']:.2f} s here + {r['cpu_workers']:.2f} s in figure workers)")
        print(f"  ratio        report / simulation        {r['report'] / r['sim']:7.3f} wall  "
              f"(target <= 0.20; report CPU / the runs' summed time {c['report'] / c['runs']:.3f})")
        added = r["with_report"] - r["sim"]
        print(f"  in `stochveh run` with the report        {r['with_report']:7.2f} s wall: the report adds {added:.2f} s "
              f"= {added / r['sim']:.3f} of the simulation-only command (fresh folder; run-to-run noise included)")
        print(f"  no-op resume `stochveh run` again        {r['noop']:7.2f} s wall {c['noop']:7.2f} s CPU  (target <= 2 s)")


if __name__ == "__main__":
    main()
