"""``python -m tbmdyn``: the command line. SIGINT/SIGTERM are caught before anything is imported."""

import os
import sys

from tbmdyn.files import install_signal_handlers

install_signal_handlers()
try:
    from tbmdyn.cli import main
except KeyboardInterrupt as exc:  # interrupted while starting: nothing was written
    sys.stderr.write("tbmdyn: error: interrupted\n")
    sys.stderr.flush()
    os._exit(getattr(exc, "exit_code", 130))

main()
