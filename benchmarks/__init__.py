"""tbmdyn benchmarks: ``make bench`` runs ``bash benchmarks/setup.sh`` then ``python -m benchmarks.run``.

Every module ``benchmarks/bench_*.py`` with a ``run()`` function is discovered by
:mod:`benchmarks.run`; see ``benchmarks/README.md`` for the protocol.
"""
