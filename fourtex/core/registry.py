"""Named registries: how filters, render stages, compare suites and executors join fourtex.

A :class:`Registry` maps names to things (functions, stage objects, factories).
A module joins by calling ``REGISTRY.register(name, thing)`` at import time, and the
module is listed once in its subpackage's ``__init__`` (docs/architecture.md shows
each list). Entries of optional extras (moderngl, dask) are registered *lazily* as a
``"module:attribute"`` string, imported on first use, so a missing extra breaks only
its own entry, with a message that says how to install it.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import Generic, TypeVar

T = TypeVar("T")


class _LazyEntry:
    """An entry imported on first use: ``"package.module:attribute"``."""

    def __init__(self, target: str, hint: str):
        module, sep, attr = target.partition(":")
        if not sep or not module or not attr:
            raise ValueError(f"lazy target must be 'module:attribute', got {target!r}")
        self.module, self.attr, self.hint = module, attr, hint

    def resolve(self, kind: str, name: str):
        try:
            # Deferred on purpose: the target belongs to an optional extra.
            return getattr(importlib.import_module(self.module), self.attr)
        except (ImportError, AttributeError) as exc:
            hint = f" ({self.hint})" if self.hint else ""
            raise ValueError(f"{kind} {name!r} is unavailable: {exc}{hint}") from exc


class Registry(Generic[T]):
    """Names -> registered items, with precise errors.

    Parameters
    ----------
    kind : str
        What the items are ("filter", "render stage", ...), for messages.
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, object] = {}

    def register(self, name: str, item: T | None = None, *, replace: bool = False):
        """Add ``item`` under ``name``; returns it. Without ``item``, a decorator.

        Raises
        ------
        ValueError
            ``name`` is taken (and ``replace`` is false) or not a non-empty string.
        """
        if item is None:
            return lambda obj: self.register(name, obj, replace=replace)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} names must be non-empty strings, got {name!r}")
        if name in self._items and not replace:
            raise ValueError(f"a {self.kind} named {name!r} is already registered")
        self._items[name] = item
        return item

    def register_lazy(self, name: str, target: str, *, hint: str = "", replace: bool = False) -> None:
        """Add an entry that is imported from ``"module:attribute"`` on first :meth:`get`."""
        self.register(name, _LazyEntry(target, hint), replace=replace)

    def unregister(self, name: str) -> None:
        """Remove ``name`` (no error if absent)."""
        self._items.pop(name, None)

    def get(self, name: str) -> T:
        """The item registered as ``name`` (imported now if lazy).

        Raises
        ------
        ValueError
            Unknown name (the message lists the valid ones), or a lazy entry whose
            module cannot be imported.
        """
        try:
            item = self._items[name]
        except (KeyError, TypeError):
            raise ValueError(f"unknown {self.kind} {name!r}; valid {self.kind}s: "
                             f"{', '.join(self.names())}") from None
        if isinstance(item, _LazyEntry):
            item = item.resolve(self.kind, name)
            self._items[name] = item
        return item

    def is_loaded(self, name: str) -> bool:
        """Whether ``name`` is registered and already imported (not a pending lazy entry)."""
        return name in self._items and not isinstance(self._items[name], _LazyEntry)

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def loaded(self) -> list[tuple[str, T]]:
        """``(name, item)`` of the entries already imported, in registration order."""
        return [(k, v) for k, v in self._items.items() if not isinstance(v, _LazyEntry)]

    def __contains__(self, name) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {self.names()})"

