"""The benchmark scripts as modules (``benchmarks/`` on ``sys.path``, as the scripts put it themselves)."""

from __future__ import annotations

import importlib
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BENCHMARKS = os.path.join(ROOT, "benchmarks")


@pytest.fixture(scope="session")
def bench():
    """``benchmarks/run.py``, imported as the module ``run`` (the process pool unpickles ``launch`` by name)."""
    if BENCHMARKS not in sys.path:
        sys.path.insert(0, BENCHMARKS)
    return importlib.import_module("run")


@pytest.fixture(autouse=True)
def _single_thread():
    """One torch thread per test (``run_one`` sets it for its process), restored afterwards."""
    import torch as th

    threads = th.get_num_threads()
    yield
    th.set_num_threads(threads)
