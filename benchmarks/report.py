"""Report time against simulation time, and the no-op resume.

For each study (the default study ``examples/quarter_car_rough_road.toml``, 128 runs x 10 s, and
the same study with 64 design rows x 60 s = 512 runs) this runs, each in a fresh process as a user
would, ``--repeat`` times (default 3; medians and every pair printed)::

    stochveh run STUDY --out DIR --no-report     # simulation (the run workers also write each run's digest)
    stochveh report DIR                           # the first report
    stochveh run STUDY --out DIR2                 # simulation + report in one process (make run): the
                                                  # command prints how long its report took

and once ``stochveh run STUDY --out DIR`` again (the no-op resume), ``--repeat`` times a fresh
process that only starts: Python, the command line and the libraries the report imports (the
fixed start-up of a separate ``stochveh report`` before its work, printed as its share) and ``stochveh report DIR
--force`` after deleting the runs' digests (the baseline in the same run: the report of an older
study, whose digests are computed from the chunks). It prints the report / simulation wall-time
ratio of each pair (the target is <= 0.20), the report's share inside ``stochveh run``, the
no-op resume time (target <= 2 s), the cost of one run's digest (part of the simulation) and the
store read that the report no longer does. Both commands of a ratio run back to back in the same
conditions; on a shared machine read the ratios, not the absolute times::

    python benchmarks/report.py                  # both studies
    python benchmarks/report.py --only default   # or: --only 512
    python benchmarks/report.py --duration "20 s" --repeat 1
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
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


def _median(v: list[float]) -> float:
    return float(statistics.median(v)) if v else float("nan")


# what a separate `stochveh report` imports before its work: the command line (typer builds its
# parameters with pydantic) and the analysis stack (xarray, pandas, numcodecs); scipy.special is
# imported by the forked analysis process, alongside the parent's work, so it is not counted
_STARTUP = ("import stochveh.cli, typer._adapters, stochveh.results.store, stochveh.results.chunkio, numcodecs.blosc, "
            "stochveh.analysis.sections, stochveh.analysis.digest, stochveh.report.plots, stochveh.figspec")


def measure(label: str, study: Path, out: Path, repeat: int) -> dict:
    """``repeat`` times: the simulation into a fresh folder, then its first report (the ratio of
    each pair, in the same conditions); then the report inside `stochveh run` (its own timing
    line), the no-op resume, the report of the same store without the runs' digests (an older
    study: digests computed from the chunks), the store read alone and the digest cost."""
    load0 = os.getloadavg()[0]
    sims, reps, ratios, executed, cpu_rep = [], [], [], [], []
    for k in range(repeat):
        shutil.rmtree(out, ignore_errors=True)
        sim, text = _run(["run", str(study), "--out", str(out), "--no-report", "-q"], "sim")
        m = re.search(r"(\d+) executed in ([\d.]+) s", text)
        executed.append(float(m.group(2)) if m else float("nan"))
        rep, _ = _run(["report", str(out)], "report")
        sims.append(sim)
        reps.append(rep)
        ratios.append(rep / sim)
        cpu_rep.append(_CPU["report"])
    noop, _ = _run(["run", str(study), "--out", str(out), "-q"], "noop")
    # the fixed start-up of a separate `stochveh report`: Python, the command line and the
    # libraries the report imports (report.html.preload), before any of its work
    startup = []
    for k in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _STARTUP], check=True, cwd=ROOT)
        startup.append(time.perf_counter() - t0)
    # the report inside `stochveh run` (what `make run` does): the command says how long its report took
    with_out = Path(str(out) + "-with-report")
    in_run, with_sim = [], []
    for k in range(repeat):
        shutil.rmtree(with_out, ignore_errors=True)
        total, text = _run(["run", str(study), "--out", str(with_out), "-q"], "with_report")
        w = re.search(r"written in ([\d.]+) s", text)
        if w:
            in_run.append(float(w.group(1)))
            with_sim.append(total - float(w.group(1)))
    shutil.rmtree(with_out, ignore_errors=True)
    cpu = dict(_CPU)
    import sqlite3

    con = sqlite3.connect(out / "catalog.sqlite")
    cpu["runs"] = float(con.execute("SELECT SUM(wall) FROM runs WHERE status = 'done'").fetchone()[0] or 0.0)
    con.close()
    # baseline in the same run: the same store's report without digests (computed from the chunks)
    for f in out.glob("runs/r*/digest.bin"):
        f.unlink()
    no_digest, _ = _run(["report", str(out), "--force"], "no_digest")
    from stochveh.analysis.digest import compute_digest, digest_spec
    from stochveh.folder import read_manifest
    from stochveh.results.store import open_study, read_blocks, run_checksums, time_axis

    man = read_manifest(out)
    t = time_axis(out)
    spec = digest_spec(man, [c["name"] for c in man["channels"]], t, (man.get("template_hooks") or {}).get("analysis_channels"))
    blocks, _ = read_blocks(out, dict(list(run_checksums(out).items())[:8]))
    compute_digest(next(iter(blocks.values())), t, spec)  # compiled / loaded from the numba cache
    t0 = time.perf_counter()
    for b in blocks.values():
        compute_digest(b, t, spec)
    digest_ms = (time.perf_counter() - t0) / max(1, len(blocks)) * 1e3
    t0, c0 = time.perf_counter(), time.process_time()
    open_study(out)  # the store read alone: every done run's chunk decoded and checked
    read = (time.perf_counter() - t0, time.process_time() - c0)
    return {"label": label, "sims": sims, "reps": reps, "ratios": ratios, "executed": executed, "cpu": cpu,
            "cpu_rep": cpu_rep, "in_run": in_run, "with_sim": with_sim, "no_digest": no_digest, "digest_ms": digest_ms,
            "load": (load0, os.getloadavg()[0]), "noop": noop, "store_mb": _size(out / "results.zarr"),
            "digest_mb": _size(out / "runs") if (out / "runs").exists() else 0.0,
            "runs": int(m.group(1)) if m else -1, "codec": chunk_codec_of(out), "read": read,
            "startup": startup}


def chunk_codec_of(out: Path) -> str:
    from stochveh.results.store import chunk_codec

    return chunk_codec(out / "results.zarr") or "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("default", "512"))
    ap.add_argument("--duration", default="60 s", help="run duration of the 512-run study")
    ap.add_argument("--repeat", type=int, default=3, help="simulation + report pairs per study (medians printed)")
    ap.add_argument("--keep", action="store_true", help="keep the study folders")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="stochveh-bench-report-"))
    results = []
    try:
        if args.only in (None, "default"):
            results.append(measure("default study (128 runs x 10 s)", DEFAULT, tmp / "default", args.repeat))
        if args.only in (None, "512"):
            extra = _study_512(tmp, args.duration)
            results.append(measure(f"512 runs x {args.duration}", extra, tmp / "s512", args.repeat))
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (shared: read the ratios; "
          "CPU times are less sensitive to the load than wall times)")
    for r in results:
        c = r["cpu"]
        n = len(r["sims"])
        print(f"\n{r['label']}: {r['runs']} runs, store {r['store_mb']:.0f} MB ({r['codec']}), runs/ with digests "
              f"{r['digest_mb']:.0f} MB, load average {r['load'][0]:.1f} -> {r['load'][1]:.1f}; medians of {n}")
        print(f"  simulation   `stochveh run --no-report` {_median(r['sims']):7.2f} s wall  (runs executed in "
              f"{_median(r['executed']):.2f} s; the runs' own times sum to {c['runs']:.2f} s; each run's digest "
              f"{r['digest_ms']:.1f} ms of it)")
        print(f"  report       `stochveh report`          {_median(r['reps']):7.2f} s wall {_median(r['cpu_rep']):7.2f} s CPU")
        print(f"  ratio        report / simulation        {_median(r['ratios']):7.3f}  (target <= 0.20; each pair: "
              + ", ".join(f"{x:.3f}" for x in r["ratios"]) + ")")
        st = _median(r["startup"])
        work = [a - st for a in r["reps"]]
        print(f"  of which     start-up (Python, CLI, the report's libraries, no work) {st:.2f} s = "
              f"{st / _median(r['sims']):.3f} of the simulation; the rest, the report's work, "
              f"{_median(work):.2f} s = {_median([w / b for w, b in zip(work, r['sims'])]):.3f}")
        if r["in_run"]:
            shares = [a / b for a, b in zip(r["in_run"], r["with_sim"])]
            print(f"  in `stochveh run` with the report        {_median(r['in_run']):7.2f} s (its own timing line) = "
                  f"{_median(shares):.3f} of the rest of that command (" + ", ".join(f"{x:.3f}" for x in shares) + ")")
        print(f"  baseline     report of the same store without digests (computed from the chunks, as for an older "
              f"study) {r['no_digest']:.2f} s = {r['no_digest'] / _median(r['sims']):.3f} of the simulation")
        print(f"  store read   open_study (decode + crc32)  {r['read'][0]:7.2f} s wall {r['read'][1]:7.2f} s CPU "
              "(in-process, after imports: what the report no longer does)")
        print(f"  no-op resume `stochveh run` again        {r['noop']:7.2f} s wall {c['noop']:7.2f} s CPU  (target <= 2 s)")


if __name__ == "__main__":
    main()
