"""Choosing the torch device of a training run: a missing CUDA device is a device error."""

from __future__ import annotations

import pytest
import torch

from hcsf.errors import HcsfError
from hcsf.safety.training.checkpoint import CheckpointError
from hcsf.safety.training.sac import DeviceError, pick_device


def test_auto_and_cpu_always_give_a_device() -> None:
    assert pick_device("cpu") == torch.device("cpu")
    assert pick_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA device")
def test_cuda_without_a_cuda_device_is_a_device_error_not_a_checkpoint_error() -> None:
    with pytest.raises(DeviceError, match="no CUDA device is present") as caught:
        pick_device("cuda")
    assert isinstance(caught.value, HcsfError) and not isinstance(caught.value, CheckpointError)
