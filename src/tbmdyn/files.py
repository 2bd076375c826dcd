"""The ground of every command: atomic writes, bounded input files, interrupts.

* Atomic writing: a result file is either complete or absent, never half-written. The temporary
  file beside the target is named ``.NAME.<pid>.<random>.partSUFFIX``; one left by a killed run
  (its process is gone) is removed by the next write of the same target (:func:`remove_stale`).
* Input files (machine files, CSV inputs) are read only from regular files of bounded size
  (:func:`read_input_text`), or from content handed over with :func:`provided_files` (a Dask
  worker gets the files' content inside its task, not their paths).
* Interrupts: :func:`install_signal_handlers` turns SIGINT and SIGTERM into
  :class:`~tbmdyn.errors.Interrupted`; inside :func:`deferred_signals` (a NetCDF write, a
  figure, a rename) the signal waits until the section ends, so C code never swallows it.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import TracebackType

from tbmdyn.errors import InputError, Interrupted

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (the program's start-up)
if TYPE_CHECKING:
    from concurrent.futures import Future

MAX_INPUT_BYTES = 16 * 1024**2
"""Largest machine file or CSV input read (16 MiB)."""
FREE_SPACE_MARGIN = 1.05
"""A write needs this share of its estimated size free on the target's file system, plus 1 MiB."""

_PROVIDED: dict[str, str] = {}
_SIGNALS = {"depth": 0, "pending": None, "installed": False}


# --- interrupts -----------------------------------------------------------------------------

def _raise_interrupt(signum: int) -> None:
    raise Interrupted(signum)


def _handler(signum: int, frame) -> None:
    if _SIGNALS["pending"] is None:
        _SIGNALS["pending"] = signum  # kept: raised again by check_interrupt should C code swallow it
    if _SIGNALS["depth"] == 0:
        _raise_interrupt(int(_SIGNALS["pending"]))


def _quiet_about_a_pending_interrupt(hook: Callable[..., object]) -> Callable[..., None]:
    """``sys.excepthook`` that prints nothing for the interrupt still pending: C code that swallows
    it prints it through this hook (numba's module set-up calls ``PyErr_Print`` and raises its own
    ImportError), and the command then ends with its one line (:func:`interrupt_pending`)."""

    def excepthook(kind: type[BaseException], value: BaseException, tb: TracebackType | None) -> None:
        if not (isinstance(value, Interrupted) and interrupt_pending()):
            hook(kind, value, tb)

    return excepthook


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`~tbmdyn.errors.Interrupted` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    if not _SIGNALS["installed"]:
        sys.excepthook = _quiet_about_a_pending_interrupt(sys.excepthook)
    _SIGNALS["installed"] = True


def command_line_process(debug: bool = False) -> None:
    """Set up the ``tbmdyn`` program: signal handlers; unless ``debug``, no library warnings and no
    "Exception ignored" reports (errors are one line; worker processes inherit the quiet)."""
    install_signal_handlers()
    if debug:
        return
    import sys
    import warnings

    if not sys.warnoptions:
        warnings.simplefilter("ignore")
        os.environ.setdefault("PYTHONWARNINGS", "ignore")
    sys.unraisablehook = lambda unraisable: None


def check_interrupt() -> None:
    """Raise the interrupt a deferred section (or C code that swallowed it) has held back."""
    signum = _SIGNALS["pending"]
    if signum is not None and _SIGNALS["depth"] == 0:
        _raise_interrupt(int(signum))


def interrupt_pending() -> bool:
    """True when SIGINT or SIGTERM has arrived and not been handled yet."""
    return _SIGNALS["pending"] is not None


def clear_interrupt() -> int | None:
    """Forget a pending interrupt (it has been handled); the signal number it had, if any."""
    signum = _SIGNALS["pending"]
    _SIGNALS["pending"] = None
    return signum


def result_or_interrupt(future: Future, poll: float = 0.25) -> object:
    """``future.result()``, raising a pending interrupt while it waits.

    An interrupt that C code swallowed (or that a library's ``except Exception`` took as the
    RuntimeError Python 3.11 wraps it in) does not break a wait; and the work waited for may be
    stuck on a lock the interrupt left held in this thread (the import lock, numba's compiler
    lock). Checking every ``poll`` seconds ends such a wait with the interrupt instead of a hang."""
    while True:
        try:
            return future.result(timeout=poll)
        except TimeoutError:  # (concurrent.futures.TimeoutError is this builtin from Python 3.11)
            check_interrupt()


def join_or_interrupt(thread: threading.Thread, poll: float = 0.25) -> None:
    """``thread.join()``, raising a pending interrupt while it waits (:func:`result_or_interrupt`)."""
    while thread.is_alive():
        thread.join(poll)
        check_interrupt()


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT/SIGTERM back while the block runs; raise them when it ends."""
    _SIGNALS["depth"] += 1
    try:
        yield
    finally:
        _SIGNALS["depth"] -= 1
    check_interrupt()


# --- input files ----------------------------------------------------------------------------

@contextlib.contextmanager
def provided_files(contents: Mapping[str, str]) -> Iterator[None]:
    """Within the block, :func:`read_input_text` of one of these paths returns the given content."""
    saved = dict(_PROVIDED)
    _PROVIDED.update(contents)
    try:
        yield
    finally:
        _PROVIDED.clear()
        _PROVIDED.update(saved)


def read_input_text(path: str | Path, what: str = "file", key: str | None = None) -> str:
    """The text of an input file: a regular file of at most :data:`MAX_INPUT_BYTES`, UTF-8 (a
    byte-order mark is dropped). Devices, FIFOs, directories and huge files are refused at once."""
    src = str(path)
    if src in _PROVIDED:
        return _PROVIDED[src].removeprefix("\ufeff")
    try:
        st = os.stat(src)
    except FileNotFoundError:
        raise InputError(f"{what} not found", source=src, key=key) from None
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror or exc})", source=src, key=key) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a directory, expected a {what}", source=src, key=key)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"is not a regular file (a device, FIFO or socket), expected a {what}", source=src,
                         key=key)
    if st.st_size > MAX_INPUT_BYTES:
        raise InputError(f"is {st.st_size / 1024**2:.0f} MiB, larger than the {MAX_INPUT_BYTES // 1024**2} MiB "
                         f"accepted for a {what}", source=src, key=key)
    try:
        fd = os.open(src, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            data = fh.read(MAX_INPUT_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror or exc})", source=src, key=key) from None
    if len(data) > MAX_INPUT_BYTES:
        raise InputError(f"is larger than the {MAX_INPUT_BYTES // 1024**2} MiB accepted for a {what}", source=src,
                         key=key)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"cannot read {what}: not UTF-8 text (byte {exc.start})", source=src, key=key) from None


# --- output files ---------------------------------------------------------------------------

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


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when ``a`` and ``b`` name the same file (existing or not)."""
    return os.path.realpath(a) == os.path.realpath(b)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def temp_prefix(target: Path) -> str:
    """The prefix of this process's temporary names beside ``target``: ``.NAME.<pid>.``."""
    return f".{target.name}.{os.getpid()}."


def remove_stale(target: Path, suffix: str) -> list[Path]:
    """Remove ``.NAME.<pid>.*SUFFIX`` files and folders beside ``target`` whose process is gone."""
    parent = target.parent if str(target.parent) else Path(".")
    pattern = re.compile(re.escape(f".{target.name}.") + r"(\d+)\.[^/]*" + re.escape(suffix) + "$")
    removed = []
    try:
        names = os.listdir(parent)
    except OSError:
        return removed
    for name in names:
        m = pattern.match(name)
        if m is None or _pid_alive(int(m.group(1))):
            continue
        p = parent / name
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


def check_free_space(path: str | Path, need_bytes: float, key: str = "output") -> None:
    """Refuse a write of about ``need_bytes`` where the file system of ``path`` has not that much free."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        return
    need = need_bytes * FREE_SPACE_MARGIN + 1024**2
    if need > free:
        raise InputError(f"not enough free space: the file needs about {need / 1024**2:.1f} MiB, "
                         f"{free / 1024**2:.1f} MiB are free (free some space or write elsewhere)",
                         source=str(target), key=key)


def disk_full(exc: BaseException) -> bool:
    """True when ``exc`` (or its cause) says the disk or quota is full."""
    import errno

    seen = 0
    while exc is not None and seen < 5:
        if getattr(exc, "errno", None) in (errno.ENOSPC, errno.EDQUOT):
            return True
        text = str(exc).lower()
        if "no space left" in text or "disk quota" in text or "errno = 28" in text:
            return True
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return False


@contextlib.contextmanager
def atomic_path(path: str | Path, key: str = "output") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    A full disk while writing is an :class:`InputError` naming the file (the old file stays)."""
    target = check_output_file(path, key)
    parent = target.parent if str(target.parent) else Path(".")
    suffix = ".part" + target.suffix
    remove_stale(target, suffix)
    tmp_path: Path | None = None
    try:
        with deferred_signals():  # an interrupt in here is raised once `tmp_path` is set
            try:
                fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target), suffix=suffix, dir=parent)
            except OSError as exc:
                raise InputError(f"cannot write here ({exc.strerror})", source=str(target), key=key) from None
            tmp_path = Path(tmp)
            os.close(fd)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    except BaseException:  # not yet the caller's: not left behind
        if tmp_path is not None:
            with contextlib.suppress(OSError):
                tmp_path.unlink()
        raise
    try:
        try:
            yield tmp_path
        except (OSError, RuntimeError) as exc:
            if disk_full(exc):
                raise InputError("disk full while writing; the earlier file, if any, is unchanged (free some "
                                 "space or write elsewhere)", source=str(target), key=key) from None
            raise
        check_interrupt()
        with deferred_signals():
            os.replace(tmp_path, target)
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink()


def write_text_atomic(path: str | Path, text: str, key: str = "output") -> None:
    with atomic_path(path, key) as tmp, deferred_signals():
        tmp.write_text(text, encoding="utf-8")
