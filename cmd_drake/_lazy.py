"""Lazy exports for package ``__init__`` modules (PEP 562)."""

import importlib


def lazy_getattr(module_name: str, exports: dict):
    """A module-level ``__getattr__`` that imports ``exports[name]`` (a module
    path) on first access of ``name`` and returns its attribute ``name``.

    Usage in a package's ``__init__.py``::

        _LAZY = {"CmdPlant": "cmd_drake.systems.plant"}
        __getattr__ = lazy_getattr(__name__, _LAZY)
    """

    def __getattr__(name):
        if name in exports:
            return getattr(importlib.import_module(exports[name]), name)
        raise AttributeError(f"module {module_name!r} has no attribute {name!r}")

    return __getattr__
