"""Issue 19: learners that use expert *observations* (BCO, URSfO) against the DQL preset,
at CPU scale, by the cell's own environment steps.

Every run trains in-process (`train_rl`, the loop of `pickcell train --in-process`) for
STEPS environment steps on training scenes 10000·seed + i, side mode (side+top where the
variant's name says), ``discard``, 64 px, width 0.25 (the scale of experiments/rl_curves.py:
where these learners fit two cores).
Every EVAL_EVERY steps it picks greedily through the fixed unseen scene (seed 1 000 000):
the curve. Its checkpoints at steps 1000, 2000 and 3000 pick greedily through SCENES unseen
scenes (seeds 1 000 000 ...): the table. The expert observations are the colour frames of
the first N bags of 20 recorded expert episodes at 64 px in the run's mode (recorded when
missing); the learners never read a pick result. Each (variant, seed) is its own process and folder
(runs/obs_curves/<variant>/seed<k>/), resumable; the result names the CPU, the run's wall
time (and its evaluations' part of it), how many runs shared the machine and their torch
threads. Writes experiments/results/obs_curves.{json,md,png}.

    .venv/bin/python experiments/obs_curves.py --variants bco_cpu dql_cpu --seeds 0 1 2 --jobs 2
    .venv/bin/python experiments/obs_curves.py --variants dql_cpu --jobs 1 --threads 2  # alone: the timed table
    .venv/bin/python experiments/obs_curves.py --report
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

from pickcell_core.learning.device import cpu_model
from pickcell_core.learning.presets import preset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rl_curves import OBS_SIZE_PX, WIDTH, ensure_expert_obs, jobs_parser, mean_se, parse_jobs, plot, run_jobs

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
RUNS = ROOT / "runs" / "obs_curves"
STEPS, EVAL_EVERY, SCENES, FAILURE = 3000, 250, 10, "discard"
CHECKPOINTS, CHECKPOINT_EVERY = (1000, 2000, 3000), 1000
BESIDE = "2-3 (1)"  # the sharing of a run of before the alone reruns (its result does not say)
GAP_S = 60.0  # rows of a run come every 10 steps (a few s); a longer silence is no training
EXPERT_EPISODES_RECORDED = 20
URSFO = {"lambda2_schedule": "v1", "lambda2_horizon_steps": int(0.9 * STEPS)}  # the paper's v1 over 90 % of the run
# variant -> (algorithm, preset, expert episodes used (0: none), options over the preset)
VARIANTS: dict[str, tuple[str, str, int, dict]] = {
    "dql_cpu": ("dql", "cpu", 0, {}),
    "ursfo_cpu": ("ursfo", "cpu", 5, URSFO),
    "ursfo_cpu_mask": ("ursfo", "cpu", 5, URSFO | {"mask": "workspace"}),
    # URSfO improved: the style term only on the cell's successful picks (style.py, experiments/style_diagnostics.py)
    "ursfo_cpu_mask_success": ("ursfo", "cpu", 5, URSFO | {"mask": "workspace", "style_on": "success"}),
    "bco_cpu": ("bco", "cpu", 5, {}),  # the inverse model learns from the cell's successful picks
    "bco_cpu_all": ("bco", "cpu", 5, {"inverse_from": "all"}),  # the paper's BCO: from every own transition
    "bco_cpu_mask": ("bco", "cpu", 5, {"mask": "workspace"}),  # acting (exploring and greedy) inside the workspace mask
    "bco_cpu_mask_1ep": ("bco", "cpu", 1, {"mask": "workspace"}),  # the best learner from fewer and more expert episodes
    "bco_cpu_mask_20ep": ("bco", "cpu", 20, {"mask": "workspace"}),
    "dql_cpu_mask": ("dql", "cpu", 0, {"mask": "workspace"}),
    # side+top mode (the paper leaves it out of RL; its expert's episodes are side+top ones)
    "bco_cpu_mask_side_top": ("bco", "cpu", 5, {"mask": "workspace", "mode": "side_top"}),
    "bco_cpu_side_top": ("bco", "cpu", 5, {"mode": "side_top"}),
}


def run_dir(variant: str, seed: int) -> Path:
    return RUNS / variant / f"seed{seed}"


def options(variant: str, seed: int) -> dict:
    """The learner's options: the preset, then the variant's own, the expert episodes, the seed."""
    _, name, episodes, own = VARIANTS[variant]
    return preset(name) | own | {"seed": seed, "max_expert_episodes": episodes}


def train_one(variant: str, seed: int, until: int = STEPS, side_by_side: int = 1) -> None:
    """Train (or resume) one run to step ``until`` (at most ``side_by_side`` runs at once on
    the machine), evaluate the checkpoints it has on the scenes, write result.json (a run stopped
    early resumes, with its replay, to STEPS later)."""
    import torch

    from pickcell_core.learning.device import seed_everything
    from pickcell_core.learning.evaluate import EVAL_FIRST_SEED, evaluate
    from pickcell_core.learning.policy import QMapPolicy
    from pickcell_core.learning.train import make_rl_learner, train_rl

    algorithm, _, episodes, _ = VARIANTS[variant]
    opts = options(variant, seed)
    obs_size, mask, mode = opts.pop("obs_size"), opts.pop("mask", "none"), opts.pop("mode", "side")
    folder = run_dir(variant, seed)
    result_path = folder / "result.json"
    result = json.loads(result_path.read_text()) if result_path.exists() else {"curve": [], "checkpoints": {}}
    result |= {"variant": variant, "seed": seed, "algorithm": algorithm, "options": opts, "mask": mask, "mode": mode}
    result |= {"steps": STEPS, "cpu": cpu_model()}
    result |= {"expert_episodes": episodes, "torch_threads": torch.get_num_threads(), "side_by_side": side_by_side}
    expert = ROOT / "bags" / f"expert_{obs_size}px_{EXPERT_EPISODES_RECORDED}{'' if mode == 'side' else '_' + mode}"
    if episodes:
        ensure_expert_obs(expert, obs_size, EXPERT_EPISODES_RECORDED, mode)
    seed_everything(seed)
    learner = make_rl_learner(algorithm, opts, obs_size, torch.device("cpu"), expert if episodes else None)

    def on_eval(step: int, ev: dict) -> None:
        result["curve"] = [p for p in result["curve"] if p[0] < step] + [[step, ev["picked"], round(ev["return_per_scene"], 4)]]
        result_path.write_text(json.dumps(result))

    folder.mkdir(parents=True, exist_ok=True)
    if learner.step < until:
        scenes = {"first_seed": 10_000 * seed, "eval_every": EVAL_EVERY, "eval_scenes": 1, "on_eval": on_eval}
        train_rl(learner, until, folder, CHECKPOINT_EVERY, mode, obs_size, **scenes, progress=False, failure=FAILURE, mask=mask)
    result["train_wall_s"] = train_wall_s(folder / "metrics.jsonl", STEPS)
    result["eval_wall_s"] = eval_wall_s(folder / "metrics.jsonl", STEPS)
    for step in CHECKPOINTS:
        path = folder / f"step_{step:08d}.safetensors"
        if str(step) not in result["checkpoints"] and path.exists():
            policy = QMapPolicy.from_checkpoint(path, torch.device("cpu"))
            ev = evaluate(policy.act, SCENES, EVAL_FIRST_SEED, mode, obs_size, failure=FAILURE, mask=mask)
            result["checkpoints"][str(step)] = {k: ev[k] for k in ("picked_per_scene", "return_per_scene", "percent_picked", "per_scene")}
            if algorithm == "bco":
                result["checkpoints"][str(step)] |= label_quality(path, expert, episodes)
            result_path.write_text(json.dumps(result))
    result_path.write_text(json.dumps(result))


def train_wall_s(metrics: Path, until: int) -> float:
    """A run's wall time to step ``until`` from its own metrics rows, over every process that
    ran it. A row whose step is below the last one's starts a resumed process, which goes on
    from the checkpoint at or below its first step: what the one before did past that
    checkpoint is not the run's. A row over GAP_S after the last one goes on from the last
    one's step: the silence (a process stopped, or none running) is not the run's either.
    The steps before each stretch's first row are counted at its own pace."""
    rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
    stretches: list[tuple[int, list[dict]]] = []  # (the step it starts from, its rows)
    for row in rows:
        last = stretches[-1][1][-1] if stretches else None
        if last is None or row["step"] < last["step"]:
            start = (row["step"] - 1) // CHECKPOINT_EVERY * CHECKPOINT_EVERY if last else 0
            stretches = [(s, [r for r in rs if r["step"] <= start]) for s, rs in stretches]
            stretches.append((start, [row]))
        elif row["time_s"] - last["time_s"] > GAP_S:
            stretches.append((last["step"], [row]))
        else:
            stretches[-1][1].append(row)
    total_s = 0.0
    for start, stretch in stretches:
        used = [r for r in stretch if r["step"] <= until]
        if len(used) > 1 and used[-1]["step"] > used[0]["step"]:
            pace_s = (used[-1]["time_s"] - used[0]["time_s"]) / (used[-1]["step"] - used[0]["step"])
            total_s += pace_s * (used[-1]["step"] - start)
    return total_s


def eval_wall_s(metrics: Path, until: int) -> float:
    """The part of a run's wall time to step ``until`` that went to its greedy episodes on the
    fixed scene (the curve): each eval row's time after the row before it (silences over GAP_S
    left out, as in train_wall_s; an evaluation a killed process repeated counts twice)."""
    rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
    gaps = (b["time_s"] - a["time_s"] for a, b in itertools.pairwise(rows) if b["kind"] == "eval" and a["step"] <= b["step"] <= until)
    return sum(gap for gap in gaps if 0 <= gap <= GAP_S)


def label_quality(path: Path, expert: Path, episodes: int) -> dict:
    """How BCO's inverse model of a checkpoint labels the expert pairs it learnt from, against
    the expert's own pick pixels (read here to judge the labels; the learner never sees them):
    the median distance, px, and the share within 2 px (on the picked face at 64 px)."""
    import numpy as np
    import torch

    from pickcell_core.data.demos import demonstrations, expert_observations, expert_pairs
    from pickcell_core.learning import checkpoint
    from pickcell_core.learning.bco import InverseModel

    tensors, meta = checkpoint.load(path)
    inverse = InverseModel(meta["inverse"]["width"], torch.device("cpu"))
    inverse.net.load_state_dict({k[8:]: v for k, v in tensors.items() if k.startswith("inverse.")})
    labels = inverse.label(*expert_pairs(expert_observations(expert, episodes)))
    truth = demonstrations(expert, episodes).pixels
    if len(truth) != len(labels):  # an episode whose last frame is missing: no pairing to judge
        return {}
    distance = np.linalg.norm(labels - truth, axis=1)
    return {"label_median_px": float(np.median(distance)), "label_within_2px": float(np.mean(distance <= 2.0))}


def wall_min(result: dict) -> str:
    """A run's train wall, min, and (after /) its evaluations' part if its result has it."""
    evaluating = f" / {result['eval_wall_s'] / 60:.1f}" if "eval_wall_s" in result else ""
    return f"{result['train_wall_s'] / 60:.1f}{evaluating}"


def first_reaching(curve: list, level: int) -> int | None:
    """The first step whose greedy episode on the fixed scene picked at least ``level``."""
    return next((step for step, picked, _ in curve if picked >= level), None)


def report() -> None:
    """Write results/obs_curves.{json,md,png}: per variant, parcels per scene on the unseen
    scenes at each checkpoint (mean over scenes per seed, then mean ± s.e. over seeds)."""
    committed = RESULTS / "obs_curves.json"
    runs: dict[str, dict[str, dict]] = json.loads(committed.read_text()) if committed.exists() else {}
    for path in sorted(RUNS.glob("*/seed*/result.json")):
        r = json.loads(path.read_text())
        if (path.parent / "metrics.jsonl").exists():
            r["train_wall_s"] = train_wall_s(path.parent / "metrics.jsonl", STEPS)
            r["eval_wall_s"] = eval_wall_s(path.parent / "metrics.jsonl", STEPS)
        runs.setdefault(r["variant"], {})[str(r["seed"])] = r
    head = " | ".join(f"at {s} steps" for s in CHECKPOINTS)
    reach_head = "first 30 / 40 on the fixed scene (steps, per seed)"
    wall_head = f"train wall to {STEPS}, min: max (per seed; in brackets after /, of it evaluating on the fixed scene)"
    rows = [f"| variant | expert episodes | seeds | {head} | {reach_head} | {wall_head} | runs side by side (at most), torch threads |"]
    rows.append("|---|---|---|" + "---|" * len(CHECKPOINTS) + "---|---|---|")
    cpus = sorted({r.get("cpu", "unknown") for v in runs.values() for r in v.values()})
    for name, (_, _, episodes, _) in VARIANTS.items():
        done = runs.get(name, {})
        cells = []
        for step in CHECKPOINTS:
            values = [r["checkpoints"][str(step)]["picked_per_scene"] for r in done.values() if str(step) in r.get("checkpoints", {})]
            per_seed = ", ".join(f"{v:.1f}" for v in values)
            cells.append(f"{mean_se(values)} ({per_seed})" if len(values) > 1 else mean_se(values))
        reach = ", ".join(" / ".join(str(first_reaching(r["curve"], n) or "—") for n in (30, 40)) for _, r in sorted(done.items()))
        timed = [r for r in done.values() if str(STEPS) in r.get("checkpoints", {})]
        wall = [r["train_wall_s"] / 60 for r in timed]
        per_seed = ", ".join(wall_min(r) for r in timed)
        wall_text = f"{max(wall):.1f} ({per_seed})" if wall else "—"
        sharing = ", ".join(sorted({f"{r['side_by_side']} ({r['torch_threads']})" if "side_by_side" in r else BESIDE for r in timed}))
        rows.append(f"| {name} | {episodes} | {len(done)} | {' | '.join(cells)} | {reach or '—'} | {wall_text} | {sharing or '—'} |")
    note = (
        f"Greedy evaluation on {SCENES} unseen scenes (seeds 1 000 000 ...), side mode (side+top: the _side_top variants), "
        f"{FAILURE}, {OBS_SIZE_PX} px: parcels picked per "
        "scene (of 42), mean over the scenes per seed, then mean ± standard error over seeds (each seed's in brackets). "
        f"Expert observations: colour frames only. CPU: {', '.join(cpus)} (two cores); how many runs shared them, and "
        f"the torch threads of each, in the last column ({BESIDE}: runs of before 2026-12-21's alone reruns, side by side). "
        "Train wall: from each run's own metrics over every process that ran it (experiments/obs_curves.py train_wall_s); "
        "of it, the greedy episodes on the fixed scene every 250 steps (eval_wall_s)."
    )
    (RESULTS / "obs_curves.md").write_text("\n".join([note, "", *rows]) + "\n")
    committed.write_text(json.dumps(runs, indent=1))
    title = f"side (and side+top), {FAILURE}, {OBS_SIZE_PX} px, width {WIDTH}: greedy every {EVAL_EVERY} steps"
    plot(runs, list(VARIANTS), RESULTS / "obs_curves.png", title, lambda r: str(STEPS) in r.get("checkpoints", {}))


def main() -> None:
    default = ["dql_cpu", "bco_cpu", "bco_cpu_all", "ursfo_cpu"]
    parser = jobs_parser(__doc__.splitlines()[0], list(VARIANTS), default, "only write the table from the runs so far")
    parser.add_argument("--until", type=int, default=STEPS, choices=CHECKPOINTS, help="train only to this step this time")
    args = parse_jobs(parser, RESULTS)
    if args.one:
        train_one(args.one[0], int(args.one[1]), args.until, args.jobs)
        return
    jobs = [(v, s) for s in args.seeds for v in args.variants]
    if not args.report and not run_jobs(Path(__file__), jobs, run_dir, args.jobs, ("--until", str(args.until)), args.threads):
        sys.exit(1)
    report()


if __name__ == "__main__":
    main()
