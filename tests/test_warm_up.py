"""The numba warm-up (tbmdyn.analysis.warm_up): its jobs reach every cached kernel, and its parts
split the jobs without losing or repeating one."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

import tbmdyn
from tbmdyn.analysis.warm_up import JOBS, USAGE, jobs_of_part, warm_up


def cached_kernels() -> dict[str, CPUDispatcher]:
    """Every ``@njit(cache=True)`` function of tbmdyn that Python code calls (the ``inline="always"``
    helpers are compiled into their callers), found by importing each module that uses numba."""
    kernels = {}
    for info in pkgutil.walk_packages(tbmdyn.__path__, "tbmdyn."):
        spec = importlib.util.find_spec(info.name)
        if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
            continue
        if "njit" not in Path(spec.origin).read_text(encoding="utf-8"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == info.name
                    and obj.stats.cache_path is not None and obj.targetoptions.get("inline") != "always"):
                kernels[f"{info.name}.{name}"] = obj
    return kernels


def reached(kernels: dict[str, CPUDispatcher]) -> set[str]:
    """The kernels compiled in this process, and those their code calls, transitively. (A kernel
    loaded from the on-disk cache brings the machine code of the kernels it calls with it, and
    those hold no signature of their own in this process.)"""
    by_id = {id(k): name for name, k in kernels.items()}
    done = {name for name, k in kernels.items() if k.signatures}
    todo = list(done)
    while todo:
        caller = kernels[todo.pop()].py_func
        for global_name in caller.__code__.co_names:
            name = by_id.get(id(caller.__globals__.get(global_name)))
            if name is not None and name not in done:
                done.add(name)
                todo.append(name)
    return done


def test_the_jobs_compile_every_cached_kernel():
    """After :func:`warm_up` each kernel was compiled (or loaded from the on-disk cache) in this
    process, itself or inside a kernel that calls it: a new kernel that no job reaches fails here,
    by name. About 50 kernels in 2026; fewer than 20 would mean the search above found too little."""
    kernels = cached_kernels()
    assert len(kernels) >= 20, sorted(kernels)
    warm_up()
    assert sorted(set(kernels) - reached(kernels)) == []


@pytest.mark.parametrize("parts", [1, 2, 3, len(JOBS) + 1])
def test_the_parts_split_the_jobs_exactly(parts):
    chosen = [job.name for part in range(parts) for job in jobs_of_part(part, parts)]
    assert sorted(chosen) == sorted(job.name for job in JOBS)
    if parts == 2:  # balanced: the heavier part carries at most the largest job more than the lighter
        costs = [sum(job.cost for job in jobs_of_part(p, 2)) for p in range(2)]
        assert abs(costs[0] - costs[1]) <= max(job.cost for job in JOBS)


def test_a_part_outside_the_range_is_refused():
    with pytest.raises(ValueError, match=r"part must be in 0\.\.1"):
        jobs_of_part(2, 2)


@pytest.mark.parametrize("args", [["--part", "2/2"], ["--part", "one/2"], ["--parts", "0/2"], ["0/2"]])
def test_a_bad_command_line_is_the_usage_line_and_exit_2(args):
    proc = subprocess.run([sys.executable, "-m", "tbmdyn.analysis.warm_up", *args], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [USAGE]
