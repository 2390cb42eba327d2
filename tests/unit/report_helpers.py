"""Shared by the report tests: a small quarter-car study (two populations, optionally a speed
grid) and the report of a study folder as text to compare (the page without its time stamp and
with the figure element numbers normalised, and every interactive figure file)."""

from __future__ import annotations

import re

SMALL_QC = """\
type = "study"
name = "{name}"
seed = {seed}
[model]
template = "quarter_car"
preset = "truck_front_corner"
[scenario]
duration = "{duration}"
speed = "40 km/h"
output_rate = "100 Hz"
[terrain]
kind = "iso8608"
class = "D"
[design]
method = "lhs"
samples = {samples}
include_nominal = true
[[factors]]
path = "spring.rate"
dist = "normal"
std = 0.05
tags = ["stiffness"]
[[factors]]
path = "damper.scale"
dist = "uniform"
rel = 0.10
tags = ["damping"]
{grid}[degrade]
nominal = {{ damping = 0.70 }}
[outputs]
channels = ["spring_force", "damper_force", "sprung_accel"]
[execution]
jobs = {jobs}
[analysis]
[analysis.fatigue]
sn = {{ detail_category = "71 MPa", m = 3 }}
transfer = {{ spring_force = 5.0e3, damper_force = {damper_transfer} }}
[analysis.sensitivity]
n_boot = {n_boot}
n_windows = 4
[analysis.reliability]
n_boot = {n_boot_rel}
"""


def small_qc(name: str, seed: int, duration: str, samples: int, grid: bool, jobs: int, damper_transfer: str,
             n_boot: int, n_boot_rel: int) -> str:
    """The study file of :data:`SMALL_QC` (``grid``: two speeds, 17 and 30 mph)."""
    return SMALL_QC.format(name=name, seed=seed, duration=duration, samples=samples, jobs=jobs, n_boot=n_boot,
                           n_boot_rel=n_boot_rel, damper_transfer=damper_transfer,
                           grid='[grid]\n"scenario.speed" = ["17 mph", "30 mph"]\n' if grid else "")


def run_small(tmp_path_factory, prefix: str, text: str, n_done: int):
    """Run the study ``text`` in a fresh folder (no report); returns (study file, study folder)."""
    from stochveh.runner import run_study

    tmp = tmp_path_factory.mktemp(prefix)
    f = tmp / "qc.toml"
    f.write_text(text)
    out = tmp / "out"
    s = run_study(f, out=out, progress=False, report=False)
    assert s.counts["done"] == n_done
    return f, out


def snapshot(out, jobs: int = 1, figures: str | None = None) -> tuple[str, dict[str, str]]:
    from stochveh.report.html import write_report

    page = write_report(out, jobs=jobs, figures=figures, force=True).read_text()
    page = re.sub(r"fig-\d+-", "fig-N-", page)
    page = re.sub(r"<td>report written</td><td>[^<]*</td>", "", page)
    figs = {p.name: re.sub(r'^stochvehFigure\("fig-\d+-', 'stochvehFigure("fig-N-', p.read_text())
            for p in sorted((out / "report" / "figures").glob("*.js"))}
    return page, figs
