"""Package attributes imported on first use, so that a package's CasADi-free modules can be
imported (by the API process) without loading the CasADi ones."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any


def lazy_exports(package: str, table: dict[str, str]) -> Callable[[str], Any]:
    """The module `__getattr__` of `package` serving `table` (name -> module)."""

    def getattr_(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(import_module(table[name], package), name)

    return getattr_
