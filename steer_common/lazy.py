"""Packages whose public names load their submodule on first use (PEP 562), so importing the package is light."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable
from typing import Any


def lazy_exports(
    package: str, submodule_of: dict[str, str], public: Iterable[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Args:
        package: the package's ``__name__``.
        submodule_of: public name -> the submodule (relative to the package) that defines it.
        public: every public name (``__all__``), for ``dir()``.

    Example::

        __getattr__, __dir__ = lazy_exports(__name__, {"Session": "session"}, __all__)
    """
    names = sorted(public)

    def __getattr__(name: str) -> Any:
        if name not in submodule_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{submodule_of[name]}"), name)

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__
