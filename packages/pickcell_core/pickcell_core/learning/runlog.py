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

    def __init__(self, out_dir: Path, keep_checkpoints: int = 0) -> None:
        self.out_dir, self.keep_checkpoints = Path(out_dir), keep_checkpoints  # 0: keep every checkpoint
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.tb = SummaryWriter(str(self.out_dir / "tensorboard"))
        self.jsonl = (self.out_dir / "metrics.jsonl").open("a")

    def log(self, step: int, kind: str, metrics: dict[str, float]) -> None:
        """One row of metrics of ``kind`` (train, episode, eval) at ``step``, with its wall time
        (Unix seconds: rates such as steps per second come from it). A row of one cell
        (``cell``: its namespace) goes to TensorBoard under <kind>/<key> and <kind>/<cell>/<key>."""
        cell = metrics.get("cell", "")
        for key, value in metrics.items():
            if isinstance(value, (int, float)) and math.isfinite(value):
                self.tb.add_scalar(f"{kind}/{key}", value, step)
                if cell:
                    self.tb.add_scalar(f"{kind}/{cell.strip('/')}/{key}", value, step)
        self.jsonl.write(json.dumps({"step": step, "kind": kind, "time_s": round(time.time(), 3), **metrics}) + "\n")
        self.jsonl.flush()

    def save(self, learner, extra: dict | None = None) -> Path:
        """Checkpoint ``learner`` (its ``state()``) as step_<N>, then delete the oldest beyond
        ``keep_checkpoints``; the .safetensors path."""
        tensors, meta = learner.state()
        path = checkpoint.save(self.out_dir / f"step_{learner.step:08d}", tensors, meta | (extra or {}))
        checkpoint.prune(self.out_dir, self.keep_checkpoints)
        return path

    def resume(self, learner) -> dict | None:
        """Load the newest readable checkpoint of this folder into ``learner``; its metadata,
        or None if the folder has none. An unreadable one (truncated, garbage) is skipped
        with a message naming it; CheckpointReadError if none of them can be read."""
        found = checkpoint.training_checkpoints(self.out_dir)
        for path in found:
            try:
                tensors, meta = checkpoint.load(path, learner.device)
                with checkpoint.restoring(path):
                    learner.load_state(tensors, meta)
            except (FileNotFoundError, checkpoint.CheckpointReadError) as err:
                print(f"skipped an unreadable checkpoint: {err}", flush=True)
                continue
            skipped = found.index(path)
            note = f" (the {skipped} newer one(s) cannot be read)" if skipped else ""
            print(f"resumed {meta['algorithm']} at step {learner.step} from {path}{note}", flush=True)
            return meta
        if found:
            raise checkpoint.CheckpointReadError(
                f"none of the {len(found)} checkpoints in {self.out_dir} can be read; move them away or train into another folder"
            )
        return None

    def close(self) -> None:
        """Flush and close the files."""
        self.tb.close()
        self.jsonl.close()
