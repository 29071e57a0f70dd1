"""Plugin registries, as in Gymnasium: a name for every plugin, loaded on demand.

A registry maps names to plugins.  Built-in plugins register with a decorator
or, to stay lazy, as an ``"module:attribute"`` string that is imported on first
use.  Third-party plugins come in through a ``pyproject`` entry-point group
and load the same way.  Registering a name twice is an error, an unknown name
is an error that lists the known names and suggests the closest, and a plugin
that fails to import raises with the plugin's name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from importlib import metadata
from typing import Generic, TypeVar

from visionmap.suggest import did_you_mean

T = TypeVar("T")


class RegistryError(LookupError):
    """An unknown, duplicate or broken plugin."""


class Registry(Generic[T]):
    """Named plugins of one kind.

    Parameters
    ----------
    kind : str
        What the plugins are, for messages ("behaviour", "platform").
    entry_point_group : str
        The entry-point group third-party packages register under.
    """

    def __init__(self, kind: str, entry_point_group: str) -> None:
        self.kind = kind
        self.group = entry_point_group
        self._items: dict[str, T | str] = {}
        self._entry_points_loaded = False

    def register(self, name: str, obj: T | str | None = None) -> Callable[[T], T]:
        """Register ``obj`` under ``name``; use as ``@registry.register("name")``.

        ``obj`` may be an ``"module:attribute"`` string, imported on first use.
        """
        if not name or not isinstance(name, str):
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")

        def deco(o: T) -> T:
            if name in self._items:
                raise RegistryError(f"{self.kind} {name!r} is already registered")
            self._items[name] = o
            return o

        if obj is not None:
            deco(obj)  # type: ignore[arg-type]
        return deco

    def _load_entry_points(self) -> None:
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        for ep in metadata.entry_points(group=self.group):
            if ep.name in self._items:
                raise RegistryError(
                    f"{self.kind} {ep.name!r} from entry point {ep.value!r} "
                    f"(group {self.group}) is already registered"
                )
            self._items[ep.name] = ep.value

    def names(self) -> list[str]:
        """All registered names, sorted."""
        self._load_entry_points()
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        self._load_entry_points()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> T:
        """The plugin registered as ``name``, imported if needed."""
        self._load_entry_points()
        if name not in self._items:
            raise RegistryError(
                f"unknown {self.kind} {name!r}{did_you_mean(name, self._items)} "
                f"(known: {', '.join(sorted(self._items))})"
            )
        obj = self._items[name]
        if isinstance(obj, str):
            obj = self._import(name, obj)
            self._items[name] = obj
        return obj

    def _import(self, name: str, target: str) -> T:
        mod_name, _, attr = target.partition(":")
        try:
            mod = importlib.import_module(mod_name)
            obj = mod
            for part in attr.split(".") if attr else ():
                obj = getattr(obj, part)
        except Exception as e:
            raise RegistryError(
                f"{self.kind} {name!r} could not be loaded from {target!r}: {type(e).__name__}: {e}"
            ) from e
        return obj  # type: ignore[return-value]
