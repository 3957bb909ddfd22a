"""Atomic file writing: a temporary file in the target folder, then ``os.replace``."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from multipark.io.errors import InputError


def check_writable(path: str | os.PathLike) -> Path:
    """Fail early, before any work, when ``path`` cannot be written.

    Raises:
        InputError: the folder is missing or not writable, or ``path`` is a folder or another
            non-regular file (a device, a pipe).
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError("is a directory, cannot write a file there", file=str(path))
    if path.exists() and not path.is_file():  # a device, a pipe: an atomic replace would destroy it
        raise InputError("is not a regular file, cannot write a file there", file=str(path))
    if not parent.is_dir():
        raise InputError(f"output folder {str(parent)!r} does not exist", file=str(path))
    if not os.access(parent, os.W_OK):
        raise InputError(f"output folder {str(parent)!r} is not writable", file=str(path))
    return path


def check_folder_writable(path: str | os.PathLike) -> Path:
    """Fail early, before any work, when the folder ``path`` can neither be used nor created.

    Raises:
        InputError: ``path`` is a file, or its nearest existing ancestor is no writable folder.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a directory", file=str(path))
    probe = path.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"cannot create a folder under {str(probe)!r}, which is not a directory", file=str(path))
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"folder {str(probe)!r} is not writable", file=str(path))
    return path


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically; a crash leaves the old file or the new one.

    Raises:
        InputError: ``path`` cannot be written (see :func:`check_writable`; or the file system refuses).
    """
    path = check_writable(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise InputError(f"cannot write there: {e.strerror or e}", file=str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise InputError(f"cannot write: {e.strerror or e}", file=str(path)) from None
        raise


def copy_file_atomic(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Copy ``src`` to ``dst`` through ``dst.part`` and a rename: a copy killed half way leaves no ``dst``."""
    dst = Path(dst)
    tmp = dst.with_name(dst.name + ".part")
    shutil.copyfile(src, tmp)
    tmp.replace(dst)


def write_json_atomic(path: str | os.PathLike, obj, indent: int | None = None) -> None:
    """Serialise ``obj`` as JSON (no NaN/inf allowed) and write it atomically."""
    text = json.dumps(obj, indent=indent, allow_nan=False)
    write_bytes_atomic(path, (text + "\n").encode("utf-8"))


def read_json(path: str | os.PathLike):
    """Read a JSON file; missing, unreadable or malformed files raise :class:`InputError`.

    NaN and ±Infinity literals are refused.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such file", file=str(path)) from None
    except IsADirectoryError:
        raise InputError("is a directory, expected a JSON file", file=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read: {e}", file=str(path)) from None

    def _bad_constant(name):
        raise ValueError(f"non-finite number {name} is not allowed")

    try:
        return json.loads(text, parse_constant=_bad_constant)
    except json.JSONDecodeError as e:
        raise InputError(f"malformed JSON at line {e.lineno} column {e.colno}: {e.msg}", file=str(path)) from None
    except (ValueError, RecursionError) as e:
        raise InputError(f"malformed JSON: {e}", file=str(path)) from None


def read_json_record(path: str | os.PathLike) -> dict | None:
    """A JSON file's mapping, or ``None`` when the file is missing, unreadable, malformed or not a mapping
    (a record a job wrote for itself, which it may redo)."""
    try:
        obj = read_json(path)
    except InputError:
        return None
    return obj if isinstance(obj, dict) else None
