"""Package-level public names imported on first use (a module `__getattr__`, PEP 562).

`atc_env`, `planners` and `irl` each list their public names and the module that owns each one;
`lazy_exports` gives the package's `__getattr__` and `__dir__`, so importing a package stays
light (no torch, no numba compile) until a name is used.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, owners: Mapping[str, str], modules: Mapping[str, str] | None = None
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """(`__getattr__`, `__dir__`) for `package`: `owners` maps a public name to the module that
    defines it, `modules` a public name to a module given whole (both absolute). A name is looked
    up once, then kept in the package's globals, so later lookups skip `__getattr__`."""
    modules = dict(modules or {})
    public = sorted({*owners, *modules})

    def __getattr__(name: str):
        if name in modules:
            value = importlib.import_module(modules[name])
        elif name in owners:
            value = getattr(importlib.import_module(owners[name]), name)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__
