"""Shared test fixtures."""
import pytest
import torch


@pytest.fixture
def one_torch_thread():
    """Small models on a shared CPU: one intra-op thread avoids OpenMP oversubscription stalls."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
