"""Names a package exports but imports only on first use (``gcs``, ``gcs.mission``, ``gcs.fleet``).

A package keeps ``_API = {name: module}`` and forwards its module-level ``__getattr__`` and ``__dir__``
here, so importing it (for ``gcs --help``, say) pulls in none of numpy, scipy or pymavlink until a name that
needs them is used.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import import_module
from typing import Any


class LazyExports:
    """``package``'s names in ``api`` (name → module), imported into ``namespace`` when first asked for."""

    def __init__(self, package: str, api: Mapping[str, str], namespace: dict[str, Any]) -> None:
        self._package, self._api, self._namespace = package, api, namespace

    def attribute(self, name: str) -> Any:
        module = self._api.get(name)
        if module is None:
            raise AttributeError(f"module {self._package!r} has no attribute {name!r}")
        value = getattr(import_module(module), name)
        self._namespace[name] = value
        return value

    def names(self) -> list[str]:
        return sorted({*self._namespace, *self._api})
