"""Shared by the report tests: a small quarter-car study (two populations, optionally a speed
grid) and the report of a study folder as text to compare (the page without its time stamp and
with the figure element numbers normalised, and every interactive figure file)."""

from __future__ import annotations

import re

from quarter_car_studies import quarter_car_study_text

#: what the report tests add to the small quarter-car study (``{grid}``: the optional speed grid)
SMALL_QC_TAIL = """\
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
    """The small quarter-car study (LHS, tagged factors) with :data:`SMALL_QC_TAIL` (``grid``: two
    speeds, 17 and 30 mph)."""
    tail = SMALL_QC_TAIL.format(jobs=jobs, n_boot=n_boot, n_boot_rel=n_boot_rel, damper_transfer=damper_transfer,
                                grid='[grid]\n"scenario.speed" = ["17 mph", "30 mph"]\n' if grid else "")
    return quarter_car_study_text(name, seed, duration, samples, tags=True, tail=tail)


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
