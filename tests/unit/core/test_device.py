"""Device choice, threads and the CPU name that results carry."""

from pathlib import Path

import pytest
import torch

from pickcell_core.learning.device import cpu_model, resolve_device, set_threads


def test_cpu_model_reads_the_model_name_line(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9R14 96-Core Processor\nflags\t: avx2\n")
    assert cpu_model(info) == "AMD EPYC 9R14 96-Core Processor"


def test_cpu_model_of_this_machine_is_named() -> None:
    assert cpu_model() not in ("", "unknown")


def test_unknown_device_and_missing_gpu_are_errors() -> None:
    with pytest.raises(ValueError, match="device must be one of"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA GPU"):
            resolve_device("cuda")
    assert resolve_device("cpu") == torch.device("cpu")


def test_negative_threads_are_refused() -> None:
    with pytest.raises(ValueError, match="threads must be >= 0"):
        set_threads(-1)
