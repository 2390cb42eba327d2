"""Quarter-car kernel against its scipy ``solve_ivp`` twin (stochveh.vehicles.quarter_car.reference).

The twin is an independent formulation (absolute heights, gravity and free lengths, static state
found numerically, road read analytically from the terrain at every RHS call). The nonlinear
case drives over a 12 cm cosine bump at 40 km/h: the suspension goes into the bumpstop, then the
wheel leaves the ground; both must be reproduced.
"""

from __future__ import annotations

import numpy as np
import pytest

from stochveh.params import ParameterTree
from stochveh.vehicles.quarter_car.reference import D_FREE, R0, QuarterCarTwin, road_from_terrain

from quarter_car_roads import BumpRoad

G = 9.80665


@pytest.fixture(scope="module")
def bump_case(qc_template, qc_nominal):
    """Kernel and twin over the bump; the preset's asymmetric damper, given a cubic term too."""
    params = qc_nominal.with_values({"damper.compression.c3": 5.0e3, "damper.rebound.c2": 5.0e3})
    terrain = BumpRoad(2.0, 1.0, 0.12)
    sc = ParameterTree.from_nested({**qc_template.scenario_defaults, "duration": "1.5 s", "road_spacing": "0.002 m"})
    res = qc_template.simulate(params, sc, terrain, np.random.SeedSequence(0))
    twin = QuarterCarTwin(params, road_from_terrain(terrain, 0.0, 40 / 3.6))
    ref = twin.solve(res.time, rtol=1e-10, atol=1e-12, max_step=1e-3)
    return params, res, ref


def test_nonlinear_case_engages_bumpstop_and_lifts_the_tire(bump_case):
    params, res, ref = bump_case
    for ch in (res.channels, ref):
        assert np.max(ch["bumpstop_force"]) > 1000.0
        assert np.max(ch["suspension_travel"]) > params["bumpstop.clearance"] / params["motion_ratio"]
        assert np.mean(ch["tire_force"] == 0.0) > 0.05  # airborne for > 5 % of the record
        assert np.min(ch["tire_deflection"]) < -0.05  # a real gap, not just a force dip


def test_kernel_matches_solve_ivp_twin(bump_case):
    """Tolerances: 1e-3 of each channel's peak for kinematics and shock forces; 1 % of peak for
    the tire force, whose rate term sees the slope of the 2 mm road sampling (the kernel's linear
    interpolation) instead of the twin's analytic slope (c_t * V * h'' * dx / 2 ~ 200 N here)."""
    _, res, ref = bump_case
    for name, rel in (("sprung_displacement", 1e-3), ("unsprung_displacement", 1e-3), ("suspension_travel", 1e-3),
                      ("tire_deflection", 1e-3), ("sprung_accel", 1e-3), ("spring_force", 1e-3),
                      ("damper_force", 1e-3), ("bumpstop_force", 1e-3), ("tire_force", 1e-2), ("road_height", 1e-4)):
        got, want = res.channels[name], ref[name]
        scale = np.max(np.abs(want))
        assert np.max(np.abs(got - want)) <= rel * scale, name


def test_bumpstop_channel_follows_the_table(bump_case):
    params, res, _ = bump_case
    r = params["motion_ratio"]
    d = r * res.channels["suspension_travel"] - params["bumpstop.clearance"]
    want = np.where(d > 0, np.interp(d, params["bumpstop.deformation"], params["bumpstop.force"]), 0.0)
    np.testing.assert_allclose(res.channels["bumpstop_force"], want * params["bumpstop.scale"], rtol=1e-12, atol=1e-9)


def test_twin_settles_from_free_lengths_to_the_closed_form_static_deflections(qc_nominal):
    """Released with the spring at free length and the tire just touching, the damped twin comes
    to rest with the spring compressed by m_s g / (r^2 k) at the wheel and the tire by
    (m_s + m_u) g / k_t -- the design height the kernel starts from."""
    twin = QuarterCarTwin(qc_nominal, lambda t: (0.0, 0.0))
    y0 = np.array([R0 + D_FREE, 0.0, R0, 0.0])
    t = np.linspace(0.0, 8.0, 801)
    sol_z = twin.solve(t, y0=y0, rtol=1e-10, atol=1e-12)
    m_s, m_u = qc_nominal["sprung_mass"], qc_nominal["unsprung_mass"]
    r, k, k_t = qc_nominal["motion_ratio"], qc_nominal["spring.rate"], qc_nominal["tire.rate"]
    tire_sag = (m_s + m_u) * G / k_t
    spring_sag = m_s * G / (r * r * k)
    # displacements are reported from the numerically found rest state: the release point sits
    # (spring_sag + tire_sag) above it for the body and tire_sag above it for the wheel
    assert sol_z["sprung_displacement"][0] == pytest.approx(spring_sag + tire_sag, rel=1e-9)
    assert sol_z["unsprung_displacement"][0] == pytest.approx(tire_sag, rel=1e-9)
    assert abs(sol_z["sprung_displacement"][-1]) < 1e-5 and abs(sol_z["unsprung_displacement"][-1]) < 1e-5
    assert sol_z["tire_force"][-1] == pytest.approx((m_s + m_u) * G, rel=1e-4)
    assert sol_z["spring_force"][-1] == pytest.approx(m_s * G / r, rel=1e-4)
