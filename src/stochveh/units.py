"""Quantities with units at the input edge; SI floats inside (STYLE.md rule 4).

A value in a study, model or preset file may be a plain number (taken as SI) or a string with a
unit: ``"954 lbf/in"`` -> 167062.0 (N/m), ``"17 mph"`` -> 7.59968 (m/s), ``"270 deg/s"`` ->
4.71239 (rad/s), ``"500 Hz"``, ``"1.2 in"``. Conversion uses pint's standard definitions
(lbf = 4.4482216152605 N, in = 0.0254 m). Kernels never see units.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from .errors import SpecError

# Preferred display names of SI dimensions, in order of preference (first match wins).
_PREFERRED = ("m", "s", "kg", "Hz", "m/s", "m/s^2", "m/s^3", "N", "N/m", "N*s/m", "N*s^2/m^2", "N*s^3/m^3",
              "Pa", "N*m", "N*m*s", "N*s", "kg*m^2", "N/m^3", "N/m^4", "m^2", "m^3", "kg/m^3", "1/m", "m^3/s",
              "rad/s", "W", "J")


class _Remembered:
    """Conversions pint made before, kept on disk across processes (user cache folder, next to
    pint's own definitions cache; one file per pint version). A report or an export converts a
    handful of quantity strings ("17 mph", "71 MPa"), and importing pint plus building its
    registry costs 0.3-0.5 s, more than the rest of opening a study: with the answers remembered
    exactly as pint gave them (JSON keeps every float bit), pint is imported only for text it
    has not seen. Nothing is remembered when the folder cannot be written."""

    FORMAT = 1

    def __init__(self):
        self.path = None
        self.known: dict = {}
        self.new: dict = {}
        try:
            from importlib.metadata import version

            import platformdirs

            folder = platformdirs.user_cache_path("stochveh", appauthor=False) / "units"
            self.path = folder / f"pint-{version('pint')}-v{self.FORMAT}.json"
            import json

            data = json.loads(self.path.read_text())
            self.known = data if isinstance(data, dict) else {}
        except Exception:  # noqa: BLE001 - no cache yet, unreadable or no cache folder: ask pint
            self.known = {}

    def get(self, key: str, compute):
        if key in self.known:
            return self.known[key]
        value = compute()
        self.known[key] = value
        if self.path is not None:
            if not self.new:
                import atexit

                atexit.register(self.save)
            self.new[key] = value
        return value

    def save(self) -> None:
        if not self.new or self.path is None:
            return
        import json
        import os

        try:
            try:
                old = json.loads(self.path.read_text())
            except (OSError, ValueError):
                old = {}
            merged = {**(old if isinstance(old, dict) else {}), **self.new}
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(merged, sort_keys=True))
            os.replace(tmp, self.path)
            self.new = {}
        except OSError:  # a read-only cache folder: pint answers again next time
            pass


@functools.lru_cache(maxsize=1)
def _remembered() -> _Remembered:
    return _Remembered()


@functools.lru_cache(maxsize=1)
def _display_map() -> dict[str, str]:
    def compute():
        reg = ureg()
        out = {"dimensionless": "1"}
        for u in _PREFERRED:
            out.setdefault(str(reg.parse_expression(u).dimensionality), u)
        return out

    return dict(_remembered().get("display:" + "|".join(_PREFERRED), compute))


@functools.lru_cache(maxsize=1)
def ureg():
    """The shared pint registry (created on first use; pint costs ~0.3 s to import)."""
    import pint

    try:  # pint's parsed-definitions cache (~0.2 s saved per process); none when it cannot be written
        import platformdirs

        folder = platformdirs.user_cache_path("stochveh", appauthor=False) / "pint"
        folder.mkdir(parents=True, exist_ok=True)
        return pint.UnitRegistry(autoconvert_offset_to_baseunit=True, cache_folder=folder)
    except Exception:  # noqa: BLE001 - a read-only or odd cache folder: parse the definitions
        return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def dimension_of(unit: str) -> str:
    """Pint dimensionality string of a unit expression (``"N/m"`` -> ``"[mass] / [time] ** 2"``)."""
    return _dimension_of(unit)


@functools.lru_cache(maxsize=256)
def _dimension_of(unit: str) -> str:
    if unit in ("", "1"):
        return "dimensionless"
    return str(_remembered().get("dim:" + unit, lambda: str(ureg().parse_expression(unit).dimensionality)))


def display_unit(dimension: str) -> str:
    """Readable SI unit for a dimensionality string."""
    return _display_map().get(dimension, dimension)


@functools.lru_cache(maxsize=4096)
def _parse(text: str) -> tuple[float, str]:
    def compute():
        reg = ureg()
        q = reg.Quantity(text)
        if not isinstance(q, reg.Quantity):  # a bare number in a string
            return [float(q), "dimensionless"]
        base = q.to_base_units()
        return [float(base.magnitude), str(base.dimensionality)]

    mag, dim = _remembered().get("q:" + text, compute)
    return float(mag), str(dim)


def parse_quantity(text: str) -> tuple[float, str]:
    """Parse ``"954 lbf/in"`` into (SI magnitude, dimensionality string).

    Raises ``ValueError`` with pint's reason when the text is not a quantity.
    """
    try:
        return _parse(text.strip())
    except Exception as exc:  # pint raises many types (UndefinedUnitError, DimensionalityError...)
        raise ValueError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None


def is_quantity_text(value: Any) -> bool:
    """True when ``value`` is a string that starts like a number (candidate quantity)."""
    if not isinstance(value, str):
        return False
    s = value.strip()
    return bool(s) and (s[0].isdigit() or s[0] in "+-.")


def to_si(value: Any, unit: str | None = None, *, file=None, key: str = "") -> float:
    """Convert a number or a quantity string to an SI float.

    ``unit`` names the expected unit (any unit of the expected dimension, e.g. ``"N/m"``); a
    plain number is taken as already in SI. A quantity of another dimension, a non-number, or
    a non-finite value raises :class:`SpecError` naming ``file`` and ``key``.
    """
    expected_dim = dimension_of(unit) if unit else None
    want = f"a quantity in {display_unit(expected_dim)}" if expected_dim else "a number"
    if isinstance(value, bool):
        raise SpecError(file, key, want, value)
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        try:
            out, dim = parse_quantity(value)
        except ValueError:
            raise SpecError(file, key, f"{want} such as '{_example(unit)}'", value) from None
        if expected_dim is None:
            if dim != "dimensionless":
                raise SpecError(file, key, "a plain number (no unit)", value)
        elif dim != expected_dim:
            raise SpecError(file, key, f"{want} (e.g. '{_example(unit)}'), not {display_unit(dim)}", value)
    else:
        raise SpecError(file, key, want, value)
    if not math.isfinite(out):
        raise SpecError(file, key, f"a finite {want[2:] if want.startswith('a ') else want}", value)
    return out


def _example(unit: str | None) -> str:
    return f"1.0 {unit}" if unit and unit != "1" else "1.0"


def quantity_dimension(value: Any) -> str | None:
    """Dimensionality of a quantity string, ``None`` for a plain number or a non-quantity."""
    if isinstance(value, str) and is_quantity_text(value):
        try:
            return parse_quantity(value)[1]
        except ValueError:
            return None
    return None
