"""Quarter-car kernel against the closed forms of the linear 2-DOF quarter-car.

References (all written out here, independently of the model code):
* static loads and deflections: body share m_s g carried by the spring through the lever,
  F_spring = m_s g / r along the shock; tire load (m_s + m_u) g, deflection (m_s + m_u) g / k_t;
* undamped natural frequencies: roots of det(K - w^2 M) = 0,
  m_s m_u w^4 - (k_w (m_s + m_u) + k_t m_s) w^2 + k_w k_t = 0, with wheel rate k_w = k r^2;
* frequency response of sprung acceleration to road height (damped, linear damper c_w = c r^2):
  a_s / z_r = -w^2 (k_t + i w c_t)(k_w + i w c_w) / D(w),
  D = (k_w + i w c_w - w^2 m_s)(k_w + k_t + i w (c_w + c_t) - w^2 m_u) - (k_w + i w c_w)^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stochveh.params import ParameterTree
from stochveh.terrain.base import FlatTerrain

from quarter_car_roads import BumpRoad

G = 9.80665


class SineRoad:
    """z = amplitude * sin(2 pi x / wavelength) for x >= 0, flat before."""

    def __init__(self, amplitude: float, wavelength: float):
        self.a, self.wl = amplitude, wavelength

    def height(self, x, y):
        x = np.asarray(x, dtype=float)
        return np.where(x > 0, self.a * np.sin(2 * np.pi * x / self.wl), 0.0) + 0.0 * np.asarray(y)

    def friction(self, x, y):
        return np.full(np.shape(x), 0.8)

    soil = None


def scenario(template, **kw):
    return ParameterTree.from_nested({**template.scenario_defaults, **kw})


def linear_params(nominal, damping=True):
    """The preset made linear: a symmetric linear damper (mean of the two c1), no c2/c3."""
    c = 0.5 * (nominal["damper.compression.c1"] + nominal["damper.rebound.c1"])
    upd = {f"damper.{b}.c{j}": 0.0 for b in ("compression", "rebound") for j in (2, 3)}
    upd.update({"damper.compression.c1": c, "damper.rebound.c1": c})
    if not damping:
        upd.update({"damper.scale": 0.0, "tire.damping": 0.0})
    return nominal.with_values(upd)


def test_flat_road_stays_at_design_height_with_closed_form_static_loads(qc_template, qc_nominal):
    res = qc_template.simulate(qc_nominal, scenario(qc_template), FlatTerrain(z0=0.37), np.random.SeedSequence(0))
    ch = res.channels
    for name in ("sprung_accel", "suspension_travel", "damper_force", "bumpstop_force", "sprung_displacement",
                 "unsprung_displacement", "road_height"):
        assert np.all(ch[name] == 0.0), name  # exactly: static loads cancel, no drift
    m_s, m_u = qc_nominal["sprung_mass"], qc_nominal["unsprung_mass"]
    r, k_t = qc_nominal["motion_ratio"], qc_nominal["tire.rate"]
    np.testing.assert_allclose(ch["spring_force"], m_s * G / r, rtol=1e-12)
    np.testing.assert_allclose(ch["tire_force"], (m_s + m_u) * G, rtol=1e-12)
    np.testing.assert_allclose(ch["tire_deflection"], (m_s + m_u) * G / k_t, rtol=1e-12)
    assert res.time.size == 5001 and res.time[-1] == 10.0


def _peak_frequency(signal, rate, band):
    """Frequency of the largest spectral peak in ``band`` (Hann window, 16x zero padding,
    parabolic interpolation of the log magnitude)."""
    x = (signal - signal.mean()) * np.hanning(signal.size)
    n = 16 * signal.size
    spec = np.abs(np.fft.rfft(x, n))
    f = np.fft.rfftfreq(n, 1.0 / rate)
    idx = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    i = idx[np.argmax(spec[idx])]
    a, b, c = np.log(spec[i - 1 : i + 2])
    return f[i] + 0.5 * (a - c) / (a - 2 * b + c) * (f[1] - f[0])


def test_natural_frequencies_from_free_vibration(qc_template, qc_nominal):
    params = linear_params(qc_nominal, damping=False)
    m_s, m_u = params["sprung_mass"], params["unsprung_mass"]
    k_w = params["spring.rate"] * params["motion_ratio"] ** 2
    k_t = params["tire.rate"]
    bq = k_w * (m_s + m_u) + k_t * m_s
    disc = math.sqrt(bq * bq - 4 * m_s * m_u * k_w * k_t)
    f_body = math.sqrt((bq - disc) / (2 * m_s * m_u)) / (2 * math.pi)
    f_hop = math.sqrt((bq + disc) / (2 * m_s * m_u)) / (2 * math.pi)
    # a 5 mm bump sets both modes ringing; undamped, they ring on for the whole record
    res = qc_template.simulate(params, scenario(qc_template, duration="40 s", road_spacing="0.002 m"),
                               BumpRoad(1.0, 0.5, 0.005), np.random.SeedSequence(0))
    keep = res.time > 0.5
    zs, zu = res.channels["sprung_displacement"][keep], res.channels["unsprung_displacement"][keep]
    assert np.max(np.abs(res.channels["suspension_travel"])) < 0.03  # stayed linear: no bumpstop
    assert np.min(res.channels["tire_force"]) > 0  # and no lift-off
    body = _peak_frequency(zs, 500.0, (0.3, 4.0))
    hop = _peak_frequency(zu, 500.0, (5.0, 20.0))
    assert body == pytest.approx(f_body, rel=1e-4)
    assert hop == pytest.approx(f_hop, rel=1e-4)
    # HMMWV-like ride: body near 1.3 Hz, wheel hop near 9.5 Hz
    assert 1.1 < f_body < 1.5 and 8.0 < f_hop < 11.0


@pytest.mark.parametrize("freq", [0.7, 1.3, 3.0, 6.0, 9.5, 15.0])
def test_frequency_response_of_sprung_acceleration(qc_template, qc_nominal, freq):
    params = linear_params(qc_nominal)
    m_s, m_u, r = params["sprung_mass"], params["unsprung_mass"], params["motion_ratio"]
    k_w, c_w = params["spring.rate"] * r * r, params["damper.compression.c1"] * r * r
    k_t, c_t = params["tire.rate"], params["tire.damping"]
    w = 2 * math.pi * freq
    num = (k_t + 1j * w * c_t) * (k_w + 1j * w * c_w)
    den = (k_w + 1j * w * c_w - w * w * m_s) * (k_w + k_t + 1j * w * (c_w + c_t) - w * w * m_u) - (k_w + 1j * w * c_w) ** 2
    expected = abs(-w * w * num / den)

    speed = 40 / 3.6
    amplitude = 0.002
    res = qc_template.simulate(params, scenario(qc_template, duration="6 s", road_spacing="0.002 m"),
                               SineRoad(amplitude, speed / freq), np.random.SeedSequence(0))
    t = res.time
    steady = t >= 3.0  # body-mode transients decay as exp(-3.5 t)
    basis = np.column_stack([np.sin(w * t[steady]), np.cos(w * t[steady]), np.ones(steady.sum())])
    coef, *_ = np.linalg.lstsq(basis, res.channels["sprung_accel"][steady], rcond=None)
    measured = math.hypot(coef[0], coef[1]) / amplitude
    assert np.min(res.channels["tire_force"]) > 0 and np.max(res.channels["bumpstop_force"]) == 0  # linear regime
    assert measured == pytest.approx(expected, rel=1e-3)
