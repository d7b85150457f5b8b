"""Every bench of bench/, each figure against its target; one table (what `make bench` runs).

Each bench runs as a subprocess with the arguments below; the JSON it prints is written to
runs/bench/<date-time>/<name>.json (with summary.json: the CPU, the commands, their wall
times, the table), and one table compares the figures with TARGETS: bench, figure, value,
target, met / not met / no target, and where the target comes from; the CPU is named above
it (torch and PyBullet run 2-3.5x apart between x86-64 CPUs). Exit 0 when every bench ran,
whether its targets are met or not (the table reports); 1 when a bench failed (a non-zero
exit, a timeout, no JSON) or its JSON lacks a figure of the table.

The whole run takes about 35-40 min on this project's 2-core AMD EPYC (an estimate from
each bench's figures there, not a measured whole run), longest last:

- cell (≈ 1 min): bench_cell.py as `make bench` ran it before: 5 expert episodes, one core.
- expert_scores (≈ 3 min): --seeds 10, the 10 seeds of issue 2's target, both modes.
- graph (≈ 2 min): bench_graph.py --episodes 5, as issues 3 and 20 measured the ratio.
- graph_loaded (≈ 3.5 min): the same beside one busy-loop process per core, the second run
  that issue 20's must-show 8 asks for.
- hops, hops_loaded (≈ 1 min each): bench_hops.py, where a graph pick's time goes (no
  targets: render, choice, the serial start of the next goal, the pick), alone and loaded.
- learning (≈ 5.5 min): bench_learning.py's defaults: the replay target is at 2x10^5
  transitions, and the updates at width 1.0 are the figures issue 19 quotes.
- update (≈ 2 min): bench_update.py --rounds 3 --steps 2 (its default 12 x 5 takes ≈ 15 min
  here): its figures have no target, they say where an update's time goes.
- training (≈ 9 min): bench_training.py --steps 250 --rounds 2 --kinds in_process graph_2:
  two interleaved rounds for a median; graph_1 has no target and is left out; 250 steps
  (default 400) still leave 130 measured steps after step 120, ≈ 2.2 min a run.
- remote (≈ 13 min; root only, else skipped with the reason): bench_remote.py --steps 250
  --rounds 2: its three kinds, two interleaved rounds, as training.

    .venv/bin/python bench/run_all.py [--only NAME ...] [--bench-args NAME=ARGS ...] [--from-json DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import netns

BENCH_DIR = Path(__file__).resolve().parent
ROOT = BENCH_DIR.parent

TIMEOUT_S = 1800  # one bench; the longest takes ≈ 13 min on 2 cores
GB = 1e9


@dataclass(frozen=True)
class Bench:
    """One run of a bench script: its name in the table, the script and its arguments."""

    name: str
    script: str
    args: tuple[str, ...] = ()
    busy_loops: bool = False  # one busy-loop process per core beside it
    needs_netns: bool = False  # two network namespaces (root): skipped with the reason without


BENCHES = (
    Bench("cell", "bench_cell.py", ("--episodes", "5")),
    Bench("expert_scores", "expert_scores.py", ("--seeds", "10")),
    Bench("graph", "bench_graph.py", ("--episodes", "5")),
    Bench("graph_loaded", "bench_graph.py", ("--episodes", "5"), busy_loops=True),
    Bench("hops", "bench_hops.py"),
    Bench("hops_loaded", "bench_hops.py", busy_loops=True),
    Bench("learning", "bench_learning.py"),
    Bench("update", "bench_update.py", ("--rounds", "3", "--steps", "2")),
    Bench("training", "bench_training.py", ("--steps", "250", "--rounds", "2", "--kinds", "in_process", "graph_2")),
    Bench("remote", "bench_remote.py", ("--steps", "250", "--rounds", "2"), needs_netns=True),
)


OPS = ("", "<=", ">=", "all")


@dataclass(frozen=True)
class Target:
    """A figure of a bench's JSON (a dotted path) and its target: ``op`` is "<=", ">=",
    "all" (a list, every item true) or "" (no target)."""

    bench: str
    figure: str
    op: str = ""
    bound: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if self.op not in OPS:
            raise ValueError(f"{self.bench} {self.figure}: op must be one of {OPS}, got {self.op!r}")


TARGETS = (
    Target("cell", "episode_wall_s_median", "<=", 5.0, "issue 2 must-show 3 (one core); README Speed"),
    Target("cell", "sim_steps_per_pick"),
    Target("cell", "render_ms_per_frame.fast_160"),
    Target("cell", "deprojection_ms_per_frame.vectorised_720x1280"),
    Target("expert_scores", "side.mean_picked", ">=", 41, "issue 2 must-show 2"),
    Target("expert_scores", "side_top.mean_picked", ">=", 40, "issue 2 must-show 2"),
    Target("graph", "ratio", "<=", 1.2, "issue 3 must-show 4; issue 20 must-show 8; README Node graph"),
    Target("graph", "same_picks", "all", None, "issue 3 must-show 1; README Node graph"),
    Target("graph_loaded", "ratio", "<=", 1.2, "issue 20 must-show 8 (a busy loop per core)"),
    Target("graph_loaded", "same_picks", "all", None, "issue 3 must-show 1"),
    *(Target(name, hop) for name in ("hops", "hops_loaded") for hop in ("render", "choose", "late", "start", "pick")),
    Target("learning", "replay.nbytes", "<=", 2 * GB, "issue 4 (2e5 transitions in <= 2 GB)"),
    Target("learning", "replay.rss_growth_bytes", "<=", 2 * GB, "issue 4 (measured)"),
    Target("learning", "updates_per_s.64x64.batched"),
    Target("learning", "updates_per_s.160x160.batched"),
    Target("learning", "inference_ms_per_frame_160"),
    Target("update", "ms_per_update.bco_inverse.base"),
    Target("update", "ms_per_update.bco_policy.base"),
    Target("update", "ms_per_update.bco_relabel.base"),
    Target("update", "ms_per_update.dql_update.base"),
    Target("update", "inverse_step_conv_share"),
    Target("training", "ratio_to_in_process.graph_2", ">=", 1.0, "issue 9 must-show 4 (ended blocked on it)"),
    Target(
        "training",
        "steps_per_s_median.in_process",
        ">=",
        3000 / (30 * 60),
        "issue 19: 3000 steps <= 30 min (as a rate: start-up, evaluation not counted)",
    ),
    Target("remote", "ratio_to_local.remote", ">=", 0.9, "issue 11"),
    Target("remote", "ratio_to_local.remote_png", ">=", 0.9, "issue 11"),
    Target("remote", "bytes_per_step.remote"),
)

# verdicts; MISSING: the bench ran, but its JSON has no such figure or one that cannot be compared
MET, NOT_MET, NO_TARGET, NOT_RUN, MISSING = "met", "not met", "no target", "not run", "missing"


def figure(result: dict, path: str) -> object:
    """The value at a dotted ``path`` of a bench's JSON; KeyError if there is none."""
    value: object = result
    for key in path.split("."):
        if not isinstance(value, dict) or key not in value:
            raise KeyError(path)
        value = value[key]
    return value


def verdict(target: Target, value: object) -> str:
    """met / not met / no target for ``value`` of ``target``'s figure."""
    if not target.op:
        return NO_TARGET
    if target.op == "all":
        if not isinstance(value, list):
            raise TypeError(f"{target.figure} is not a list")
        ok = bool(value) and all(v is True for v in value)
    else:  # a TypeError for a value that is not a number
        ok = value <= target.bound if target.op == "<=" else value >= target.bound
    return MET if ok else NOT_MET


def fmt(value: object) -> str:
    """A figure as the table shows it."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return f"{sum(v is True for v in value)}/{len(value)} true"
    if isinstance(value, int) and abs(value) >= 10_000:
        return f"{value:,}"
    if isinstance(value, float):
        return f"{value:,.0f}" if abs(value) >= 10_000 else f"{value:.4g}"
    return str(value)


def target_text(target: Target) -> str:
    """A target as the table shows it."""
    if not target.op:
        return "-"
    if target.op == "all":
        return "all true"
    return f"{target.op} {fmt(target.bound)}"


def rows(results: dict[str, dict]) -> list[dict]:
    """One row per target: bench, figure, value, target, verdict, source."""
    out = []
    for t in TARGETS:
        row = {"bench": t.bench, "figure": t.figure, "value": "", "target": target_text(t), "verdict": NOT_RUN, "source": t.source}
        if t.bench in results:
            try:
                value = figure(results[t.bench], t.figure)
                row["value"] = fmt(value)
                row["verdict"] = verdict(t, value)
            except (KeyError, TypeError):
                row["verdict"] = MISSING
        out.append(row)
    return out


def table(table_rows: list[dict], cpu: str) -> str:
    """The rows as aligned text, the CPU named above them."""
    columns = ("bench", "figure", "value", "target", "verdict", "source")
    widths = {c: max(len(c), *(len(r[c]) for r in table_rows)) for c in columns}
    lines = [f"CPU: {cpu}", "  ".join(c.ljust(widths[c]) for c in columns).rstrip()]
    lines.append("  ".join("-" * widths[c] for c in columns))
    lines += ["  ".join(r[c].ljust(widths[c]) for c in columns).rstrip() for r in table_rows]
    return "\n".join(lines)


def parse_json(stdout: str) -> dict:
    """The JSON object a bench printed (PyBullet may print its banner before it)."""
    lines = stdout.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("{"):
            with contextlib.suppress(json.JSONDecodeError):
                return json.JSONDecoder().raw_decode("\n".join(lines[i:]))[0]
    raise ValueError("the bench printed no JSON object")


# spins until its parent (this process) is gone, so that none is left behind if this one is killed
BUSY_LOOP = """
import os
parent = os.getppid()
while os.getppid() == parent:
    for _ in range(100_000):
        pass
"""


@contextlib.contextmanager
def busy_loops(count: int) -> Iterator[None]:
    """``count`` processes that each keep a core busy while the block runs."""
    procs = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(count)]
    try:
        yield
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait()


def stop(proc: subprocess.Popen) -> tuple[str, str]:
    """SIGTERM to a bench's process group (the bench and the nodes it started), SIGKILL 30 s
    later; what it had printed."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        return proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        return proc.communicate()


def run_bench(bench: Bench, args: tuple[str, ...], log: Path) -> dict:
    """Run ``bench`` with ``args``, its output kept in ``log``; its JSON. RuntimeError if it fails."""
    cmd = [sys.executable, str(BENCH_DIR / bench.script), *args]
    with busy_loops(len(os.sched_getaffinity(0)) if bench.busy_loops else 0):
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            stdout, stderr = proc.communicate(timeout=TIMEOUT_S)
            error = f"exit {proc.returncode}" if proc.returncode else ""
        except subprocess.TimeoutExpired:
            stdout, stderr = stop(proc)
            error = f"timed out after {TIMEOUT_S} s"
        except BaseException:  # Ctrl-C, or SIGTERM (main makes it a SystemExit): the bench ends too
            stop(proc)
            raise
    log.write_text(f"$ {shlex.join(cmd)}\n--- stdout\n{stdout}\n--- stderr\n{stderr}")
    if error:
        raise RuntimeError(error + ":\n" + "\n".join(stderr.splitlines()[-15:]))
    try:
        return parse_json(stdout)
    except ValueError as no_json:
        raise RuntimeError(str(no_json)) from None


def load_results(folder: Path, names: list[str]) -> tuple[dict[str, dict], str]:
    """Saved results in ``folder`` (<name>.json, or bench_<name>.json as in experiments/results)
    and the CPU its summary.json names."""
    results = {}
    for name in names:
        found = [p for p in (folder / f"{name}.json", folder / f"bench_{name}.json") if p.exists()]
        if found:
            results[name] = json.loads(found[0].read_text())
    summary = folder / "summary.json"
    cpu = json.loads(summary.read_text())["cpu"] if summary.exists() else f"not recorded ({folder} has no summary.json)"
    return results, cpu


def bench_args(specs: list[str], parser: argparse.ArgumentParser) -> dict[str, tuple[str, ...]]:
    """``NAME=ARGS`` options: the arguments that replace a bench's own."""
    names = {b.name for b in BENCHES}
    out = {}
    for spec in specs:
        name, sep, text = spec.partition("=")
        if not sep or name not in names:
            parser.error(f"--bench-args takes NAME=ARGS with NAME one of {sorted(names)}, got {spec!r}")
        out[name] = tuple(shlex.split(text))
    return out


def run(benches: list[Bench], overrides: dict[str, tuple[str, ...]], out: Path) -> tuple[dict[str, dict], dict[str, dict]]:
    """Run ``benches`` one after the other, each JSON saved in ``out``; (results, how each run went)."""
    results, runs = {}, {}
    for bench in benches:
        args = overrides.get(bench.name, bench.args)
        record: dict = {"script": bench.script, "args": list(args), "busy_loops": bench.busy_loops}
        reason = netns.unavailable() if bench.needs_netns else ""
        if reason:
            print(f"[bench] {bench.name}: skipped: {reason}", file=sys.stderr)
            runs[bench.name] = record | {"status": "skipped", "reason": reason}
            continue
        print(f"[bench] {bench.name}: {bench.script} {shlex.join(args)}", file=sys.stderr, flush=True)
        start_s = time.monotonic()
        try:
            results[bench.name] = run_bench(bench, args, out / f"{bench.name}.log")
        except RuntimeError as error:
            print(f"[bench] {bench.name} failed: {error}", file=sys.stderr)
            record |= {"status": "failed", "error": str(error)}
        else:
            (out / f"{bench.name}.json").write_text(json.dumps(results[bench.name], indent=1) + "\n")
            record["status"] = "ok"
        record["wall_s"] = round(time.monotonic() - start_s, 1)
        print(f"[bench] {bench.name}: {record['status']} in {record['wall_s']} s", file=sys.stderr, flush=True)
        runs[bench.name] = record
    return results, runs


def report(runs: dict[str, dict], table_rows: list[dict]) -> int:
    """Say which benches failed or were skipped and which figures are missing; the exit status."""
    failed = [name for name, r in runs.items() if r["status"] == "failed"]
    skipped = [f"{name} ({r['reason']})" for name, r in runs.items() if r["status"] == "skipped"]
    missing = [f"{r['bench']} {r['figure']}" for r in table_rows if r["verdict"] == MISSING]
    for what, items in (("failed", failed), ("skipped", skipped), ("figures missing from their bench's JSON", missing)):
        if items:
            print(f"[bench] {what}: {', '.join(items)}", file=sys.stderr)
    return 1 if failed or missing else 0


def main(argv: list[str] | None = None) -> int:
    names = [b.name for b in BENCHES]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=names, metavar="NAME", help=f"run these only, of {names}")
    parser.add_argument("--bench-args", action="append", default=[], metavar="NAME=ARGS", help="replace a bench's arguments")
    parser.add_argument("--from-json", type=Path, metavar="DIR", help="compare the results saved in DIR; run nothing")
    parser.add_argument("--out", type=Path, help="where the results go (default runs/bench/<date-time>)")
    args = parser.parse_args(argv)
    benches = [b for b in BENCHES if not args.only or b.name in args.only]
    selected = {b.name for b in benches}
    if args.from_json:
        if not args.from_json.is_dir():
            parser.error(f"--from-json: {args.from_json} is not a folder")
        results, cpu = load_results(args.from_json, sorted(selected))
        table_rows = [r for r in rows(results) if r["bench"] in selected]
        print(table(table_rows, cpu))
        return report({}, table_rows)

    from pickcell_core.learning.device import cpu_model  # imports torch, which comparing alone does not need

    overrides = bench_args(args.bench_args, parser)
    signal.signal(signal.SIGTERM, lambda signum, _frame: sys.exit(128 + signum))
    out = args.out or ROOT / "runs" / "bench" / datetime.now().strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    summary = {"cpu": cpu_model(), "started": datetime.now().isoformat(timespec="seconds"), "argv": sys.argv}
    results, summary["runs"] = run(benches, overrides, out)
    summary["rows"] = [r for r in rows(results) if r["bench"] in selected]
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(table(summary["rows"], summary["cpu"]))
    print(f"[bench] results in {out}", file=sys.stderr)
    return report(summary["runs"], summary["rows"])


if __name__ == "__main__":
    sys.exit(main())
