"""Figures of the soil library (matplotlib, Agg backend): thesis Figs. 2.5, 2.7, 2.8 and stress fields.

Every curve is computed with the library's own kernels, so the figures show what the force
element does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import kernels as K
from . import stress as S
from .grid import SoilGrid
from .params import load_preset, preset_info, soil_vector


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path) -> Path:
    """Lay out ``fig``, write it to ``path`` (120 dpi, format from the suffix), close it."""
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _finish_curves(plt, fig, ax, path, xlabel: str, ylabel: str, title: str) -> Path:
    """Axis labels, title, a light grid and the legend of a curve plot; then :func:`_save`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def pressure_sinkage_curves(presets=("dry_sand", "heavy_clay", "snow"), width: float = 0.1,
                            z_max: float = 0.1, n: int = 201) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{preset: (z [m], p [Pa])} on the Bekker curve (Eq. 2.8) for a plate of width ``width``."""
    z = np.linspace(0.0, z_max, n)
    out = {}
    for name in presets:
        s = load_preset(name)
        p = np.array([K.bekker_pressure(zi, width, s["k_c"], s["k_phi"], s["n"]) for zi in z])
        out[name] = (z, p)
    return out


def plot_pressure_sinkage(path: Path, presets=("dry_sand", "heavy_clay", "snow"), width: float = 0.1,
                          z_max: float = 0.1) -> Path:
    """Thesis Fig. 2.5: pressure-sinkage of sand, clay and snow for a plate of width b."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for name, (z, p) in pressure_sinkage_curves(presets, width, z_max).items():
        ax.plot(z * 100, p / 1e3, label=preset_info(name)["description"] or name)
    return _finish_curves(plt, fig, ax, path, "sinkage z [cm]", "pressure p [kPa]",
                          f"Bekker pressure-sinkage (Eq. 2.8), b = {width * 100:g} cm")


def plot_shear_curves(path: Path, preset: str = "dry_sand", pressures=(10e3, 25e3, 50e3),
                      j_max: float = 0.08) -> Path:
    """Thesis Fig. 2.7: Janosi-Hanamoto shear stress vs shear displacement (Eq. 2.10)."""
    plt = _pyplot()
    s = load_preset(preset)
    j = np.linspace(0.0, j_max, 301)
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for p in pressures:
        tau = np.array([K.shear_stress(p, ji, s["c"], s["phi"], s["K"]) for ji in j])
        ax.plot(j * 100, tau / 1e3, label=f"p = {p / 1e3:g} kPa")
        ax.axhline((s["c"] + p * np.tan(s["phi"])) / 1e3, color="0.6", lw=0.6, ls=":")
    ax.axvline(s["K"] * 100, color="0.4", lw=0.8, ls="--", label=f"K = {s['K'] * 1000:g} mm")
    return _finish_curves(plt, fig, ax, path, "shear displacement j [cm]", "shear stress tau [kPa]",
                          f"Janosi-Hanamoto shear (Eq. 2.10), {preset}")


def repetitive_loading_path(preset: str = "dry_sand", width: float = 0.1, z_a: float = 0.03, z_c: float = 0.05,
                            n: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """(z, p) of a load-unload-reload cycle 0-A-B-A-C driven through the force element (Fig. 2.8)."""
    vec = soil_vector(load_preset(preset))
    grid = SoilGrid.empty(0.05)
    z = np.r_[np.linspace(0, z_a, n), np.linspace(z_a, 0.0, n), np.linspace(0.0, z_c, 2 * n)]
    p = np.empty_like(z)
    for k, zk in enumerate(z):
        out = grid.patch_forces(vec, np.array([[0.01, 0.01, -zk]]), [0, 0, 0], [0, 0, 1], [1e-4], width, 1e-3, k)
        p[k] = out[0, K.OUT_P]
    return z, p


def plot_repetitive_loading(path: Path, preset: str = "dry_sand", width: float = 0.1) -> Path:
    """Thesis Fig. 2.8: loading on the Bekker curve, unloading/reloading on k_u = k0 + A_u z_u."""
    plt = _pyplot()
    z, p = repetitive_loading_path(preset, width)
    zz = np.linspace(0, z.max(), 200)
    s = load_preset(preset)
    bek = (s["k_c"] / width + s["k_phi"]) * zz ** s["n"]
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    ax.plot(zz * 100, bek / 1e3, color="0.7", lw=3, label="Bekker curve (Eq. 2.8)")
    ax.plot(z * 100, p / 1e3, color="C3", lw=1.2, label="element path 0-A-B-A-C")
    n = len(z) // 4
    for label, k in (("A", n - 1), ("B", int(np.argmax(p[n:2 * n] <= 0)) + n), ("C", len(z) - 1)):
        ax.annotate(label, (z[k] * 100, p[k] / 1e3), textcoords="offset points", xytext=(4, 4))
    return _finish_curves(plt, fig, ax, path, "sinkage z [cm]", "pressure p [kPa]",
                          f"Repetitive loading (Eqs. 2.12, 2.13), {preset}, b = {width * 100:g} cm")


def plot_stress_field(path: Path, loads, nu: float = 3.0, half_width: float = 1.0, depth_max: float = 1.5,
                      n: int = 121, title: str = "") -> Path:
    """Contours of sigma_z [kPa] in the vertical x-depth plane through y = 0 under point ``loads``.

    ``loads`` = (load_x, load_y, vertical, horizontal_x) as returned by the footprint helpers.
    """
    plt = _pyplot()
    lx, ly, w, h = loads
    x = np.linspace(-half_width, half_width, n)
    d = np.linspace(depth_max / n, depth_max, n)
    X, D = np.meshgrid(x, d)
    sig = S.footprint_stress(X, 0.0, D, lx, ly, w, h, nu=nu)[:, 2].reshape(X.shape)
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    peak = np.percentile(np.abs(sig), 99)
    signed = bool(np.any(sig < 0))
    levels = np.linspace(-peak, peak, 25) / 1e3 if signed else np.linspace(0, peak, 13) / 1e3
    cs = ax.contourf(X, D, sig / 1e3, levels=levels, cmap="RdBu_r" if signed else "viridis", extend="both")
    fig.colorbar(cs, ax=ax, label="sigma_z [kPa] (compression > 0)")
    ax.invert_yaxis()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("depth [m]")
    ax.set_title(title or f"vertical stress under the footprint, nu = {nu:g}")
    return _save(plt, fig, path)
