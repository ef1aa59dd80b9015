"""Package exports imported on first use (PEP 562), so that importing a light submodule (a package's params)
does not import torch, trimesh or FCL through the package's __init__: the config schema needs only the
params dataclasses, and a fully cached run nothing more."""
from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str]):
    """(__getattr__, __dir__) for `package`'s __init__: name -> the submodule (relative to the package) that
    defines it."""

    def __getattr__(name: str):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value  # once: later lookups find it directly
        return value

    def __dir__() -> list[str]:
        return sorted(set(importlib.import_module(package).__dict__) | set(exports))

    return __getattr__, __dir__
