"""pytest at the repository root: the docstring examples of src/tbmdyn run as tests (--doctest-modules)."""

collect_ignore = ["src/tbmdyn/__main__.py"]  # importing it runs the command line
