"""Where a training run writes: TensorBoard events, a JSONL metrics file, checkpoints."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from torch.utils.tensorboard import SummaryWriter

from pickcell_core.learning import checkpoint


class RunLog:
    """One run's folder: ``metrics.jsonl``, ``tensorboard/``, ``step_<N>.safetensors`` (+ .json)."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.tb = SummaryWriter(str(self.out_dir / "tensorboard"))
        self.jsonl = (self.out_dir / "metrics.jsonl").open("a")

    def log(self, step: int, kind: str, metrics: dict[str, float]) -> None:
        """One row of metrics of ``kind`` (train, episode, eval) at ``step``, with its wall time
        (Unix seconds: rates such as steps per second come from it)."""
        for key, value in metrics.items():
            if isinstance(value, (int, float)) and math.isfinite(value):
                self.tb.add_scalar(f"{kind}/{key}", value, step)
        self.jsonl.write(json.dumps({"step": step, "kind": kind, "time_s": round(time.time(), 3), **metrics}) + "\n")
        self.jsonl.flush()

    def save(self, learner, extra: dict | None = None) -> Path:
        """Checkpoint ``learner`` (its ``state()``) as step_<N>; the .safetensors path."""
        tensors, meta = learner.state()
        return checkpoint.save(self.out_dir / f"step_{learner.step:08d}", tensors, meta | (extra or {}))

    def resume(self, learner) -> dict | None:
        """Load the newest checkpoint of this folder into ``learner``; its metadata, or None."""
        path = checkpoint.newest(self.out_dir)
        if path is None:
            return None
        tensors, meta = checkpoint.load(path, learner.device)
        learner.load_state(tensors, meta)
        print(f"resumed {meta['algorithm']} at step {learner.step} from {path}", flush=True)
        return meta

    def close(self) -> None:
        """Flush and close the files."""
        self.tb.close()
        self.jsonl.close()
