"""Fatigue of one channel over an ensemble: rainflow cycles, S-N damage, damage-equivalent load.

Rainflow counting (ASTM E1049-85 (2017), section 5.4.4)
    The load history is reduced to its reversals (peaks and valleys, the end points included),
    then the three-point rule extracts closed cycles; a range that contains the starting point
    is counted as a *half* cycle and the starting point is discarded; what is left at the end
    (the *residue*) is counted as half cycles. Counting is delegated to the ``rainflow``
    package (3.x) on request (``engine="rainflow"``), which implements exactly this procedure
    and reproduces the standard's example (Fig. 6 / Table 4: ranges 3, 4, 6, 8, 9 with counts
    0.5, 1.5, 0.5, 1.0, 0.5; checked in ``tests/validation/test_analysis_fatigue.py``). That
    package is pure Python (about 50 ms per 10^5 samples here: 30 s for a 512-run x 60 s
    study), so the default engine is a numba kernel (:mod:`~stochveh.analysis.rainflow`) of the same
    three-point stack procedure over the reversals, tested cycle for cycle against the
    package on random histories.

    ``repeating=True`` applies section 5.4.5 ("simplified rainflow counting for repeating
    histories"): the history is closed on itself and rotated to start and end at its maximum,
    so every range pairs into closed cycles and no open residue is left (the right choice when
    the run is one block of a duty cycle repeated many times). The rotated loop is counted by
    the same routine, so a closed cycle may appear as two half cycles of equal range and mean;
    sums (cycle totals, damage) equal those of one block inside a long repetition.

S-N curve (Basquin) and Miner's rule
    ``N(S) = C S^-m`` cycles to failure at stress range ``S`` [Pa] (``C`` in Pa^m). The
    amplitude form ``S_a = S_f' (2N)^b`` (Basquin 1910; ``S_a = S/2``, ``S_f'`` the fatigue
    strength coefficient, ``b < 0``) is the same curve with ``m = -1/b`` and
    ``C = 2^(m-1) S_f'^m``. Ranges at or below ``cutoff`` do no damage (default 0: a single
    slope with no fatigue limit, which is conservative). Optional Goodman mean-stress
    correction: ``S_a,eq = S_a / (1 - S_m / S_u)`` for tensile means ``S_m > 0`` (compressive
    means are left uncorrected, the usual conservative convention).

    Palmgren-Miner damage: ``D = sum_i n_i / N(S_i)`` (half cycles have ``n_i = 0.5``); failure
    is predicted at ``D = 1`` and ``1/D`` is the number of repeats of the run to failure.
    Assumptions: linear damage accumulation, no sequence effects, uniaxial stress
    proportional (or mapped by ``transfer``) to the channel.

Load to stress
    ``transfer`` is a factor [Pa per channel unit] or a callable mapping the load history to a
    stress history. A callable is applied to the history *before* counting, so nonlinear
    transfers are exact; a factor f scales the cycles counted on the channel itself (rainflow
    is scale-free: ranges times |f|, means times f, the same pairs), which lets the run workers
    count each history once for the report. The default factor 1 is a placeholder that makes the numbers relative only.

Damage-equivalent load
    ``L_eq = (sum_i n_i S_i^m / N_eq)^(1/m)``: the constant range that gives the same damage
    in ``N_eq`` cycles under slope ``m``. It depends only on ``m``, not on ``C``, so it is the
    robust comparison between runs when the S-N level is uncertain. By default
    ``N_eq = f_eq * T`` with ``f_eq = 1 Hz`` and ``T`` the run duration.

Default curve
    :data:`GENERIC_STEEL`: EN 1993-1-9 (Eurocode 3, fatigue) detail category 160 (rolled steel
    products, Table 8.1), ``N * S^3 = 2e6 * (160 MPa)^3`` with a single slope ``m = 3`` and
    no cut-off. A labelled placeholder: give the real curve and transfer for real damage.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..errors import SpecError
from .reliability import RunSelection, finite_values, new_axes, valid_runs

# ---------------------------------------------------------------------------------------------
# rainflow counting (stochveh.analysis.rainflow)
# ---------------------------------------------------------------------------------------------

from .rainflow import Cycles, rainflow_cycles, reversals  # noqa: E402,F401 - part of this module's API


def _binned(which: np.ndarray, n: int, x: np.ndarray, x_edges: np.ndarray, y: np.ndarray, y_edges: np.ndarray,
            w: np.ndarray) -> np.ndarray:
    """Sums of ``w`` per (``which``, x bin, y bin): an (n, len(x_edges) - 1, len(y_edges) - 1)
    array, each layer the ``np.histogram2d`` of that run's cycles (the same bins: right-open,
    the last edge closed, values outside dropped)."""
    def index(v, edges):
        i = np.searchsorted(edges, v, side="right")
        i[v == edges[-1]] -= 1  # the last bin includes its right edge
        return i

    nx, ny = x_edges.size + 1, y_edges.size + 1  # with an outlier bin on either side
    flat = (which * nx + index(x, x_edges)) * ny + index(y, y_edges)
    hist = np.bincount(flat, weights=w, minlength=n * nx * ny).reshape(n, nx, ny)
    return hist[:, 1:-1, 1:-1]


def range_mean_matrix(cycles: Cycles, range_edges, mean_edges) -> np.ndarray:
    """Cycle counts binned by range (rows) and mean (columns): a ``(len(range_edges)-1,
    len(mean_edges)-1)`` array whose entries sum to the counted cycles inside the edges."""
    h, _, _ = np.histogram2d(cycles.range, cycles.mean, bins=[np.asarray(range_edges), np.asarray(mean_edges)], weights=cycles.count)
    return h


# ---------------------------------------------------------------------------------------------
# S-N curves and damage
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SNCurve:
    """Basquin S-N curve ``N = C S^-m`` on stress *range* ``S`` [Pa] (module docstring).

    ``cutoff``: ranges <= cutoff do no damage [Pa]. ``mean_correction``: ``"none"`` or
    ``"goodman"`` (needs ``ultimate``, the ultimate tensile strength [Pa]).
    """

    m: float
    C: float
    cutoff: float = 0.0
    mean_correction: str = "none"
    ultimate: float | None = None
    label: str = ""

    def __post_init__(self):
        if not (math.isfinite(self.m) and self.m > 0):
            raise SpecError("<analysis>", "sn.m", "a positive S-N slope m", self.m)
        if not (math.isfinite(self.C) and self.C > 0):
            raise SpecError("<analysis>", "sn.C", "a positive S-N constant C [Pa^m]", self.C)
        if self.cutoff < 0:
            raise SpecError("<analysis>", "sn.cutoff", "a cut-off range >= 0 Pa", self.cutoff)
        if self.mean_correction not in ("none", "goodman"):
            raise SpecError("<analysis>", "sn.mean_correction", "'none' or 'goodman'", self.mean_correction)
        if self.mean_correction == "goodman" and not (self.ultimate and self.ultimate > 0):
            raise SpecError("<analysis>", "sn.ultimate", "a positive ultimate strength [Pa] for the Goodman correction", self.ultimate)

    @classmethod
    def basquin(cls, sf: float, b: float, **kw) -> "SNCurve":
        """From the amplitude form ``S_a = sf (2N)^b`` (``sf`` [Pa], ``b < 0``)."""
        if not (b < 0):
            raise SpecError("<analysis>", "sn.b", "a negative Basquin exponent b", b)
        if not (sf > 0):
            raise SpecError("<analysis>", "sn.sf", "a positive fatigue strength coefficient [Pa]", sf)
        m = -1.0 / b
        return cls(m=m, C=2.0 ** (m - 1.0) * sf**m, **kw)

    @classmethod
    def detail_category(cls, category: float, m: float = 3.0, n_ref: float = 2e6, **kw) -> "SNCurve":
        """Eurocode-style curve through ``(n_ref, category)``: ``N S^m = n_ref category^m``."""
        if not category > 0:
            raise SpecError("<analysis>", "sn.detail_category", "a positive reference range [Pa]", category)
        return cls(m=m, C=n_ref * category**m, **kw)

    @classmethod
    def from_config(cls, cfg: dict | None, file="<config>") -> "SNCurve":
        """Build from a table: ``{m, C}``, ``{sf, b}`` or ``{detail_category[, m]}``; optional
        ``cutoff``, ``mean_correction``, ``ultimate``, ``label``. Stresses may be quantity strings."""
        from ..units import to_si

        if not cfg:
            return GENERIC_STEEL
        cfg = dict(cfg)
        known = {"m", "C", "sf", "b", "detail_category", "cutoff", "mean_correction", "ultimate", "label", "n_ref"}
        for k in cfg:
            if k not in known:
                raise SpecError(file, f"sn.{k}", f"one of {', '.join(sorted(known))}", k)
        kw = {
            "cutoff": to_si(cfg.get("cutoff", 0.0), "Pa", file=file, key="sn.cutoff"),
            "mean_correction": str(cfg.get("mean_correction", "none")),
            "ultimate": to_si(cfg["ultimate"], "Pa", file=file, key="sn.ultimate") if "ultimate" in cfg else None,
            "label": str(cfg.get("label", "")),
        }
        if "sf" in cfg or "b" in cfg:
            if "sf" not in cfg or "b" not in cfg:
                raise SpecError(file, "sn", "both sf and b for a Basquin curve", sorted(cfg))
            return cls.basquin(to_si(cfg["sf"], "Pa", file=file, key="sn.sf"), to_si(cfg["b"], None, file=file, key="sn.b"), **kw)
        if "detail_category" in cfg:
            return cls.detail_category(
                to_si(cfg["detail_category"], "Pa", file=file, key="sn.detail_category"),
                m=to_si(cfg.get("m", 3.0), None, file=file, key="sn.m"),
                n_ref=to_si(cfg.get("n_ref", 2e6), None, file=file, key="sn.n_ref"),
                **kw,
            )
        if "m" in cfg and "C" in cfg:
            return cls(m=to_si(cfg["m"], None, file=file, key="sn.m"), C=to_si(cfg["C"], None, file=file, key="sn.C"), **kw)
        raise SpecError(file, "sn", "{m, C}, {sf, b} or {detail_category}", sorted(cfg))

    def equivalent_range(self, ranges, means=None) -> np.ndarray:
        """Stress range after the mean-stress correction (identity for ``"none"``)."""
        s = np.asarray(ranges, dtype=float)
        if self.mean_correction == "none" or means is None:
            return s
        sm = np.asarray(means, dtype=float)
        if np.any(sm >= self.ultimate):
            raise SpecError("<analysis>", "sn.ultimate", "an ultimate strength above every cycle mean stress", float(np.max(sm)))
        factor = np.where(sm > 0.0, 1.0 / (1.0 - sm / self.ultimate), 1.0)
        return s * factor

    def cycles_to_failure(self, ranges, means=None) -> np.ndarray:
        """``N(S)``; ``inf`` at or below the cut-off."""
        s = self.equivalent_range(ranges, means)
        with np.errstate(divide="ignore"):
            n = self.C * np.power(s, -self.m)
        return np.where(s > self.cutoff, n, np.inf)

    def describe(self) -> str:
        text = self.label or "S-N curve"
        return f"{text} (N = C S^-m, m = {self.m:.4g}, C = {self.C:.4g} Pa^m" + (
            f", cut-off {self.cutoff:.4g} Pa" if self.cutoff > 0 else ""
        ) + (", Goodman" if self.mean_correction == "goodman" else "") + ")"


#: EN 1993-1-9 detail category 160 MPa, single slope m = 3, no cut-off (module docstring).
GENERIC_STEEL = SNCurve(
    m=3.0,
    C=2e6 * (160e6) ** 3,
    label="generic steel: EN 1993-1-9 detail category 160, single slope m = 3, no cut-off (placeholder)",
)


def miner_damage(cycles: Cycles, sn: SNCurve = GENERIC_STEEL) -> float:
    """Palmgren-Miner damage ``D = sum n_i / N(S_i)`` of stress cycles (ranges in Pa)."""
    if len(cycles) == 0:
        return 0.0
    n_fail = sn.cycles_to_failure(cycles.range, cycles.mean)
    return float(np.sum(cycles.count / n_fail))


def damage_equivalent_load(cycles: Cycles, m: float, n_eq: float) -> float:
    """``L_eq = (sum n_i S_i^m / n_eq)^(1/m)`` in the units of the counted history."""
    if not (m > 0):
        raise SpecError("<analysis>", "m", "a positive S-N slope", m)
    if not (n_eq > 0):
        raise SpecError("<analysis>", "n_eq", "a positive number of equivalent cycles", n_eq)
    if len(cycles) == 0:
        return 0.0
    return float((np.sum(cycles.count * cycles.range**m) / n_eq) ** (1.0 / m))


Transfer = float | Callable[[np.ndarray], np.ndarray]


def apply_transfer(load: np.ndarray, transfer: Transfer) -> np.ndarray:
    """Stress history [Pa] from a load history: ``transfer * load`` or ``transfer(load)``."""
    if callable(transfer):
        out = np.asarray(transfer(np.asarray(load, dtype=float)), dtype=float)
        if out.shape != np.shape(load):
            raise SpecError("<analysis>", "transfer", f"a callable returning an array of shape {np.shape(load)}", out.shape)
        return out
    try:
        f = float(transfer)
    except (TypeError, ValueError):
        raise SpecError("<analysis>", "transfer", "a number [Pa per channel unit] or a callable", transfer) from None
    if not math.isfinite(f) or f == 0.0:
        raise SpecError("<analysis>", "transfer", "a finite non-zero load-to-stress factor", transfer)
    return f * np.asarray(load, dtype=float)


# ---------------------------------------------------------------------------------------------
# ensemble
# ---------------------------------------------------------------------------------------------


def fatigue_ensemble(
    ds: xr.Dataset,
    channel: str,
    sn: SNCurve = GENERIC_STEEL,
    transfer: Transfer = 1.0,
    *,
    repeating: bool = False,
    eq_frequency: float = 1.0,
    n_eq: float | None = None,
    duration: float | None = None,
    range_bins: int = 32,
    mean_bins: int = 16,
    runs_subset=None,
) -> xr.Dataset:
    """Rainflow, Miner damage and damage-equivalent load of ``channel`` for every valid run.

    Returns a Dataset over the *used* runs with variables ``damage`` [-], ``del`` (damage-
    equivalent stress range [Pa] at ``n_eq`` cycles, ``n_eq = eq_frequency * duration`` unless
    given; ``duration`` [s] overrides the run duration, e.g. the time a one-sample history
    represents), ``n_cycles``, ``max_range`` [Pa], and the ensemble-summed ``range_mean`` matrix
    (dims ``range_bin``, ``mean_bin``; coords are bin centres, attrs hold the edges) divided
    by the number of runs (cycles per run). Attrs report the S-N curve, the transfer and the
    excluded runs (``n_used``, ``n_excluded``, ``excluded``). ``runs_subset`` (run values)
    restricts the ensemble to one group of runs; the ``group`` coordinate over ``run`` labels
    each run's population x grid cell (:func:`~stochveh.analysis.reliability.run_groups`), so
    ``res.groupby("group")`` summarises per group.
    """
    from .reliability import run_group_labels

    sel = valid_runs(ds, channel, runs_subset=runs_subset)
    if sel.n_used == 0:
        raise SpecError("<dataset>", channel, "at least one completed run with finite values", sel.summary())
    da = ds[channel]
    if da.dims != ("run", "time"):
        da = da.transpose("run", "time")
    rows = np.flatnonzero(np.isin(np.asarray(ds["run"].values), sel.used))  # the used runs' rows, in run order
    time = np.asarray(ds["time"].values, dtype=float)
    if n_eq is None:
        if duration is None:
            duration = float(time[-1] - time[0]) if time.size > 1 else 0.0
            if not duration > 0:
                raise SpecError("<analysis>", "n_eq", "the number of equivalent cycles (--n-eq, [analysis.fatigue] n_eq) or the "
                                "duration the one-sample history represents (--duration, [analysis.fatigue] duration)", duration)
        elif not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise SpecError("<analysis>", "duration", "a positive duration [s]", duration)
        n_eq = eq_frequency * float(duration)
    elif not (isinstance(n_eq, (int, float)) and math.isfinite(n_eq) and n_eq > 0):
        raise SpecError("<analysis>", "n_eq", "a positive number of equivalent cycles", n_eq)
    counted = _counted_cycles(ds, channel, rows, transfer, repeating)
    if counted is not None:  # a constant factor: the channel's own cycles (the runs' digests), scaled
        cycles, lo, hi = counted
    else:
        block = np.asarray(np.asarray(da.values)[rows], dtype=float)
        stress = [apply_transfer(block[i], transfer) for i in range(sel.n_used)]
        lo = min(float(s.min()) for s in stress)
        hi = max(float(s.max()) for s in stress)
        cycles = (rainflow_cycles(s, repeating=repeating) for s in stress)
    span = hi - lo if hi > lo else 1.0
    r_edges = np.linspace(0.0, span * (1 + 1e-9), range_bins + 1)
    m_edges = np.linspace(lo - 1e-9 * span, hi + 1e-9 * span, mean_bins + 1)
    damage = np.zeros(sel.n_used)
    dels = np.zeros(sel.n_used)
    ncyc = np.zeros(sel.n_used)
    rmax = np.zeros(sel.n_used)
    per_run = np.zeros((sel.n_used, range_bins, mean_bins))
    for i, cyc in enumerate(cycles):  # one run's cycles at a time (a 512-run study has millions)
        damage[i] = miner_damage(cyc, sn)
        dels[i] = damage_equivalent_load(cyc, sn.m, n_eq)
        ncyc[i] = cyc.total
        rmax[i] = float(cyc.range.max()) if len(cyc) else 0.0
        # the run's range-mean matrix: the bins of range_mean_matrix; counts are multiples of 1/2,
        # so every sum is exact
        per_run[i] = _binned(np.zeros(len(cyc), dtype=np.intp), 1, cyc.range, r_edges, cyc.mean, m_edges, cyc.count)[0]
    matrix = per_run.sum(axis=0)
    counts = per_run.sum(axis=2)
    units = ds[channel].attrs.get("units", "")
    return xr.Dataset(
        {
            "damage": ("run", damage, {"units": "1", "description": "Palmgren-Miner damage per run"}),
            "del": ("run", dels, {"units": "Pa", "description": f"damage-equivalent stress range at n_eq = {n_eq:.6g} cycles"}),
            "n_cycles": ("run", ncyc, {"units": "1", "description": "rainflow cycles (half cycles count 0.5)"}),
            "max_range": ("run", rmax, {"units": "Pa", "description": "largest stress range"}),
            "range_counts": (("run", "range_bin"), counts, {"units": "cycles", "description": "cycles of each run per range bin"}),
            "range_mean": (
                ("range_bin", "mean_bin"),
                matrix / sel.n_used,
                {"units": "cycles per run", "range_edges": r_edges.tolist(), "mean_edges": m_edges.tolist()},
            ),
        },
        coords={
            "run": sel.used,
            "group": ("run", run_group_labels(ds, sel.used)),
            "range_bin": 0.5 * (r_edges[1:] + r_edges[:-1]),
            "mean_bin": 0.5 * (m_edges[1:] + m_edges[:-1]),
        },
        attrs={
            "channel": channel,
            "channel_units": units,
            "sn_curve": sn.describe(),
            "sn_m": sn.m,
            "sn_C": sn.C,
            "transfer": _describe_transfer(transfer, units),
            "n_eq": float(n_eq),
            "repeating": int(bool(repeating)),
            "n_used": sel.n_used,
            "n_excluded": sel.n_excluded,
            "excluded": sel.summary(),
            "excluded_runs": sel.excluded_runs.tolist(),
        },
    )


def _counted_cycles(ds: xr.Dataset, channel: str, rows: np.ndarray, transfer: Transfer, repeating: bool):
    """(stress cycles of each run of ``rows``, one run at a time, lowest stress, highest stress) for a constant
    load-to-stress factor f, or None for a callable transfer. Rainflow is scale-free: the cycles
    of f x are those of x with ranges times |f| and means times f, and the extremes of f x are
    f times those of x (both exact in floating point), so the channel is counted once, in its
    own units -- by the run workers when the report has the runs' digests
    (:mod:`~stochveh.analysis.digest`), else here."""
    from .reliability import memo_get, memoised, reduce_all

    if callable(transfer):
        return None
    f = float(apply_transfer(np.ones(1), transfer)[0])  # validates the factor
    raw = memo_get(ds, ("cycles", channel, bool(repeating)), channel)
    if raw is None or any(raw[r] is None for r in rows):
        block = None

        def values():
            nonlocal block
            if block is None:
                block = np.asarray(np.asarray(ds[channel].transpose("run", "time").values)[rows], dtype=float)
            return block

        cycles = (rainflow_cycles(values()[i], repeating=repeating).scaled(f) for i in range(rows.size))
    else:
        cycles = (Cycles(c[0] * abs(f), c[1] * f, c[2], _NO_INDEX, _NO_INDEX) for c in (raw[r] for r in rows))
    x_lo, x_hi = (memoised(ds, ("metric", channel, m), channel,
                           lambda m=m: reduce_all(np.asarray(ds[channel].transpose("run", "time").values, dtype=float), m))[rows]
                  for m in ("min", "max"))
    ends = np.concatenate((f * x_lo, f * x_hi))
    return cycles, float(ends.min()), float(ends.max())


_NO_INDEX = np.zeros(0, dtype=int)


def _describe_transfer(transfer: Transfer, units: str) -> str:
    if callable(transfer):
        return f"user transfer {getattr(transfer, '__name__', repr(transfer))}"
    return f"stress = {float(transfer):.6g} Pa/{units or 'unit'} x load"


def selection_of(result: xr.Dataset) -> RunSelection:
    """The :class:`RunSelection` recorded in a :func:`fatigue_ensemble` result (counts only)."""
    return RunSelection(used=np.asarray(result["run"].values), excluded={"excluded": tuple(result.attrs.get("excluded_runs", []))})


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def plot_cycle_histogram(result: xr.Dataset, ax=None):
    """Cycles per run against stress range (bar chart of the range-mean matrix summed over
    means, log scale) with the cumulative spectrum (cycles exceeding a range) as a step line."""
    fig, ax = new_axes(ax, (6.0, 4.0))
    counts = np.asarray(result["range_mean"].sum("mean_bin").values)
    edges = np.asarray(result["range_mean"].attrs["range_edges"])
    widths = np.diff(edges)
    ok = counts > 0
    ax.bar(edges[:-1][ok], counts[ok], width=widths[ok], align="edge", alpha=0.7, label="cycles per run")
    cum = np.cumsum(counts[::-1])[::-1]
    ax.step(edges[:-1], np.where(cum > 0, cum, np.nan), where="post", color="C3", label="cycles with range >= S")
    if ok.any():
        ax.set_yscale("log")
    ax.set_xlabel("stress range S [Pa]")
    ax.set_ylabel("cycles per run")
    ax.set_title(f"Rainflow cycles: {result.attrs.get('channel', '')} ({result.attrs.get('n_used', '?')} runs)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def _spectrum(sub: xr.Dataset, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative cycle spectrum of a group: at each range-bin edge ``S`` the cycles per run
    (mean over the group's runs) with range >= S, held over the bin (the last bin's value up
    to the last edge); NaN where no cycle is left (a log axis has no zero)."""
    hist = np.asarray(sub["range_counts"].values).mean(axis=0)
    cum = np.cumsum(hist[::-1])[::-1]
    y = np.append(cum, cum[-1])
    return np.asarray(edges, dtype=float), np.where(y > 0, y, np.nan)


def _spectrum_parts(result: xr.Dataset, per_group):
    """``[(group label, runs, x, y)]`` of the groups with runs (:func:`_spectrum`)."""
    edges = np.asarray(result["range_mean"].attrs["range_edges"])
    out = []
    for label, sub in per_group or [("", result)]:
        n = int(np.asarray(sub["run"].values).size)
        if n:
            out.append((label, n, *_spectrum(sub, edges)))
    return out


def _group_names(labels, counts) -> tuple[str, list[str]]:
    """Legend / tick text of groups with their run counts: ``(keys, ["values (n runs)", ...])``
    when every label names the same keys (:func:`stochveh.figspec.common_keys`), so the keys are
    said once in the legend or axis title; else the full labels and ``""``."""
    from ..figspec import common_keys

    keys, short = common_keys([lab or "all runs" for lab in labels])
    return keys, [f"{s} ({n} runs)" for s, n in zip(short, counts)]


def plot_cycle_spectra(ds: xr.Dataset, result: xr.Dataset, per_group=None, ax=None):
    """Cumulative cycle spectrum per group: cycles per run with stress range >= S (log scale),
    one step line per population x grid cell (``per_group``: ``[(label, result subset)]``;
    the whole ``result`` when None). Each group's spectrum is the mean over its own runs. The
    grouping columns are the legend's title, each entry their values and the run count."""
    fig, ax = new_axes(ax, (7.0, 4.2), left=0.85)
    parts = _spectrum_parts(result, per_group)
    keys, names = _group_names([p[0] for p in parts], [p[1] for p in parts])
    for k, (name, (_, _, x, y)) in enumerate(zip(names, parts)):
        ax.step(x, y, where="post", color=f"C{k % 10}", lw=1.2, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("stress range S [Pa]")
    ax.set_ylabel("cycles per run with range ≥ S")
    ax.set_title(f"Rainflow spectrum: {result.attrs.get('channel', '')}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", title=keys or None, title_fontsize=7)
    return ax


def spec_cycle_spectra(ds: xr.Dataset, result: xr.Dataset, per_group=None) -> dict:
    """:func:`plot_cycle_spectra` as an interactive plotly.js spec (:mod:`stochveh.figspec`): the
    same step line per group on a log axis; the legend below the axes (the grouping columns
    in its title, each entry their values and the group's run count) hides a group on a click;
    hovering gives S and the cycles per run."""
    from .. import figspec as fs

    parts = _spectrum_parts(result, per_group)
    keys, names = _group_names([p[0] for p in parts], [p[1] for p in parts])
    names = [fs.esc(n) for n in names]  # user text in plotly text fields
    data = [{"type": "scatter", "mode": "lines", "x": fs.arr(x), "y": fs.arr(y), "name": name,
             "line": {"color": fs.color(k), "width": 1.4, "shape": "hv"},
             "hovertemplate": "S ≥ %{x:.4g} Pa: %{y:.4g} cycles per run<extra>" + name + "</extra>"}
            for k, (name, (_, _, x, y)) in enumerate(zip(names, parts))]
    legend, extra = fs.legend_below(names, title=fs.esc(keys))
    layout = {"xaxis": {"title": {"text": "stress range S [Pa]"}, "showgrid": True, "zeroline": False},
              "yaxis": {"title": {"text": "cycles per run with range ≥ S"}, "type": "log", "showgrid": True,
                        "exponentformat": "power"},
              "legend": legend, "margin": {"l": 70, "r": 20, "t": 50, "b": 55 + extra}}
    return fs.figure(data, layout, title=f"Rainflow spectrum: {fs.esc(result.attrs.get('channel', ''))}", height=400 + extra)


def _damage_parts(per_group):
    """``[(group label, finite damages, their runs)]`` per group, and whether the damages span
    more than a decade (then a log axis)."""
    out = []
    for label, sub in per_group:
        d = np.asarray(sub["damage"].values, dtype=float)
        ok = np.isfinite(d)
        out.append((label, d[ok], np.asarray(sub["run"].values)[ok]))
    pos = np.concatenate([d[d > 0] for _, d, _ in out]) if out else np.zeros(0)
    return out, bool(pos.size >= 2 and pos.max() / pos.min() > 10.0)


def plot_damage_by_group(per_group, ax=None, channel: str = ""):
    """Miner damage per run for each group: a box (quartiles, median) with every run as a dot,
    log scale when the damage spans more than a decade; the run count in each label (the
    grouping columns once, as the y label, each tick their values)."""
    from .reliability import label_margin

    parts, log = _damage_parts(per_group)
    n = max(1, len(parts))
    keys, labels = _group_names([p[0] for p in parts], [p[1].size for p in parts])
    fig, ax = new_axes(ax, (7.5, 1.4 + 0.42 * n), left=label_margin(labels, 7) + (0.25 if keys else 0.0), bottom=0.55, top=0.4)
    if parts:
        ax.boxplot([p[1] for p in parts], orientation="horizontal", tick_labels=labels, widths=0.6, showfliers=False)
        for k, (_, d, _) in enumerate(parts):
            ax.plot(d, np.full(d.size, k + 1.0) + np.linspace(-0.15, 0.15, d.size), "o", ms=2.5, color="C0", alpha=0.6)
        if log:
            ax.set_xscale("log")
    ax.invert_yaxis()
    ax.tick_params(axis="y", labelsize=7)
    if keys:
        ax.set_ylabel(keys, fontsize=8)
    ax.set_xlabel("Miner damage per run [-]")
    ax.set_title(f"Damage per run by group: {channel}", fontsize=10)
    ax.grid(True, axis="x", which="both", alpha=0.3)
    return ax


def spec_damage_by_group(per_group, channel: str = "") -> dict:
    """:func:`plot_damage_by_group` as an interactive plotly.js spec (:mod:`stochveh.figspec`): a
    horizontal box per group (quartiles, median; whiskers to the furthest run within 1.5 IQR)
    with every run as a dot (hovering a dot names its run), first group on top, log axis when
    the damage spans more than a decade. The grouping columns are the y axis title, each tick
    their values and the group's run count."""
    from .. import figspec as fs

    parts, log = _damage_parts(per_group)
    keys, names = _group_names([p[0] for p in parts], [p[1].size for p in parts])
    names = [fs.esc(n) for n in names]  # user text in plotly text fields (tick labels)
    # float64: a damage per run can lie below float32's range (1e-38) with a high S-N curve
    data = [{"type": "box", "orientation": "h", "x": fs.arr(d, "f8"), "name": name, "showlegend": False,
             "boxpoints": "all", "jitter": 0.5, "pointpos": 0.0, "marker": {"color": fs.COLORS[0], "size": 4, "opacity": 0.6},
             "line": {"color": "#333333", "width": 1.0}, "fillcolor": "rgba(255,255,255,0)",
             "text": [f"run {int(r)}" for r in runs]}
            for name, (_, d, runs) in zip(names, parts)]
    layout = {"xaxis": {"title": {"text": "Miner damage per run [-]"}, "type": "log" if log else "linear", "showgrid": True,
                        "zeroline": False, "exponentformat": "power"},
              "yaxis": {"title": {"text": fs.esc(keys) or "group", "font": {"size": 10}, "standoff": 12}, "autorange": "reversed",
                        "automargin": True, "tickfont": {"size": 10}, "type": "category"},
              "showlegend": False}
    return fs.figure(data, layout, title=f"Damage per run by group: {fs.esc(channel)}", height=130 + 36 * max(1, len(parts)))


def plot_range_mean(result: xr.Dataset, ax=None):
    """Heat map of the range-mean matrix (cycles per run, log colour scale)."""
    from matplotlib.colors import LogNorm

    fig, ax = new_axes(ax, (6.0, 4.0))
    mat = np.asarray(result["range_mean"].values)
    r = np.asarray(result["range_mean"].attrs["range_edges"])
    m = np.asarray(result["range_mean"].attrs["mean_edges"])
    pos = mat[mat > 0]
    norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if pos.size and pos.max() > pos.min() else None
    mesh = ax.pcolormesh(m, r, np.where(mat > 0, mat, np.nan), norm=norm, shading="flat")
    fig.colorbar(mesh, ax=ax, label="cycles per run")
    ax.set_xlabel("mean stress [Pa]")
    ax.set_ylabel("stress range [Pa]")
    ax.set_title("Range-mean matrix", fontsize=10)
    return ax


def plot_damage_distribution(damage, ax=None, label: str = "damage"):
    """Histogram of per-run damage (log-spaced bins when the values span more than a decade),
    with the median and the mean marked."""
    fig, ax = new_axes(ax, (6.0, 4.0))
    d, _ = finite_values(np.asarray(damage))
    pos = d[d > 0]
    if pos.size >= 2 and pos.max() / pos.min() > 10.0:
        bins = np.logspace(np.log10(pos.min()), np.log10(pos.max()), min(30, max(5, pos.size // 2)) + 1)
        ax.hist(pos, bins=bins, alpha=0.75)
        ax.set_xscale("log")
    elif d.size:
        ax.hist(d, bins=min(30, max(5, d.size // 2)), alpha=0.75)
    if d.size:
        ax.axvline(float(np.median(d)), color="k", ls="--", lw=1, label=f"median {np.median(d):.3g}")
        ax.axvline(float(np.mean(d)), color="C3", ls=":", lw=1.5, label=f"mean {np.mean(d):.3g}")
        ax.legend(fontsize=8)
    ax.set_xlabel(label)
    ax.set_ylabel("runs")
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"Damage over the ensemble ({d.size} runs)", fontsize=10)
    return ax
