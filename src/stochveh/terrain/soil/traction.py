"""Closed-form and quadrature tractive effort of a track on soil (thesis §2.3, Eqs. 2.9-2.11).

A track of contact length l [m] and width b [m] at slip i moves each of its points rearward
relative to the ground, so a point a distance x behind the front of the contact has been
displaced by j = i x (Wong, *Theory of Ground Vehicles*, §2.4). With Mohr-Coulomb (Eq. 2.9) and
Janosi-Hanamoto (Eq. 2.10) the tractive effort (Eq. 2.11) is

    F = b ∫₀ˡ (c + p(x) tan φ) (1 - exp(-i x / K)) dx

For a uniform pressure p = W / (b l) this integrates to Wong's closed form

    F = (A c + W tan φ) [1 - K / (i l) (1 - exp(-i l / K))],   A = b l

:func:`tractive_effort` is that closed form; :func:`tractive_effort_distributed` evaluates the
integral for a given (measured) pressure distribution, exactly on each piece where p is
piecewise constant; :func:`slip_for_tractive_effort` inverts the closed form. SI units: forces
N, lengths m, pressures Pa, angles rad; slip i = 1 - V / (r ω) in (0, 1].
"""

from __future__ import annotations

import math

import numpy as np


def _shear_factor_mean(slip: float, length: float, k_shear: float) -> float:
    """Mean of 1 - exp(-i x / K) over 0 <= x <= l: 1 - K/(i l) (1 - exp(-i l / K))."""
    a = slip * length / k_shear
    if a < 1e-8:
        return 0.5 * a  # series: a/2 - a^2/6 + ...
    return 1.0 - (-math.expm1(-a)) / a


def tractive_effort(slip, weight: float, length: float, width: float, cohesion: float, phi: float,
                    k_shear: float):
    """Wong's tractive effort [N] of a uniformly loaded track at slip ``slip`` (thesis Eq. 2.11).

    ``F = (A c + W tan φ) [1 - K/(i l) (1 - exp(-i l/K))]`` with A = width × length [m²],
    W [N] the normal load carried by the contact, c [Pa], φ [rad], K [m]. ``slip`` may be an
    array; slip <= 0 gives 0 (no forward shear displacement).
    """
    if not (length > 0 and width > 0 and k_shear > 0 and weight >= 0):
        raise ValueError("tractive_effort needs length, width, K > 0 and weight >= 0")
    limit = cohesion * width * length + weight * math.tan(phi)
    i = np.asarray(slip, dtype=float)
    f = np.array([limit * _shear_factor_mean(float(s), length, k_shear) if s > 0 else 0.0 for s in i.ravel()])
    f = f.reshape(i.shape)
    return float(f) if f.ndim == 0 else f


def tractive_effort_distributed(slip: float, x, pressure, width: float, cohesion: float, phi: float,
                                k_shear: float) -> float:
    """Tractive effort [N] at slip ``slip`` for a track whose pressure is piecewise constant.

    ``x`` (n + 1 increasing edges [m], measured rearward from the front of the contact, x[0] >= 0)
    and ``pressure`` (n values [Pa], the pressure on [x[k], x[k+1]]; zero where a piece is not in
    contact) describe p(x). Integrates F = b Σ ∫ (c + p tan φ)(1 - exp(-i x/K)) dx exactly on
    each piece (j = i x from the front). Pieces with p = 0 carry no shear (no contact, no
    cohesion). Reduces to :func:`tractive_effort` for one piece from 0 to l.
    """
    x = np.asarray(x, dtype=float)
    p = np.asarray(pressure, dtype=float)
    if x.ndim != 1 or p.shape != (x.size - 1,) or np.any(np.diff(x) < 0) or x[0] < 0:
        raise ValueError("x must be n + 1 increasing edges >= 0 and pressure n values")
    if slip <= 0:
        return 0.0
    lam = k_shear / slip
    # ∫_a^b (1 - e^{-x/λ}) dx = (b - a) - λ (e^{-a/λ} - e^{-b/λ})
    ea = np.exp(-x[:-1] / lam)
    eb = np.exp(-x[1:] / lam)
    piece = (x[1:] - x[:-1]) - lam * (ea - eb)
    tau_max = np.where(p > 0.0, cohesion + p * math.tan(phi), 0.0)
    return float(width * np.sum(tau_max * piece))


def slip_for_tractive_effort(force: float, weight: float, length: float, width: float, cohesion: float,
                             phi: float, k_shear: float) -> float:
    """Slip in (0, 1) at which :func:`tractive_effort` equals ``force`` [N]."""
    f_full = tractive_effort(1.0, weight, length, width, cohesion, phi, k_shear)
    if not 0.0 < force < f_full:
        raise ValueError(f"force must be in (0, {f_full:.6g}) N (the efforts at slip 0 and 1), got {force!r}")
    from scipy.optimize import brentq

    return float(brentq(lambda s: tractive_effort(s, weight, length, width, cohesion, phi, k_shear) - force,
                        1e-12, 1.0, xtol=1e-14, rtol=1e-12))


__all__ = ["tractive_effort", "tractive_effort_distributed", "slip_for_tractive_effort"]
