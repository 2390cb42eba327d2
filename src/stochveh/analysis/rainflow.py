"""Rainflow counting per ASTM E1049-85 (numpy and a numba kernel only: the run workers count
their own histories for the report's digests without importing xarray). The procedure, its
options and its validation are described in :mod:`stochveh.analysis.fatigue`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SpecError


@dataclass(frozen=True)
class Cycles:
    """Rainflow cycles of one history: ``range``, ``mean`` (same units as the history),
    ``count`` (1.0 full, 0.5 half cycle), ``start``/``end`` sample indices in the history."""

    range: np.ndarray
    mean: np.ndarray
    count: np.ndarray
    start: np.ndarray
    end: np.ndarray

    @property
    def total(self) -> float:
        """Number of cycles (half cycles count 0.5)."""
        return float(self.count.sum())

    @property
    def n_half(self) -> int:
        return int(np.sum(self.count == 0.5))

    def __len__(self) -> int:
        return int(self.range.size)

    def scaled(self, factor: float) -> "Cycles":
        """Cycles of the history multiplied by ``factor`` (ranges scale by |factor|)."""
        return Cycles(self.range * abs(factor), self.mean * factor, self.count, self.start, self.end)


def reversals(x) -> tuple[np.ndarray, np.ndarray]:
    """Indices and values of the reversals (local peaks and valleys, plus both end points).

    Runs of equal samples are collapsed to their first sample; a history with fewer than two
    distinct values has no reversals beyond its end point(s).
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    keep = np.ones(x.size, dtype=bool)
    keep[1:] = np.diff(x) != 0.0
    idx = np.flatnonzero(keep)
    v = x[idx]
    if v.size <= 2:
        return idx, v
    d = np.diff(v)
    turn = np.flatnonzero(d[:-1] * d[1:] < 0.0) + 1
    sel = np.concatenate(([0], turn, [v.size - 1]))
    return idx[sel], v[sel]


_COMPILED = None


def _rainflow_kernel(v):
    """:func:`_rainflow_counts` compiled by numba (``@njit(cache=True)``) on the first call: numba is
    imported only when a history is counted (0.15-0.35 s that a report whose fatigue pass runs in
    another process, or a study without histories, does not pay)."""
    global _COMPILED
    if _COMPILED is None:
        from numba import njit

        _COMPILED = njit(cache=True)(_rainflow_counts)
    return _COMPILED(v)


def _rainflow_counts(v):  # pragma: no cover - compiled
    """ASTM E1049-85 §5.4.4 three-point rule on the reversal values ``v``.

    Returns ``(range, mean, count, start, end, n)``: the first ``n`` entries are the cycles in
    the order they are extracted; ``start``/``end`` index ``v``."""
    n = v.size
    rng = np.empty(n)
    mean = np.empty(n)
    cnt = np.empty(n)
    i0 = np.empty(n, dtype=np.int64)
    i1 = np.empty(n, dtype=np.int64)
    st = np.empty(n, dtype=np.int64)  # stack of reversal indices; live part st[b:t]
    b = 0
    t = 0
    k = 0
    for j in range(n):
        st[t] = j
        t += 1
        while t - b >= 3:
            x1 = v[st[t - 3]]
            x2 = v[st[t - 2]]
            x3 = v[st[t - 1]]
            X = abs(x3 - x2)
            Y = abs(x2 - x1)
            if X < Y:
                break
            if t - b == 3:  # Y contains the starting point: half cycle, drop the start
                rng[k] = Y
                mean[k] = 0.5 * (x1 + x2)
                cnt[k] = 0.5
                i0[k] = st[b]
                i1[k] = st[b + 1]
                k += 1
                b += 1
            else:  # full cycle Y: remove its peak and valley
                rng[k] = Y
                mean[k] = 0.5 * (x1 + x2)
                cnt[k] = 1.0
                i0[k] = st[t - 3]
                i1[k] = st[t - 2]
                k += 1
                st[t - 3] = st[t - 1]
                t -= 2
    while t - b > 1:  # residue: half cycles
        xa = v[st[b]]
        xb = v[st[b + 1]]
        rng[k] = abs(xa - xb)
        mean[k] = 0.5 * (xa + xb)
        cnt[k] = 0.5
        i0[k] = st[b]
        i1[k] = st[b + 1]
        k += 1
        b += 1
    return rng, mean, cnt, i0, i1, k


def rainflow_cycles(x, *, repeating: bool = False, engine: str = "kernel") -> Cycles:
    """Rainflow-count a load (or stress) history per ASTM E1049-85 (module docstring).

    ``x`` is a 1-D array of finite values (NaN raises :class:`SpecError`). With
    ``repeating=True`` the history is treated as one block of a repeating sequence (§5.4.5):
    no open residue remains. ``engine``: ``"kernel"`` (numba, default) or ``"rainflow"`` (the
    ``rainflow`` package; the same cycles, slower).
    """
    if engine not in ("kernel", "rainflow"):
        raise SpecError("<analysis>", "engine", "'kernel' or 'rainflow'", engine)
    x = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(x)):
        raise SpecError("<analysis>", "history", "a history of finite values (exclude failed runs first)", "NaN/inf")
    ridx, rval = reversals(x)
    if repeating and rval.size >= 3:
        k = int(np.argmax(rval))
        loop_v = np.concatenate((rval[k:], rval[: k + 1]))
        loop_i = np.concatenate((ridx[k:], ridx[: k + 1]))
        sub_i, loop_v = reversals(loop_v)
        ridx, rval = loop_i[sub_i], loop_v
    if rval.size < 2:
        z = np.zeros(0)
        return Cycles(z, z, z, np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    if engine == "kernel":
        r, m, c, i, j, k = _rainflow_kernel(np.ascontiguousarray(rval, dtype=np.float64))
        return Cycles(range=r[:k], mean=m[:k], count=c[:k], start=ridx[i[:k]], end=ridx[j[:k]])
    import rainflow

    out = np.array([(r, m, c, i, j) for r, m, c, i, j in rainflow.extract_cycles(rval)], dtype=float)
    if out.size == 0:
        z = np.zeros(0)
        return Cycles(z, z, z, np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    return Cycles(
        range=out[:, 0],
        mean=out[:, 1],
        count=out[:, 2],
        start=ridx[out[:, 3].astype(int)],
        end=ridx[out[:, 4].astype(int)],
    )


__all__ = ["Cycles", "reversals", "rainflow_cycles"]
