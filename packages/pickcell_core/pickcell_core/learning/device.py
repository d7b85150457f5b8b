"""Device choice and seeding shared by every learner."""

from __future__ import annotations

import platform
import random
from pathlib import Path

import numpy as np
import torch

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str) -> torch.device:
    """``auto``: CUDA when present, else the CPU; ``cuda`` without a GPU is an error."""
    if name not in DEVICES:
        raise ValueError(f"device must be one of {DEVICES}, got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' asked for, but torch sees no CUDA GPU (use 'auto' or 'cpu')")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's and torch's generators together."""
    random.seed(seed)
    np.random.seed(seed)  # third-party code may draw from the global generator
    torch.manual_seed(seed)


def set_threads(threads: int) -> None:
    """Torch's intra-op threads for this process (0: torch's default, every core). A node that
    runs a small network beside other processes takes 1: idle OpenMP threads spin and take
    the cores the physics and the learner need."""
    if threads < 0:
        raise ValueError(f"threads must be >= 0, got {threads}")
    if threads:
        torch.set_num_threads(threads)


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """This machine's CPU model, as results name it beside their figures (torch and PyBullet
    run 2-3.5x apart between x86-64 CPUs)."""
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"
