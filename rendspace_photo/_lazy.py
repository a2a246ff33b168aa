"""Names a package exports from its submodules, imported on first use (PEP 562).

A package ``__init__`` that imported all its submodules would make every command pay for every
library behind them (numba, rawpy …); with :func:`lazy_exports` it imports one when a name of
it is first looked up (docs/architecture.md, start-up).
"""
from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, names: dict, *, modules: tuple = ()):
    """``(__getattr__, __dir__)`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : dict of str to str
        Public name → the submodule (relative, ``".io.store"``) that defines it.
    modules : tuple of str, optional
        Submodules exported as themselves (``"relight"``: ``package.relight`` is the module).
    """
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name):
        if name in modules:
            return importlib.import_module(f".{name}", package)
        if name in names:
            value = getattr(importlib.import_module(names[name], package), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(names) | set(modules))

    return __getattr__, __dir__
