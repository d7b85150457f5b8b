"""Training loops (no ROS): BC from demonstrations; DQL/URSfO/BCO as an ``RLRun`` fed with
transitions, here by an in-process PickingCell (the trainer node feeds it from the graph).

All resume from the newest checkpoint in the output folder (step, weights, optimiser,
random state, lambda2 through the step). The RL runs also keep their replay memory beside
the checkpoints (``replay.safetensors`` + ``.json``, its frames compressed as in memory,
rewritten with every checkpoint): a resumed run samples what it would have sampled. The
episode in progress at the interruption is started again.
Training episodes take seeds first_seed, first_seed + 1, ... (below the evaluation range).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pickcell_core.data.demos import Demonstrations, demonstrations, episode_seeds
from pickcell_core.learning import checkpoint
from pickcell_core.learning.bc import BC, BCConfig
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, evaluate
from pickcell_core.learning.mask import mask_of
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.runlog import RunLog
from pickcell_core.learning.seed_queue import SeedQueue
from pickcell_core.sim.cell import PickingCell
from pickcell_core.task import DEFAULT_FAILURE

LOG_EVERY = 10
EVAL_LOGGED = ("picked_per_scene", "return_per_scene", "percent_picked")  # of each greedy evaluation during a run
REPLAY_NAME = "replay"  # <out_dir>/replay.safetensors + .json: the replay memory of the newest checkpoint


def train_bc(
    learner: BC,
    demos: Demonstrations,
    steps: int,
    out_dir: Path,
    checkpoint_every: int,
    seeds_used: list[int],
    progress: bool = True,
    on_checkpoint: Callable[[Path], None] | None = None,
    keep_checkpoints: int = 0,
) -> Path:
    """Train until ``learner.step == steps``; the last checkpoint's path (each one also
    goes to ``on_checkpoint``; only the ``keep_checkpoints`` newest stay, 0: all)."""
    log = RunLog(out_dir, keep_checkpoints)
    log.resume(learner)
    extra = {"obs_size": int(demos.obs.shape[1]), "seeds_used": sorted(set(seeds_used)), "demo_episodes": demos.episodes}
    path = None
    try:
        with tqdm(total=steps, initial=learner.step, unit="update", desc="bc", disable=not progress) as bar:
            while learner.step < steps:
                metrics = learner.learn(demos)
                if learner.step % LOG_EVERY == 0:
                    log.log(learner.step, "train", metrics)
                    bar.set_postfix(loss=f"{metrics['loss']:.3f}")
                if learner.step % checkpoint_every == 0 or learner.step == steps:
                    path = log.save(learner, extra)
                    if on_checkpoint:
                        on_checkpoint(path)
                bar.update()
    finally:
        log.close()
    return path if path is not None else checkpoint.newest(Path(out_dir))


def train_bc_on_bags(
    demos_dir: Path,
    max_demos: int | None,
    config: BCConfig,
    device,
    steps: int,
    out_dir: Path,
    checkpoint_every: int,
    keep_checkpoints: int = 0,
    on_checkpoint: Callable[[Path], None] | None = None,
) -> tuple[Path, Demonstrations]:
    """BC on the first ``max_demos`` (None: all) episode bags in ``demos_dir``, as `pickcell train
    bc --in-process` and the trainer node run it: the last checkpoint and the demonstrations.
    FileNotFoundError / ValueError for demonstrations, or a checkpoint to resume from, that cannot be used."""
    data = demonstrations(demos_dir, max_demos)
    seeds = episode_seeds(demos_dir, max_demos)
    learner, keep = BC(config, device), keep_checkpoints
    return train_bc(learner, data, steps, out_dir, checkpoint_every, seeds, on_checkpoint=on_checkpoint, keep_checkpoints=keep), data


def make_rl_learner(algorithm: str, options: dict, obs_size: int, device, expert_obs: Path | None = None):
    """A DQL (dql), URSfO (ursfo) or BCO (bco) learner from config ``options`` (DQLConfig /
    URSfOConfig / BCOConfig fields; others are ignored); ursfo and bco learn from the expert
    pairs of the bags in ``expert_obs`` (their colour frames only)."""
    from dataclasses import fields

    from pickcell_core.data.demos import expert_observations, expert_pairs
    from pickcell_core.learning.bco import BCO, BCOConfig
    from pickcell_core.learning.dql import DQL, DQLConfig
    from pickcell_core.learning.ursfo import URSfO, URSfOConfig

    configs = {"dql": DQLConfig, "ursfo": URSfOConfig, "bco": BCOConfig}
    if algorithm not in configs:
        raise ValueError(f"algorithm must be one of {', '.join(configs)}, got {algorithm!r}")
    cls = configs[algorithm]
    cfg = cls(**{f.name: options[f.name] for f in fields(cls) if f.name in options})
    if algorithm == "dql":
        if expert_obs is not None:
            raise ValueError("expert observations are for ursfo and bco; dql learns from the task reward only")
        return DQL(cfg, device)
    if expert_obs is None:
        raise ValueError(f"{algorithm} needs expert observations: a folder of expert episode bags")
    obs, nxt = expert_pairs(expert_observations(expert_obs, options.get("max_expert_episodes") or None))
    if obs.shape[1] != obs_size:
        raise ValueError(f"expert frames are {obs.shape[1]} px, training runs at {obs_size} px")
    learner = URSfO(cfg, obs_size, device) if algorithm == "ursfo" else BCO(cfg, device)
    learner.set_expert(obs, nxt)
    return learner


class EpisodeStats:
    """One episode's diagnostics: return, outcome mix, misses followed by the same pixel."""

    def __init__(self) -> None:
        self.ret, self.outcomes, self.after_miss, self.same_after_miss = 0.0, Counter(), 0, 0
        self.last: tuple[tuple[int, int], str] | None = None  # (pixel, outcome) of the last step

    def add(self, pixel: tuple[int, int], reward: float, outcome: str) -> None:
        self.ret += reward
        self.outcomes[outcome] += 1
        if self.last is not None and self.last[1] != "success":
            self.after_miss += 1
            self.same_after_miss += tuple(pixel) == self.last[0]
        self.last = (tuple(pixel), outcome)

    def metrics(self) -> dict[str, float]:
        attempts = max(1, sum(self.outcomes.values()))
        mix = {f"share_{o}": n / attempts for o, n in sorted(self.outcomes.items())}
        return {"return": self.ret, "attempts": attempts, "same_pixel_after_miss": self.same_after_miss / max(1, self.after_miss)} | mix


class RLRun:
    """What each transition does to a DQL/URSfO/BCO run, wherever the transitions come from
    (an in-process cell here, the cells of the node graph in the trainer node): into the
    replay, an update when one is due, metrics, a checkpoint every ``checkpoint_every`` steps.
    Resumes from the newest readable checkpoint in ``out_dir``, with the replay memory saved
    with it (``REPLAY_NAME``; a replay of another step is left and the memory starts empty).
    Only the ``keep_checkpoints`` newest checkpoints stay (0: all). Each checkpoint carries
    ``train_wall_s``: the run's wall time up to it, over every process that ran it (a killed
    process's time past its last checkpoint is not counted: the resumed run does that work again)."""

    def __init__(
        self, learner, out_dir: Path, checkpoint_every: int, obs_size: int, meta: Callable[[], dict], keep_checkpoints: int = 0
    ) -> None:
        self.learner, self.checkpoint_every, self.meta = learner, checkpoint_every, meta
        self.log = RunLog(out_dir, keep_checkpoints)
        resumed = self.log.resume(learner) or {}
        self.episodes = int(resumed.get("episodes", 0))  # episodes finished, over every cell
        self.wall_before_s, self.started_s = float(resumed.get("train_wall_s", 0.0)), time.monotonic()
        self.replay = ReplayBuffer(learner.cfg.replay_size, (obs_size, obs_size, 3), seed=learner.cfg.seed + self.episodes)
        if resumed:
            self._load_replay()
        self.warm_up = max(learner.cfg.batch_size, learner.cfg.seed_steps)
        self.stats: dict[int, EpisodeStats] = {}  # stream -> its episode so far
        self.last_checkpoint: Path | None = None

    def start_episode(self, frame: np.ndarray, stream: int = 0) -> None:
        """The first observation of an episode of ``stream`` (a cell)."""
        self.replay.start_episode(frame, stream)
        self.stats[stream] = EpisodeStats()

    def step(
        self,
        pixel: tuple[int, int],
        reward: float,
        next_frame: np.ndarray,
        terminated: bool,
        truncated: bool,
        outcome: str,
        stream: int = 0,
    ) -> Path | None:
        """One environment step (``outcome``: how the attempt ended, an Outcome value):
        replay, update if due, checkpoint if due (its path)."""
        learner = self.learner
        learner.step += 1
        self.replay.add(pixel, reward, next_frame, terminated, truncated, stream)
        self.stats.setdefault(stream, EpisodeStats()).add(pixel, reward, outcome)
        if learner.update_due() and len(self.replay) >= self.warm_up:
            start_s = time.perf_counter()
            metrics = learner.learn(self.replay)
            if learner.step % LOG_EVERY == 0:
                timing = {"update_s": time.perf_counter() - start_s}  # wall time of this update (where the time goes)
                self.log.log(learner.step, "train", metrics | {"epsilon": learner.epsilon(), "temperature": learner.temperature()} | timing)
        return self.save() if learner.step % self.checkpoint_every == 0 else None

    def end_episode(self, picked: int, seed: int, stream: int = 0, cell: str = "") -> None:
        """Log a finished training episode with its diagnostics (and the name of its cell,
        e.g. /host/cell_0, if given: TensorBoard gets a curve per cell too)."""
        stats = self.stats.pop(stream, EpisodeStats())
        named = {"cell": cell} if cell else {}
        self.log.log(self.learner.step, "episode", {"picked": picked, "seed": seed} | stats.metrics() | named)
        self.episodes += 1

    def save(self) -> Path:
        """Checkpoint now (learner state + ``meta()``), then the replay memory beside it."""
        wall_s = self.wall_before_s + time.monotonic() - self.started_s
        self.last_checkpoint = self.log.save(self.learner, self.meta() | {"episodes": self.episodes, "train_wall_s": wall_s})
        tensors, meta = self.replay.state()
        checkpoint.save(self.log.out_dir / REPLAY_NAME, tensors, meta | {"algorithm": "replay", "step": self.learner.step})
        return self.last_checkpoint

    def _load_replay(self) -> None:
        """The replay memory of the resumed step, if it was saved (else it starts empty, said)."""
        path = self.log.out_dir / f"{REPLAY_NAME}{checkpoint.SUFFIX}"
        try:
            tensors, meta = checkpoint.load(path)
            if meta["step"] != self.learner.step:
                raise ValueError(f"it is of step {meta['step']}, the checkpoint of step {self.learner.step}")
            self.replay.load_state(tensors, meta)
        except (FileNotFoundError, ValueError, KeyError) as err:
            print(f"the replay memory starts empty: {path} cannot be used ({str(err)[:200]})", flush=True)
            return
        print(f"resumed the replay memory: {len(self.replay)} transitions", flush=True)

    def close(self) -> Path | None:
        """Checkpoint the final step if it is not yet; close the logs; the last checkpoint."""
        newest = checkpoint.newest(self.log.out_dir)
        if newest is None or newest.stem != f"step_{self.learner.step:08d}":
            self.save()
        self.log.close()
        return self.last_checkpoint or newest


def train_rl(
    learner,
    steps: int,
    out_dir: Path,
    checkpoint_every: int,
    mode: str,
    obs_size: int,
    first_seed: int = 0,
    eval_every: int = 0,
    eval_scenes: int = 1,
    on_eval: Callable[[int, dict], None] | None = None,
    progress: bool = True,
    failure: str = DEFAULT_FAILURE,
    keep_checkpoints: int = 0,
    mask: str = "none",
) -> Path:
    """An RL learner (``learner``: DQL, URSfO or BCO) for ``steps`` environment steps on an
    in-process cell under the failure rule ``failure``; evaluates greedily on ``eval_scenes``
    fixed unseen scenes every ``eval_every`` steps. ``mask`` workspace: every pick, exploring
    or greedy, lies where the frame's depth says the workspace is (learning/mask.py)."""
    mask_of(mask, np.zeros((obs_size, obs_size), np.float32))  # a bad name fails before the cell starts
    cell = PickingCell(obs_size)

    def meta() -> dict:
        return {"obs_size": obs_size, "mode": mode, "failure": failure, "mask": mask, "seeds_used": seeds.used()}

    run = RLRun(learner, out_dir, checkpoint_every, obs_size, meta, keep_checkpoints)
    seeds = SeedQueue(first_seed, run.episodes)

    def start_episode() -> None:
        cell.reset(seeds.next(), mode, failure=failure)
        run.start_episode(cell.frame.rgb)

    try:
        start_episode()
        with tqdm(total=steps, initial=learner.step, unit="step", desc=learner.algorithm, disable=not progress) as bar:
            while learner.step < steps:
                attempt = cell.pick(learner.act(cell.frame.rgb, mask=mask_of(mask, cell.frame.depth_m)))
                run.step(attempt.pixel, attempt.reward, cell.frame.rgb, cell.terminated, cell.truncated, attempt.result.outcome.value)
                if cell.done:
                    run.end_episode(cell.episode.picked, seeds.last)
                    bar.set_postfix(picked=cell.episode.picked)
                    start_episode()
                if eval_every and learner.step % eval_every == 0:
                    result = evaluate(learner.policy.act, eval_scenes, EVAL_FIRST_SEED, mode, obs_size, failure=failure, mask=mask)
                    run.log.log(learner.step, "eval", {key: result[key] for key in EVAL_LOGGED})
                    if on_eval:
                        on_eval(learner.step, result)
                bar.update()
    finally:
        cell.close()
        path = run.close()
    return path
