"""A scenario's designed controller as dependency-free C99 (`export_controller`).

`export_controller(scenario, out_dir)` designs the scenario's controller as a
run would (its config's ``make_controller`` on the model parameters and the
scenario's reference) and writes into ``out_dir``:

* ``cmd_controller.h``: sizes, the controller's state struct and three
  functions, ``cmd_controller_init``, ``cmd_controller_reference`` (the
  scenario's reference at time ``t``, when it is exported) and
  ``cmd_controller_update`` (one control step);
* ``cmd_controller.c``: the law and its tables (``static const``; no
  allocation, no other file-scope data, only ``<math.h>``), every double
  printed with ``%.17g``;
* ``main.c``: a harness that reads CSV rows of ``t, x[, x_ref[, tau_ff]]``
  on stdin and prints ``t, tau, status`` per row (`cmd_drake.export.c_source`).

One module per controller kind writes the law: `cmd_drake.export.lqr`,
`cmd_drake.export.velocity_lqr`, `cmd_drake.export.tvlqr` (with its plan) and
`cmd_drake.export.mpc` (the QP's matrices laid out for DAQP's C interface).
A controller of another kind (backstepping, the PFL, ...) raises
`ScenarioError` naming ``controller.type``.  The files are written into a
temporary folder next to ``out_dir`` and moved in only when all are written,
so a failure leaves ``out_dir`` as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from cmd_drake.errors import ScenarioError

__all__ = ["EXPORTABLE", "export_files", "export_controller", "write_directory"]

#: The controller kinds that can be exported, with the module that writes each.
EXPORTABLE = ("lqr", "velocity_lqr", "tvlqr", "mpc")


def export_files(scenario) -> dict:
    """``{file name: text}`` of the export of ``scenario``'s controller (module
    docstring); raises `ScenarioError` (one line naming the field) when it
    cannot be exported."""
    from cmd_drake.export import c_source
    from cmd_drake.export.reference import reference_code
    config = scenario.controller
    kind = config.type
    if kind not in EXPORTABLE:
        raise ScenarioError(f"controller.type: a {kind} controller cannot be exported as C "
                            f"(exportable: {', '.join(EXPORTABLE)})")
    params = scenario.model_params
    system, _ = config.make_controller(params, scenario.reference)
    reference = reference_code(scenario.reference, params)
    if kind == "lqr":
        from cmd_drake.export.lqr import export_lqr as write
    elif kind == "velocity_lqr":
        from cmd_drake.export.velocity_lqr import export_velocity_lqr as write
    elif kind == "tvlqr":
        from cmd_drake.export.tvlqr import export_tvlqr as write
    else:
        from cmd_drake.export.mpc import export_mpc as write
    if kind == "mpc":
        files = write(system, scenario.name, reference, reference_config=scenario.reference)
    else:
        files = write(system, scenario.name, reference)
    files[c_source.HARNESS] = c_source.HARNESS_TEXT
    return files


def export_controller(scenario, out_dir) -> dict:
    """Write the export of ``scenario``'s controller into ``out_dir`` (created
    if missing; files of the same names replaced); returns ``{file name:
    path}``."""
    return write_directory(export_files(scenario), out_dir)


def write_directory(files: dict, out_dir) -> dict:
    """Write ``{name: text}`` into the folder ``out_dir``: first into a
    temporary folder next to it, then that folder renamed to ``out_dir`` (or,
    when ``out_dir`` exists, each file moved in with ``os.replace``); on any
    failure the temporary folder is removed and ``out_dir`` is as it was."""
    out = Path(out_dir)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        for name, text in files.items():
            with open(tmp / name, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
        if not os.path.lexists(out):
            os.rename(tmp, out)
        else:
            for name in files:
                os.replace(tmp / name, out / name)
            tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {name: out / name for name in files}
