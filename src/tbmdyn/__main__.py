"""``python -m tbmdyn``: the command line."""

from tbmdyn.cli import main

main()
