"""Scale of the runner: a 5,000-run study of very short quarter-car runs through the Dask
LocalCluster (2 workers) and, as the baseline in the same run, through the process executor
(2 workers); then the framework's overhead per run on a 1,000-run study (serial).

Printed per executor: preparation and execution time, runs per second, the coordinator's peak
memory (``getrusage`` peak RSS of the coordinator process, which for Dask includes its in-process
scheduler) and how much its RSS grew while the runs executed (sampled from /proc every 20 ms:
bounded, as results are streamed, not gathered), and the store's size on disk. The overhead per
run is (prepare + execute wall time - time spent inside the template's ``simulate``) / runs.

Each measurement runs in a fresh coordinator process (so peak memory is its own)::

    python benchmarks/scale.py                 # 5000 runs, 2 workers, dask and process, overhead
    python benchmarks/scale.py --runs 1000 --executors process
    python benchmarks/scale.py --executors slurm,process --start-slurm   # SLURM worker jobs (root, slurm-wlm)

``--executors slurm`` uses the SLURM of ``SLURM_CONF`` (or, with ``--start-slurm``, the single-node
test SLURM of tests/integration/slurm_testcluster.py, started in the temporary folder); the worker jobs
get ``--batch`` (JSON of ``[execution.batch]``), ``--workers`` jobs of one core at most. Its execution
time includes submitting the jobs and waiting for them to start.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

def write_study(path: Path, runs: int, duration: str) -> Path:
    """A study of exactly ``runs`` runs (2 road classes x (samples + nominal))."""
    if runs % 2 or runs < 4:
        raise SystemExit("--runs must be an even number >= 4")
    # the study text of the tests (tests/quarter_car_studies.py), as for slurm_testcluster below
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from quarter_car_studies import road_classes_study_text

    # Monte Carlo design: the LHS space-filling optimisation is quadratic in the samples
    path.write_text(road_classes_study_text("scale", duration, runs // 2 - 1, method="mc",
                                            tail="[outputs]\nreport = false\n"))
    return path


def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


class _Sampler(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.peak = _rss_kb()
        self.stop = threading.Event()

    def run(self):
        while not self.stop.wait(0.02):
            self.peak = max(self.peak, _rss_kb())


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def child_execute(study: Path, out: Path, executor: str, workers: int, batch: str = "{}") -> dict:
    """One coordinator: prepare and execute, measured."""
    from stochveh.runner.core import execute, prepare_study

    t0 = time.perf_counter()
    sr = prepare_study(study, out)
    t_prep = time.perf_counter() - t0
    base = _rss_kb()
    sampler = _Sampler()
    sampler.start()
    t1 = time.perf_counter()
    opts = {"batch": json.loads(batch), "study_name": "scale", "study_dir": out} if executor in ("slurm", "pbs") else {}
    summary = execute(sr, jobs=workers, executor=executor, progress=False, **opts)
    t_exec = time.perf_counter() - t1
    sampler.stop.set()
    sampler.join()
    return {"executor": executor, "runs": sr.n_runs, "done": summary.counts["done"], "prepare_s": t_prep,
            "execute_s": t_exec, "rss_before_execute_mb": base / 1024, "rss_growth_execute_mb": (sampler.peak - base) / 1024,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "store_mb": _size(out / "results.zarr") / 2**20, "folder_mb": _size(out) / 2**20}


def child_overhead(study: Path, out: Path) -> dict:
    """Serial, in this process: wall time minus the time inside ``simulate`` = framework overhead."""
    from stochveh.runner.core import execute, prepare_study
    from stochveh.vehicles.base import get_template

    tpl = get_template("quarter_car")
    inner = {"t": 0.0, "n": 0}
    original = type(tpl).simulate

    def timed(self, *a, **k):
        t = time.perf_counter()
        try:
            return original(self, *a, **k)
        finally:
            inner["t"] += time.perf_counter() - t
            inner["n"] += 1

    type(tpl).simulate = timed
    # warm the numba kernels (compiled or loaded from cache) outside the measurement
    warm = out.with_name(out.name + "-warm")
    execute(prepare_study(study, warm, overrides=["scenario.duration=0.05 s"]), executor="serial", progress=False)
    inner.update(t=0.0, n=0)
    t0 = time.perf_counter()
    sr = prepare_study(study, out)
    t_prep = time.perf_counter() - t0
    t1 = time.perf_counter()
    summary = execute(sr, executor="serial", progress=False)
    t_exec = time.perf_counter() - t1
    n = sr.n_runs
    return {"runs": n, "done": summary.counts["done"], "simulated": inner["n"], "prepare_s": t_prep, "execute_s": t_exec,
            "simulate_s": inner["t"], "overhead_ms_per_run": 1e3 * (t_prep + t_exec - inner["t"]) / n,
            "prepare_ms_per_run": 1e3 * t_prep / n, "execute_overhead_ms_per_run": 1e3 * (t_exec - inner["t"]) / n}


def _spawn(args: list[str]) -> dict:
    res = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"child {args} failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executors", default="dask,process")
    ap.add_argument("--duration", default="0.2 s", help="simulated time per run")
    ap.add_argument("--overhead-runs", type=int, default=1000, help="0 to skip the overhead measurement")
    ap.add_argument("--keep", type=Path, help="keep the study folders here")
    ap.add_argument("--batch", default='{"cores": 1, "memory": "1 GB"}', help="[execution.batch] as JSON (slurm/pbs)")
    ap.add_argument("--start-slurm", action="store_true", help="start the single-node test SLURM for --executors slurm")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        kind, study, out, *rest = a.child
        res = child_overhead(Path(study), Path(out)) if kind == "overhead" else \
            child_execute(Path(study), Path(out), kind, int(rest[0]), *rest[1:])
        print(json.dumps(res))
        return

    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="stochveh-scale-"))
    root.mkdir(parents=True, exist_ok=True)
    slurm = None
    try:
        if a.start_slurm:
            sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "integration"))
            import slurm_testcluster

            slurm = slurm_testcluster.start(root / "slurm")
            os.environ["SLURM_CONF"] = str(slurm.conf)
            if "interface" not in a.batch:
                a.batch = json.dumps({**json.loads(a.batch), "interface": "lo"})
        study = write_study(root / "scale.toml", a.runs, a.duration)
        print(f"{a.runs} quarter-car runs of {a.duration} (100 Hz output), {a.workers} workers, on "
              f"{os.cpu_count()} cores")
        print(f"{'executor':10s} {'prepare s':>9s} {'execute s':>9s} {'runs/s':>8s} {'peak RSS MB':>11s} "
              f"{'RSS growth MB':>13s} {'store MB':>8s} {'folder MB':>9s}")
        results = {}
        for ex in a.executors.split(","):
            out = root / f"study-{ex}"
            shutil.rmtree(out, ignore_errors=True)
            r = _spawn(["--child", ex, str(study), str(out), str(a.workers), a.batch])
            if r["done"] != a.runs:
                raise SystemExit(f"{ex}: only {r['done']} of {a.runs} runs done")
            results[ex] = r
            print(f"{ex:10s} {r['prepare_s']:9.2f} {r['execute_s']:9.2f} {r['runs'] / r['execute_s']:8.1f} "
                  f"{r['peak_rss_mb']:11.1f} {r['rss_growth_execute_mb']:13.1f} {r['store_mb']:8.2f} {r['folder_mb']:9.2f}")
        for name in ("dask", "slurm"):
            if name in results and "process" in results:
                d, p = results[name], results["process"]
                print(f"{name} / process: execution time x{d['execute_s'] / p['execute_s']:.2f}, "
                      f"peak coordinator memory x{d['peak_rss_mb'] / p['peak_rss_mb']:.2f}")
        if a.overhead_runs:
            ostudy = write_study(root / "overhead.toml", a.overhead_runs, a.duration)
            out = root / "study-overhead"
            shutil.rmtree(out, ignore_errors=True)
            o = _spawn(["--child", "overhead", str(ostudy), str(out)])
            print(f"framework overhead on {o['runs']} serial runs: {o['overhead_ms_per_run']:.2f} ms per run "
                  f"(prepare {o['prepare_ms_per_run']:.2f} + execute {o['execute_overhead_ms_per_run']:.2f}; "
                  f"simulate itself {1e3 * o['simulate_s'] / o['runs']:.2f} ms per run); target <= 20 ms")
    finally:
        if slurm is not None:
            slurm.stop()
        if not a.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
