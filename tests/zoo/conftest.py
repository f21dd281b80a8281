import pytest


@pytest.fixture(autouse=True)
def _single_thread():
    """One torch thread per test (two xdist workers on two cores), restored afterwards."""
    import torch as th

    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)
