"""Fixtures of the umi_diffusion tests: small UMI-layout checkpoints, one torch thread."""

from __future__ import annotations

import pytest
import torch

from policies.umi_diffusion.fixtures import write_fixture_checkpoint


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tests share two cores with others; one thread is also the fastest for tiny models."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_ckpt(tmp_path_factory):
    """A tiny random-weight checkpoint in the UMI layout (EMA weights in use)."""
    return write_fixture_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.ckpt", seed=3)
