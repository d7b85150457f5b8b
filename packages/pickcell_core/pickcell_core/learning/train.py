"""In-process training loops (no ROS): BC from demonstrations, DQL/URSfO on a PickingCell.

Both resume from the newest checkpoint in the output folder (step, weights, optimiser,
random state, lambda2 through the step). The replay memory is not persisted: after a
resume it refills, and updates wait until it holds ``seed_steps`` transitions again.
Training episodes take seeds first_seed, first_seed + 1, ... (below the evaluation range).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from pickcell_core.data.demos import Demonstrations
from pickcell_core.learning import checkpoint
from pickcell_core.learning.bc import BC
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, evaluate
from pickcell_core.learning.replay import ReplayBuffer
from pickcell_core.learning.runlog import RunLog
from pickcell_core.sim.cell import PickingCell

LOG_EVERY = 10


def train_bc(
    learner: BC, demos: Demonstrations, steps: int, out_dir: Path, checkpoint_every: int, seeds_used: list[int], progress: bool = True
) -> Path:
    """Train until ``learner.step == steps``; the last checkpoint's path."""
    log = RunLog(out_dir)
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
                bar.update()
    finally:
        log.close()
    return path if path is not None else checkpoint.newest(Path(out_dir))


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
) -> Path:
    """DQL or URSfO (``learner``: DoubleDQN or URSfO) for ``steps`` environment steps;
    evaluates greedily on ``eval_scenes`` fixed unseen scenes every ``eval_every`` steps."""
    log = RunLog(out_dir)
    meta = log.resume(learner) or {}
    episode = int(meta.get("episodes", 0))
    replay = ReplayBuffer(learner.cfg.replay_size, (obs_size, obs_size, 3), seed=learner.cfg.seed + episode)
    cell = PickingCell(obs_size)
    warm_up = max(learner.cfg.batch_size, learner.cfg.seed_steps)
    path = None

    def extra() -> dict:
        return {"obs_size": obs_size, "mode": mode, "episodes": episode, "seeds_used": list(range(first_seed, first_seed + episode + 1))}

    def start_episode() -> None:
        cell.reset(first_seed + episode, mode)
        replay.start_episode(cell.frame.rgb)

    try:
        start_episode()
        episode_return = 0.0
        with tqdm(total=steps, initial=learner.step, unit="step", desc=learner.algorithm, disable=not progress) as bar:
            while learner.step < steps:
                attempt = cell.pick(learner.act(cell.frame.rgb))
                learner.step += 1
                replay.add(attempt.pixel, attempt.reward, cell.frame.rgb, cell.done)
                episode_return += attempt.reward
                if learner.update_due() and len(replay) >= warm_up:
                    metrics = learner.learn(replay)
                    if learner.step % LOG_EVERY == 0:
                        log.log(learner.step, "train", metrics | {"epsilon": learner.epsilon()})
                if cell.done:
                    log.log(
                        learner.step, "episode", {"picked": cell.episode.picked, "return": episode_return, "seed": first_seed + episode}
                    )
                    bar.set_postfix(picked=cell.episode.picked, eps=f"{learner.epsilon():.2f}")
                    episode, episode_return = episode + 1, 0.0
                    start_episode()
                if eval_every and learner.step % eval_every == 0:
                    result = evaluate(lambda obs: learner.policy.act(obs), eval_scenes, EVAL_FIRST_SEED, mode, obs_size)
                    log.log(
                        learner.step,
                        "eval",
                        {"picked_per_scene": result["picked"] / eval_scenes, "percent_picked": result["percent_picked"]},
                    )
                    if on_eval:
                        on_eval(learner.step, result)
                if learner.step % checkpoint_every == 0 or learner.step == steps:
                    path = log.save(learner, extra())
                bar.update()
    finally:
        cell.close()
        log.close()
    return path if path is not None else checkpoint.newest(Path(out_dir))
