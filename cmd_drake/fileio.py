"""Reading input text files with one-line errors; writing output files atomically.

`read_text` reads a text input (a scenario, a parameter or spec YAML, a
``.trj``, a map) or raises the caller's one-line error naming the file: no
such file, a directory, unreadable, binary data (a NUL byte) or not UTF-8.

A file is written to a temporary file in the same directory, which then
replaces the target with ``os.replace`` (atomic on POSIX and Windows), so a
reader never sees a half-written file and a failure leaves the target as it
was.  The temporary file is created like ``open(path, "w")`` would create the
target (mode ``0o666`` less the umask).

`check_output_file` and `check_output_dir` check, before any work is done,
that an output can be written where the user asked (an existing directory
given as a file name, a path under a regular file, a folder that refuses new
files), raising `OutputPathError` with a one-line message that names the path
and the reason.

`save_figure` writes a matplotlib figure as a PNG that way; `load_yaml` parses
the YAML of the scenario, spec and override texts (YAML 1.2 floats).
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path

from cmd_drake.errors import CmdError


class OutputPathError(CmdError, OSError):
    """An output cannot be written where it was asked for (one-line message)."""


def read_text(path, what: str = "file", fmt: str = "text", error=CmdError) -> str:
    """The UTF-8 text of the file ``path``, else ``error`` (an exception class)
    with one line ``<path>: <reason>``: ``no such file``, ``is a directory,
    not a <what>``, ``cannot read (...)``, ``not a <fmt> text file (binary
    data)`` (a NUL byte) or ``not a UTF-8 text file (byte N)``."""
    source = str(path)
    path = Path(path)
    if _is_dir(path):
        raise error(f"{source}: is a directory, not a {what}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{source}: no such file") from None
    except OSError as e:
        raise error(f"{source}: cannot read ({_reason(e)})") from None
    if b"\0" in data:
        raise error(f"{source}: not a {fmt} text file (binary data)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{source}: not a UTF-8 text file (byte {e.start})") from None


def _label(what) -> str:
    return f"{what}: " if what else ""


def _reason(e: OSError) -> str:
    return e.strerror or " ".join(str(e).split()) or type(e).__name__


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:
        return False


def _nearest_existing(path: Path, what) -> Path:
    """The nearest existing ancestor of ``path`` (where missing folders would be
    created); it must be a directory."""
    for a in [path.parent, *path.parent.parents]:
        try:
            os.stat(a)
        except FileNotFoundError:
            continue
        except NotADirectoryError:  # an ancestor further up is a file
            continue
        except OSError as e:
            raise OutputPathError(f"{_label(what)}cannot create {path}: {a}: {_reason(e)}") \
                from None
        if not _is_dir(a):
            raise OutputPathError(f"{_label(what)}cannot create {path}: {a} is not a directory")
        return a
    return Path(".")


def _probe(directory: Path, what) -> None:
    """Create and remove a temporary file in ``directory``: the real test of
    being able to write there (``os.access`` says yes to root everywhere)."""
    try:
        fd, tmp = _create_temporary(directory / "probe")
    except OSError as e:
        raise OutputPathError(f"{_label(what)}cannot write into {directory}: {_reason(e)}") \
            from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path, what=None) -> Path:
    """Check that the file ``path`` can be written (missing folders created).

    Parameters
    ----------
    path : str or Path
    what : str, optional
        The option or field that named it (e.g. ``"--out"``), put first in the
        message.

    Returns
    -------
    Path

    Raises
    ------
    OutputPathError
        ``path`` is a directory, an ancestor is not a directory, or the
        folder refuses new files.  Nothing is left behind.
    """
    path = Path(path)
    if _is_dir(path):
        raise OutputPathError(f"{_label(what)}{path} is a directory; give a file name")
    _probe(_nearest_existing(path, what), what)
    return path


def check_output_dir(path, what=None) -> Path:
    """Check that the folder ``path`` can be created (or is a directory) and
    filled, and that its parent takes the temporary folder the outputs are
    written into first (`cmd_drake.runner`).  Raises `OutputPathError` like
    `check_output_file`; nothing is created."""
    path = Path(path)
    if _is_dir(path):
        _probe(path, what)
    elif os.path.lexists(path):
        raise OutputPathError(f"{_label(what)}{path} exists and is not a directory")
    _probe(_nearest_existing(path, what), what)
    return path


def _create_temporary(path: Path):
    """A new, exclusively created file next to ``path``: ``(fd, temporary path)``."""
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                           | getattr(os, "O_BINARY", 0), 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"{path}: no free temporary file name next to it")


@contextmanager
def atomic_open(path, mode: str = "w", **kwargs):
    """Open ``path`` for writing, atomically (module docstring).

    Parameters
    ----------
    path : str or Path
        The target; its directory must exist.
    mode : "w" or "wb"
        Text or binary.
    **kwargs
        Passed to `open` (e.g. ``encoding``).

    Yields
    ------
    file object
        Write to it inside the ``with`` block; the target is replaced when the
        block ends without an exception.  On an exception the temporary file
        is removed and the exception propagates.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    fd, tmp = _create_temporary(path)
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomically(path, data, **kwargs) -> Path:
    """Write ``data`` (str or bytes) to ``path`` atomically; returns ``Path(path)``."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w", **kwargs) as f:
        f.write(data)
    return Path(path)


def staging_dir(out_dir, field: str = "") -> Path:
    """A new hidden folder beside ``out_dir`` (``.NAME.tmp-*``, on the same
    file system, so files written there move into ``out_dir`` with an atomic
    ``os.replace``), its parent created as needed; `OutputPathError` (one line,
    starting with the name ``field`` when given) when it cannot be created.
    The caller removes it."""
    import tempfile
    out_dir = Path(out_dir)
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    except OSError as e:
        where = f"{field}: " if field else ""
        raise OutputPathError(f"{where}cannot create {out_dir}: {e.strerror or e}") from None


#: The resolution of every PNG figure (dots per inch).  Figures are created at
#: it (``Figure(..., dpi=SAVE_DPI)``), so that ``tight_layout`` measures the
#: text with the renderer and the text metrics the saved PNG then reuses
#: (at another dpi the figure's text is laid out twice).
SAVE_DPI = 110


def save_figure(fig, path) -> Path:
    """Render the matplotlib figure ``fig`` with Agg and write it to ``path`` as
    a PNG (`SAVE_DPI`) atomically (`atomic_open`), creating its folder; returns
    the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=SAVE_DPI)
    return path


def _yaml_loader():
    """The loader of `load_yaml`: PyYAML's safe loader reading ``1e-8`` as a number (YAML 1.2's float
    syntax; YAML 1.1 wants ``1.0e-8``), so that a quoted ``"5"`` is the only
    way a string reaches a numeric field -- and is rejected there."""
    global _LOADER
    if _LOADER is None:
        import re

        import yaml

        class Loader(yaml.SafeLoader):
            pass

        Loader.add_implicit_resolver(
            "tag:yaml.org,2002:float",
            re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$""", re.X),
            list("-+0123456789."))
        _LOADER = Loader
    return _LOADER


_LOADER = None


def load_yaml(text):
    """The YAML document ``text`` parsed by PyYAML's safe loader, except that
    ``1e-8`` is a number (YAML 1.2's float syntax; YAML 1.1 wants ``1.0e-8``):
    a quoted ``"5"`` is then the only way a string reaches a numeric field.
    Raises ``yaml.YAMLError`` for invalid YAML."""
    import yaml
    return yaml.load(text, Loader=_yaml_loader())


def shown_path(path) -> str:
    """``path`` relative to the working directory when it lies inside it, else as
    given: what a report or a record written into a folder others read names
    (no machine's folders)."""
    text = str(path)
    try:
        rel = os.path.relpath(text)
    except ValueError:   # another drive
        return text
    return text if rel.startswith("..") else rel
