"""Fixtures of the quarter-car validation tests (test_quarter_car_linear.py, test_quarter_car_twin.py)."""

import pytest

from stochveh.vehicles import get_template


@pytest.fixture(scope="module")
def qc_template():
    """The quarter-car template."""
    return get_template("quarter_car")


@pytest.fixture(scope="module")
def qc_nominal(qc_template):
    """The nominal parameters of the quarter-car preset ``truck_front_corner``."""
    return qc_template.nominal("truck_front_corner")
