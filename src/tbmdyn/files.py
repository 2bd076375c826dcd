"""Atomic file writing: a result file is either complete or absent, never half-written."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from tbmdyn.errors import InputError


def ensure_writable_dir(path: str | Path, key: str = "output") -> Path:
    """Create ``path`` (a directory) if needed; unwritable -> :class:`InputError`."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create directory ({exc.strerror})", source=str(p), key=key) from None
    if not os.access(p, os.W_OK):
        raise InputError("directory is not writable", source=str(p), key=key)
    return p


def check_output_file(path: str | Path, key: str = "output") -> Path:
    """``path`` as a file to (over)write: its directory must exist and it must not be a directory."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise InputError("directory does not exist", source=str(target), key=key)
    if target.is_dir():
        raise InputError("is a directory, expected a file name", source=str(target), key=key)
    return target


@contextlib.contextmanager
def atomic_path(path: str | Path, key: str = "output") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically."""
    target = check_output_file(path, key)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part" + target.suffix,
                                   dir=parent)
    except OSError as exc:
        raise InputError(f"cannot write here ({exc.strerror})", source=str(target), key=key) from None
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(path: str | Path, text: str, key: str = "output") -> None:
    with atomic_path(path, key) as tmp:
        tmp.write_text(text, encoding="utf-8")
