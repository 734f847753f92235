"""cmd_drake.systems: the CMD as Drake systems.

- `CmdPlant` (`cmd_drake.systems.plant`): the dynamics (3.2.34) as a LeafSystem.
- `LqrBalanceController`, `design_lqr`, `make_lqr_controller`
  (`cmd_drake.systems.lqr`): the discrete LQR balance-and-position controller.

Imported lazily, so ``import cmd_drake.systems`` stays cheap.
"""

_LAZY = {
    "CmdPlant": "cmd_drake.systems.plant",
    "CmdPlant_": "cmd_drake.systems.plant",
    "LqrBalanceController": "cmd_drake.systems.lqr",
    "LqrDesign": "cmd_drake.systems.lqr",
    "design_lqr": "cmd_drake.systems.lqr",
    "make_lqr_controller": "cmd_drake.systems.lqr",
    "linearize_upright": "cmd_drake.systems.lqr",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cmd_drake.systems' has no attribute {name!r}")


__all__ = list(_LAZY)
