"""Name -> object registries (templates, terrains, designs, distributions, executors).

STYLE.md rule 3: plug-ins register by name; the CLI lists them (``stochveh list templates``).

A registry lives in the lower layer (``terrain/base.py``, ``vehicles/base.py``) and does not import
its plug-ins: the package that holds them declares their modules with :meth:`Registry.add_plugins`
(``terrain/__init__.py``, ``vehicles/__init__.py``), and the registry imports them on its first
lookup. So the base modules never import the modules built on them (no import cycle), and the
plug-ins, some heavy (numba kernels), load only when a name is looked up.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """A named collection of plug-ins of one kind."""

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}
        self._docs: dict[str, str] = {}
        self._plugins: list[str] = []
        self._loading = False

    def add_plugins(self, *modules: str) -> None:
        """Declare modules (dotted names) that register items of this kind when imported; they are
        imported, once, before the first lookup (:meth:`load_plugins`)."""
        self._plugins.extend(m for m in modules if m not in self._plugins)

    def load_plugins(self, until: str | None = None) -> None:
        """Import the declared plug-in modules not yet imported, in their declared order; with
        ``until``, stop as soon as that name is registered (a lookup imports only the plug-ins up
        to the one that provides it: a quarter-car report does not compile the tracked and wheeled
        kernels' modules). Re-entrant: a plug-in that looks up the registry while it loads sees
        what is registered so far."""
        if self._loading:
            return
        self._loading = True
        try:
            while self._plugins and (until is None or until not in self._items):
                importlib.import_module(self._plugins[0])
                self._plugins.pop(0)
        finally:
            self._loading = False

    def register(self, name: str, doc: str | None = None) -> Callable[[T], T]:
        """Decorator: register ``obj`` under ``name`` (a second registration replaces the first)."""

        def deco(obj: T) -> T:
            self._items[name] = obj
            text = doc if doc is not None else (getattr(obj, "__doc__", None) or "")
            self._docs[name] = text.strip().splitlines()[0] if text.strip() else ""
            return obj

        return deco

    def add(self, name: str, obj: T, doc: str | None = None) -> T:
        return self.register(name, doc)(obj)

    def get(self, name: str) -> T:
        self.load_plugins(until=name)
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(
                f"unknown {self.kind} {name!r}; known: {', '.join(sorted(self._items)) or 'none'}"
            ) from None

    def __contains__(self, name: object) -> bool:
        self.load_plugins(until=name if isinstance(name, str) else None)
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def names(self) -> list[str]:
        self.load_plugins()
        return sorted(self._items)

    def doc(self, name: str) -> str:
        self.load_plugins()
        return self._docs.get(name, "")
