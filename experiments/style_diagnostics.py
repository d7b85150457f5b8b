"""Issue 19: does URSfO's style reward tell the cell's good picks from its failed ones?

A discriminator is trained as URSfO trains it (ursfo.py: LSGAN, expert pairs towards +1 and
the cell's pairs towards -1, R1 penalty on the expert pairs) on the colour-frame pairs of 5
expert episodes against the pairs of the cell's own random-pixel episodes (half of them
inside the workspace mask): what URSfO's discriminator sees early in a run, and what a
discriminator pretrained before RL would see. It then scores held-out pairs of each kind:
expert episodes it never saw, and the cell's successful and failed picks on other scenes,
under ``discard`` (the public code's rule: a failure takes the last-spawned parcel, a top
one, away) and under ``keep`` (a failure leaves the wall as it was). The style term can only
steer the learner if it rates a failed pick below a successful one. Writes
experiments/results/style_diagnostics.json.

    .venv/bin/python experiments/style_diagnostics.py [--updates 1500] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from pickcell_core.data.demos import expert_observations, expert_pairs
from pickcell_core.learning.device import cpu_model, seed_everything
from pickcell_core.learning.mask import mask_of
from pickcell_core.learning.policy import random_pixel
from pickcell_core.learning.presets import preset
from pickcell_core.learning.qmap import to_input
from pickcell_core.learning.style import style_reward
from pickcell_core.learning.ursfo import Discriminator, URSfOConfig, discriminator_step, score
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.primitives import Outcome

ROOT = Path(__file__).resolve().parents[1]
OBS_SIZE_PX, BATCH = preset("cpu")["obs_size"], 16  # the frames of --preset cpu; pairs a side per update, as its learner
EXPERT = ROOT / "bags" / f"expert_{OBS_SIZE_PX}px_20"  # the expert episodes of experiments/obs_curves.py
TRAIN_EPISODES, HELD_OUT_EPISODES = 5, 5  # expert episodes: the first 5 train D, the last 5 are held out


def cell_pairs(cell: PickingCell, seeds: range, failure: str, masked: bool, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """(s, s') of every random-pixel attempt on the scenes ``seeds``, and whether it succeeded."""
    obs, nxt, success = [], [], []
    for seed in seeds:
        frame = cell.reset(seed, "side", failure=failure)
        while not cell.done:
            mask = mask_of("workspace", frame.depth_m) if masked else None
            attempt = cell.pick(random_pixel(frame.rgb.shape[:2], rng, mask))
            obs.append(frame.rgb)
            frame = cell.frame
            nxt.append(frame.rgb)
            success.append(attempt.result.outcome == Outcome.SUCCESS)
    return {"obs": np.stack(obs), "next": np.stack(nxt), "success": np.array(success)}


def train_discriminator(expert: tuple[np.ndarray, np.ndarray], agent: dict, updates: int, rng: np.random.Generator) -> Discriminator:
    """URSfO's discriminator step, ``updates`` times, on random minibatches of each side."""
    cfg = URSfOConfig()
    disc = Discriminator(OBS_SIZE_PX)
    optim = torch.optim.Adam(disc.parameters(), lr=cfg.d_lr)
    for _ in range(updates):
        ie, ia = rng.integers(0, len(expert[0]), BATCH), rng.integers(0, len(agent["obs"]), BATCH)
        x = lambda frames: to_input(torch.as_tensor(frames))  # noqa: E731
        discriminator_step(disc, optim, cfg.gp_weight, (x(expert[0][ie]), x(expert[1][ie])), (x(agent["obs"][ia]), x(agent["next"][ia])))
    return disc.eval()


def rating(disc: Discriminator, obs: np.ndarray, nxt: np.ndarray) -> dict:
    """How D and the style term max(0, 1 - (D - 1)^2 / 4) rate a set of pairs."""
    d = np.concatenate([score(disc, obs[i : i + 256], nxt[i : i + 256]) for i in range(0, len(obs), 256)])
    style = style_reward(d)
    return {
        "pairs": len(d),
        "d_mean": round(float(d.mean()), 3),
        "style_mean": round(float(style.mean()), 3),
        "style_above_half": round(float((style > 0.5).mean()), 3),
    }


def rule_ratings(cell: PickingCell, failure: str, expert_train: tuple, expert_held: tuple, args: argparse.Namespace, rng) -> dict:
    """Under the failure rule ``failure``: D trained on the expert against the cell's random
    pairs (scenes unmasked, then masked), then its ratings of held-out pairs of each kind."""
    first, n = 10_000 * args.seed, args.scenes
    parts = [cell_pairs(cell, range(first + k * n, first + (k + 1) * n), failure, k == 1, rng) for k in (0, 1)]
    agent = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    disc = train_discriminator(expert_train, agent, args.updates, rng)
    out = {"expert_held_out": rating(disc, *expert_held), "cell_train_pairs": rating(disc, agent["obs"], agent["next"])}
    for masked in (False, True):
        held = cell_pairs(cell, range(first + (2 + masked) * n, first + (3 + masked) * n), failure, masked, rng)
        for outcome, sel in (("success", held["success"]), ("failure", ~held["success"])):
            name = f"cell_{'masked' if masked else 'unmasked'}_{outcome}"
            out[name] = rating(disc, held["obs"][sel], held["next"][sel]) if sel.any() else {"pairs": 0}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=1500, help="discriminator updates (batch 16 a side)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", type=int, default=4, help="random-pixel scenes per kind (masked or not) to train on, and to hold out")
    args = parser.parse_args()
    seed_everything(args.seed)
    rng = np.random.default_rng(args.seed)
    episodes = expert_observations(EXPERT)
    if len(episodes) < TRAIN_EPISODES + HELD_OUT_EPISODES:
        raise SystemExit(f"need {TRAIN_EPISODES + HELD_OUT_EPISODES} expert episodes under {EXPERT}, found {len(episodes)}")
    expert_train, expert_held = expert_pairs(episodes[:TRAIN_EPISODES]), expert_pairs(episodes[-HELD_OUT_EPISODES:])
    out = {"cpu": cpu_model(), "updates": args.updates, "seed": args.seed}
    cell = PickingCell(OBS_SIZE_PX)
    try:
        for failure in ("discard", "keep"):
            out[failure] = rule_ratings(cell, failure, expert_train, expert_held, args, rng)
    finally:
        cell.close()
    path = ROOT / "experiments" / "results" / "style_diagnostics.json"
    path.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
