"""Reproducible numbers: every process that computes runs BLAS on one thread (tbmdyn.runtime)."""

import subprocess
import sys

from threadpoolctl import threadpool_info, threadpool_limits

from tbmdyn.runtime import one_blas_thread


def blas_threads() -> set[int]:
    return {info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"}


def test_the_command_line_and_its_workers_run_one_blas_thread():
    code = ("import tbmdyn.cli as cli; cli.app = lambda: None; cli.main();"  # the entry point, no command
            "import numpy; from threadpoolctl import threadpool_info;"
            "print(sorted({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PATH": ""}).stdout.strip()
    assert out == "[1]"


CALLER_THREADS = 2
"""The caller's own BLAS threads in the tests below: not 1 (the test processes run one thread,
tests/conftest.py), so that a block that failed to restore them would be seen."""


def test_in_process_runs_restore_the_callers_threads():
    import numpy  # noqa: F401 - loads BLAS

    with threadpool_limits(limits=CALLER_THREADS, user_api="blas"):
        before = blas_threads()
        assert before == {CALLER_THREADS}
        with one_blas_thread():
            assert blas_threads() == {1}
        assert blas_threads() == before


def test_the_kept_thread_pool_scan_limits_and_restores_every_time():
    """one_blas_thread keeps its scan of the loaded pools (it costs more than a modal case): the
    second and later blocks must limit and restore exactly as the first."""
    import numpy  # noqa: F401 - loads BLAS

    with threadpool_limits(limits=CALLER_THREADS, user_api="blas"):
        before = blas_threads()
        assert before == {CALLER_THREADS}
        for _ in range(3):
            with one_blas_thread():
                assert blas_threads() == {1}
            assert blas_threads() == before
