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


__all__ = ["tractive_effort", "tractive_effort_distributed", "slip_for_tractive_effort", "terzaghi_factors",
           "bulldozing_coefficients"]


# -- bulldozing -------------------------------------------------------------------------------------
def terzaghi_factors(phi: float) -> tuple[float, float, float]:
    """Terzaghi's bearing capacity factors (N_c, N_q, N_gamma) for a friction angle ``phi`` [rad].

    N_q = exp(2 (3π/4 - φ/2) tan φ) / (2 cos²(π/4 + φ/2)) and N_c = (N_q - 1) cot φ (Terzaghi,
    *Theoretical Soil Mechanics*, 1943, general shear); Terzaghi gave N_gamma only as a chart, so
    Meyerhof's closed form N_gamma = (N_q - 1) tan(1.4 φ) (Meyerhof 1963) stands for it. φ = 28°:
    31.6, 17.8, 13.7 (Terzaghi's chart: 31.6, 17.8, 13.7). For φ -> 0 the limits N_c = 3π/2 + 1, N_q = 1, N_gamma = 0.
    """
    if not 0.0 <= phi < 0.5 * math.pi / 1.4:
        raise ValueError("terzaghi_factors needs 0 <= phi < 64 deg")
    n_q = math.exp(2.0 * (0.75 * math.pi - 0.5 * phi) * math.tan(phi)) / (2.0 * math.cos(0.25 * math.pi + 0.5 * phi) ** 2)
    n_c = (n_q - 1.0) / math.tan(phi) if phi > 1e-9 else 1.5 * math.pi + 1.0
    n_g = (n_q - 1.0) * math.tan(1.4 * phi)
    return n_c, n_q, n_g


def bulldozing_coefficients(width: float, cohesion: float, phi: float, unit_weight: float) -> tuple[float, float]:
    """(A, B) of the bulldozing resistance R_b = A z + B z² [N] at sinkage z [m] (Bekker).

    Bekker's bulldozing resistance of the soil pushed ahead of a sinking running gear, the passive
    earth pressure on its front: R_b = b (0.67 c z K_pc + 0.5 z² γ K_pγ) with
    K_pc = (N_c - tan φ) cos² φ and K_pγ = (2 N_γ / tan φ + 1) cos² φ (Bekker, *Theory of Land
    Locomotion*, 1956; Wong, *Theory of Ground Vehicles*, 4th ed., §2.7, rigid-wheel bulldozing;
    N_c, N_γ from :func:`terzaghi_factors`). ``width`` b [m], ``cohesion`` c [Pa], ``phi`` [rad],
    ``unit_weight`` γ [N/m³].
    """
    if not (width > 0 and cohesion >= 0 and phi > 0 and unit_weight >= 0):
        raise ValueError("bulldozing_coefficients needs width > 0, cohesion >= 0, phi > 0, unit_weight >= 0")
    n_c, _n_q, n_g = terzaghi_factors(phi)
    cos2 = math.cos(phi) ** 2
    k_pc = (n_c - math.tan(phi)) * cos2
    k_pg = (2.0 * n_g / math.tan(phi) + 1.0) * cos2
    return 0.67 * width * cohesion * k_pc, 0.5 * width * unit_weight * k_pg
