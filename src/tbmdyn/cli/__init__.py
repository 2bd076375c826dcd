"""The ``tbmdyn`` command line (docs/formats.md). Every command takes ``-c FILE`` and ``--set``.

Exit status: 0 success, 2 bad input (one line naming file, key and reason; usage errors too),
1 internal failure (one line), 130/143 interrupted by SIGINT/SIGTERM (one line, old outputs intact).
User text (names, paths, values) is printed literally: the consoles interpret no markup.

One module per group of commands; each registers its commands on :data:`tbmdyn.cli.frame.app`.
"""

from __future__ import annotations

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


def main() -> None:
    """Entry point of the ``tbmdyn`` script: SIGINT/SIGTERM end a command with 130/143, one line."""
    try:
        try:
            from tbmdyn.files import command_line_process
            from tbmdyn.runtime import single_thread_blas_env

            single_thread_blas_env()  # before numpy loads: reproducible numbers (tbmdyn.runtime)
            STATE["main"] = True
            command_line_process(debug=bool(os.environ.get("TBMDYN_DEBUG")))
            app()
        finally:
            # The command is over and its outputs are settled; its exit status is on its way out
            # through runpy and the interpreter's finalization, where an interrupt raised as an
            # exception would replace it (seen: a silent death by SIGINT, exit -2, the output
            # complete). From here a signal ends the process at once, with its line.
            signal.signal(signal.SIGINT, _interrupted_on_the_way_out)
            signal.signal(signal.SIGTERM, _interrupted_on_the_way_out)
    except KeyboardInterrupt as exc:  # while starting or while typer builds the command: nothing written
        sys.stderr.write("tbmdyn: error: interrupted\n")
        sys.stderr.flush()
        os._exit(getattr(exc, "exit_code", 130))
