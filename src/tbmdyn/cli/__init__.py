"""The ``tbmdyn`` command line (docs/formats.md). Every command takes ``-c FILE`` and ``--set``.

Exit status: 0 success, 2 bad input (one line naming file, key and reason; usage errors too),
1 internal failure (one line), 130/143 interrupted by SIGINT/SIGTERM (one line, old outputs intact).
User text (names, paths, values) is printed literally: the consoles interpret no markup.

One module per group of commands; each registers its commands on :data:`tbmdyn.cli.frame.app`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

# Each module registers its commands on the app; --help lists them in this order.
from tbmdyn.cli import model_commands  # noqa: F401

# isort: split
from tbmdyn.cli import run_commands  # noqa: F401

# isort: split
from tbmdyn.cli import report_command  # noqa: F401

# isort: split
from tbmdyn.cli import (
    event_commands,  # noqa: F401
    frf_commands,  # noqa: F401
    life_commands,  # noqa: F401
    measure_commands,  # noqa: F401
)

# isort: split
from tbmdyn.cli.frame import STATE, app

__all__ = ["app", "main"]


def _interrupted_on_the_way_out(signum: int, frame) -> None:
    sys.stderr.write("tbmdyn: error: interrupted\n")
    sys.stderr.flush()
    os._exit(128 + signum)


def _exit_at_a_signal() -> None:
    """The command is over and its outputs are settled; its exit status is on its way out (exit
    functions, runpy, the interpreter's finalization), where an interrupt raised as an exception
    would replace it or be lost in an exit function. From here a signal ends the process at once,
    with its line."""
    signal.signal(signal.SIGINT, _interrupted_on_the_way_out)
    signal.signal(signal.SIGTERM, _interrupted_on_the_way_out)


def _end_without_teardown(code: object) -> None:
    """End the process now with ``code``, after the exit functions (``atexit``: temporary files,
    worker processes, logging) and with stdout and stderr flushed, but without the interpreter's
    teardown of every module and object. That teardown took 0.3 s of CPU and up to 1.3 s of wall
    time after a ``simulate`` on the busy 2-core machine. It is also the window in which Python has
    already restored the default signal handlers, so a SIGINT there killed the finished command
    silently (exit -2). Returns, and the normal exit follows, only if this Python has no
    ``atexit._run_exitfuncs``."""
    import atexit

    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)  # CPython's, since 3.0 (not documented)
    if run_exit_functions is None:
        return
    status = code if isinstance(code, int) else (0 if code is None else 1)
    if not isinstance(code, int | None):
        sys.stderr.write(f"{code}\n")  # sys.exit("message"), as Python would print it
    run_exit_functions()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # (a closed pipe: nothing more can be said)
            stream.flush()
    os._exit(status)


def main() -> None:
    """Entry point of the ``tbmdyn`` script: SIGINT/SIGTERM end a command with 130/143, one line."""
    try:
        try:
            from tbmdyn.files import command_line_process
            from tbmdyn.runtime import single_thread_blas_env

            single_thread_blas_env()  # before numpy loads: reproducible numbers (tbmdyn.runtime)
            STATE["main"] = True
            command_line_process(debug=bool(os.environ.get("TBMDYN_DEBUG")))
            try:
                app()
            except SystemExit as done:
                _exit_at_a_signal()
                _end_without_teardown(done.code)
                raise
        finally:
            _exit_at_a_signal()
    except KeyboardInterrupt as exc:  # while starting or while typer builds the command: nothing written
        sys.stderr.write("tbmdyn: error: interrupted\n")
        sys.stderr.flush()
        os._exit(getattr(exc, "exit_code", 130))
