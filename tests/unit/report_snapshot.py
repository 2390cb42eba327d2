"""The report of a study folder as text to compare: the page without its time stamp and with the
figure element numbers normalised, and every interactive figure file (shared by the report
tests)."""

from __future__ import annotations

import re


def snapshot(out, jobs: int = 1, figures: str | None = None) -> tuple[str, dict[str, str]]:
    from stochveh.report.html import write_report

    page = write_report(out, jobs=jobs, figures=figures, force=True).read_text()
    page = re.sub(r"fig-\d+-", "fig-N-", page)
    page = re.sub(r"<td>report written</td><td>[^<]*</td>", "", page)
    figs = {p.name: re.sub(r'^stochvehFigure\("fig-\d+-', 'stochvehFigure("fig-N-', p.read_text())
            for p in sorted((out / "report" / "figures").glob("*.js"))}
    return page, figs
