"""Study files of the small quarter-car studies that several tests (and benchmarks/scale.py) run.

One home for the text they share: the quarter-car template (preset ``truck_front_corner``) at
40 km/h on an ISO 8608 class D road, output at 100 Hz, a design with the nominal row, spring rate
N(1, 0.05^2) and damper scale U(0.9, 1.1) uncertain (multiplicative). Each user appends its own
tail (further factors, grid, degraded population, outputs, analysis).

Importable from every test as ``quarter_car_studies``: pytest puts this folder (the one of
tests/conftest.py) on ``sys.path``.
"""

from __future__ import annotations

#: the tire-rate factor N(1, 0.08^2) and the grid over ISO 8608 classes C and E
TIRE_AND_ROAD_CLASSES = """\
[[factors]]
path = "tire.rate"
dist = "normal"
std = 0.08
[grid]
"terrain.class" = ["C", "E"]
"""


def quarter_car_study_text(name: str, seed: int, duration: str, samples: int, method: str = "lhs",
                           tags: bool = False, tail: str = "") -> str:
    """The study file: ``samples`` design rows by ``method`` plus the nominal, then ``tail``
    (``tags``: the spring factor tagged ``stiffness``, the damper factor ``damping``)."""
    stiffness = 'tags = ["stiffness"]\n' if tags else ""
    damping = 'tags = ["damping"]\n' if tags else ""
    return f"""\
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
method = "{method}"
samples = {samples}
include_nominal = true
[[factors]]
path = "spring.rate"
dist = "normal"
std = 0.05
{stiffness}[[factors]]
path = "damper.scale"
dist = "uniform"
rel = 0.10
{damping}{tail}"""


def road_classes_study_text(name: str, duration: str, samples: int, method: str = "lhs", tail: str = "") -> str:
    """The study of 2 x (samples + 1) runs on ISO 8608 class C and E roads (seed 20091208), the
    tire rate uncertain too; then ``tail``."""
    return quarter_car_study_text(name, 20091208, duration, samples, method=method, tail=TIRE_AND_ROAD_CLASSES + tail)
