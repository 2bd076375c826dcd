"""``python -m tbmdyn``: the command line. SIGINT/SIGTERM are caught before anything is imported:
first by a handler that needs nothing but the interpreter's builtin ``_signal`` (``signal`` itself
imports ``enum``, long enough for a signal to land in it), then by tbmdyn's own."""

import _signal  # isort: skip - must be the first statement: nothing else is guarded before it
import os
import sys


def _interrupted_while_starting(signum, frame):  # nothing was written yet: one line, and out
    sys.stderr.write("tbmdyn: error: interrupted\n")
    sys.stderr.flush()
    os._exit(128 + signum)


_signal.signal(_signal.SIGINT, _interrupted_while_starting)
_signal.signal(_signal.SIGTERM, _interrupted_while_starting)

from tbmdyn.files import install_signal_handlers  # noqa: E402

install_signal_handlers()
try:
    from tbmdyn.cli import main
except BaseException as exc:  # interrupted while starting: nothing was written
    # Python 3.11 wraps an interrupt raised while a class is built in a RuntimeError: look behind it
    link, seen = exc, set()
    while link is not None and not isinstance(link, KeyboardInterrupt) and id(link) not in seen:
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    if not isinstance(link, KeyboardInterrupt):
        raise
    sys.stderr.write("tbmdyn: error: interrupted\n")
    sys.stderr.flush()
    os._exit(getattr(link, "exit_code", 130))

main()
