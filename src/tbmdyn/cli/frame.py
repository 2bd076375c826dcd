"""The command line's frame: the typer app, one-line usage errors, the shared options and the guard
that turns failures into exit codes.

Exit status: 0 success, 2 bad input (one line naming file, key and reason; usage errors too),
1 internal failure (one line), 130/143 interrupted by SIGINT/SIGTERM (one line, old outputs intact).
User text (names, paths, values) is printed literally: the consoles interpret no markup.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from tbmdyn.cli_output import (
    cli_message,
)
from tbmdyn.errors import InputError, Interrupted

STATE = {"main": False}
"""``main``: running as the ``tbmdyn`` program (an interrupt then ends the process at once)."""


class _OneLineGroup(TyperGroup):
    """Usage errors (unknown option, bad value, missing option) as one line and exit 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        from tbmdyn.files import clear_interrupt

        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except Exception as exc:  # typer's (vendored) click exceptions: known by their interface
            name = type(exc).__name__
            if name == "NoArgsIsHelpError":
                sys.stdout.write(exc.ctx.get_help() + "\n")
                rv = 2
            elif name == "Abort":
                sys.stderr.write("tbmdyn: error: interrupted\n")
                rv = 130
            elif hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
                ctx = getattr(exc, "ctx", None)
                where = f" (see {ctx.command_path} --help)" if ctx is not None else ""
                sys.stderr.write(f"tbmdyn: error: {' '.join(exc.format_message().split())}{where}\n")
                rv = exc.exit_code
            else:
                raise
        signum = clear_interrupt()
        if rv == 130 and signum:  # interrupted while parsing: typer returns 130, silently, for any signal
            rv = 128 + signum
            sys.stderr.write("tbmdyn: error: interrupted\n")  # (a handled interrupt is cleared, so no repeat)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, cls=_OneLineGroup,
                  help="Coupled vibration of a hard-rock TBM host system.")


def _version(value: bool) -> None:
    if value:
        from tbmdyn import __version__

        sys.stdout.write(f"tbmdyn {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="print the version and exit")] = False) -> None:
    """Coupled vibration of a hard-rock TBM host system."""

ConfigOpt = Annotated[Path | None, typer.Option("--config", "-c", help="machine TOML file "
                                                "(default: the built-in machine)")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="override PATH=VALUE, repeatable")]
JsonOpt = Annotated[bool, typer.Option("--json", help="machine-readable JSON on stdout")]


def fail(message: str, code: int) -> None:
    """Write ``tbmdyn: error: MESSAGE`` on stderr and end the command with ``code``."""
    sys.stderr.write(f"tbmdyn: error: {message}\n")
    raise typer.Exit(code)


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The interrupt an exception wraps, if any: Python 3.11 turns an interrupt raised while a class
    is built (``__set_name__``, e.g. during a pydantic model's first import) into a RuntimeError
    whose cause is the interrupt."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, KeyboardInterrupt):
            return link
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return None


def interrupted(exc: KeyboardInterrupt) -> None:
    """End the command after an interrupt: one line, exit 128 + the signal (130 for Ctrl-C)."""
    from tbmdyn.files import clear_interrupt

    clear_interrupt()
    code = getattr(exc, "exit_code", 130)
    sys.stderr.write("tbmdyn: error: interrupted\n")
    if STATE["main"]:  # the outputs are settled (old ones intact): end now, wait for no thread
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
    raise typer.Exit(code) from None


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn InputError into exit 2 with one line, any other failure into exit 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except InputError as exc:
            fail(cli_message(exc), 2)
        except KeyboardInterrupt as exc:
            interrupted(exc)
        except Exception as exc:
            from tbmdyn.files import clear_interrupt, disk_full, interrupt_pending

            cause = interrupt_behind(exc)
            if cause is None and interrupt_pending():
                # C code swallowed the interrupt and raised its own error (seen: SIGINT during numba's
                # module set-up, an ImportError "numba._devicearray failed to import"): the interrupt
                cause = Interrupted(clear_interrupt())
            if cause is not None:
                interrupted(cause)
            if disk_full(exc):
                fail("disk full: no space left on the output's file system (free some space or write "
                      "elsewhere); earlier outputs are unchanged", 2)
            if os.environ.get("TBMDYN_DEBUG"):
                raise
            fail(f"internal error: {exc.__class__.__name__}: {exc} (set TBMDYN_DEBUG=1 for a "
                  "traceback)", 1)

    return wrapper


def machine_from_options(config: Path | None, overrides: list[str] | None):
    """The machine of ``-c FILE`` (default: the built-in one) with the ``--set`` overrides applied."""
    from tbmdyn.machine.loader import load_machine

    return load_machine(config, overrides or ())
