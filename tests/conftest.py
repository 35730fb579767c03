"""Fixtures shared by the CPU tests."""

import pytest
import torch


@pytest.fixture
def one_torch_thread():
    """Tiny networks: one thread is as fast, and suffers less from other processes on a shared machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
