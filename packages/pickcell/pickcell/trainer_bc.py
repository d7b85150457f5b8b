"""The trainer node's bc: behavioural cloning from demonstration bags, each checkpoint announced."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch
from rclpy.impl.rcutils_logger import RcutilsLogger

from pickcell.trainer_params import own_batch
from pickcell_core.learning.bc import BCConfig
from pickcell_core.learning.train import train_bc_on_bags

BC_OPTIONS = ("lr", "batch_size", "width", "augment", "seed")  # the trainer's parameters that are BCConfig's


def run_bc(p: dict, out_dir: Path, device: torch.device, announce: Callable[[Path], None], logger: RcutilsLogger) -> None:
    """BC from the bags in ``p['demos']`` for ``p['steps']`` updates (the core's loop), each
    checkpoint's path to ``announce``; exits 0 when done, 2 on demonstrations or a checkpoint
    to resume from that cannot be used."""
    try:
        if not p["demos"]:
            raise ValueError("bc needs parameter 'demos': a folder of expert episode bags")
        cfg = BCConfig(**{k: v for k, v in own_batch(p).items() if k in BC_OPTIONS})
        every, keep = p["checkpoint_every"], p["keep_checkpoints"]
        path, data = train_bc_on_bags(Path(p["demos"]), p["max_demos"] or None, cfg, device, p["steps"], out_dir, every, keep, announce)
    except (FileNotFoundError, ValueError) as err:  # demonstrations, or a checkpoint to resume from, that cannot be used
        logger.error(str(err))
        raise SystemExit(2) from err
    logger.info(f"trained bc on {len(data)} picks for {p['steps']} updates: {path}")
    raise SystemExit(0)
