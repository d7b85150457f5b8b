"""bench/run_all.py (`make bench`): its comparison of figures with targets, its table, and
that every bench of bench/ is in it (so that a new bench is not left out)."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load_runner():
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "bench" / "run_all.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


run_all = _load_runner()
Target = run_all.Target


def test_every_bench_file_is_run_and_has_rows_in_the_table():
    scripts = {p.name for p in (ROOT / "bench").glob("*.py")} - {"run_all.py"}
    assert {b.script for b in run_all.BENCHES} == scripts
    names = [b.name for b in run_all.BENCHES]
    assert len(set(names)) == len(names)
    assert {t.bench for t in run_all.TARGETS} == set(names), "every bench has a row, every row a bench"
    for t in run_all.TARGETS:
        assert (t.bound is None) == (t.op in ("", "all")), t
        assert bool(t.op) == bool(t.source), f"{t}: a target names its source, a figure without one none"


@pytest.mark.parametrize(
    ("op", "bound", "value", "expected"),
    [
        ("<=", 1.2, 1.19, "met"),
        ("<=", 1.2, 1.2, "met"),
        ("<=", 1.2, 1.21, "not met"),
        (">=", 0.9, 0.9, "met"),
        (">=", 0.9, 0.899, "not met"),
        (">=", 41, 42, "met"),
        ("all", None, [True, True], "met"),
        ("all", None, [True, False], "not met"),
        ("all", None, [], "not met"),
        ("", None, 3.5, "no target"),
    ],
)
def test_verdict(op, bound, value, expected):
    assert run_all.verdict(Target("b", "f", op, bound, "here" if op else ""), value) == expected


def test_an_unknown_comparison_is_refused():
    with pytest.raises(ValueError, match="op must be one of"):
        Target("b", "f", "<", 1.0, "here")


def test_rows_on_written_json(monkeypatch):
    targets = (
        Target("a", "x.ratio", "<=", 1.2, "issue 1"),
        Target("a", "x.same", "all", None, "issue 1"),
        Target("a", "rate", ">=", 2.0, "issue 2"),
        Target("a", "bytes"),
        Target("a", "absent", "<=", 1.0, "issue 3"),
        Target("a", "text", ">=", 1.0, "issue 3"),
        Target("b", "ratio", "<=", 1.2, "issue 4"),
    )
    monkeypatch.setattr(run_all, "TARGETS", targets)
    results = {"a": {"x": {"ratio": 1.35, "same": [True, True, True]}, "rate": 2.5, "bytes": 142858, "text": "fast"}}
    got = [(r["figure"], r["value"], r["target"], r["verdict"]) for r in run_all.rows(results)]
    assert got == [
        ("x.ratio", "1.35", "<= 1.2", "not met"),
        ("x.same", "3/3 true", "all true", "met"),
        ("rate", "2.5", ">= 2", "met"),
        ("bytes", "142,858", "-", "no target"),
        ("absent", "", "<= 1", "missing"),
        ("text", "fast", ">= 1", "missing"),
        ("ratio", "", "<= 1.2", "not run"),
    ]
    text = run_all.table(run_all.rows(results), "Some CPU")
    assert text.splitlines()[0] == "CPU: Some CPU"
    line = next(x for x in text.splitlines() if "x.ratio" in x)
    assert line.split()[:6] == ["a", "x.ratio", "1.35", "<=", "1.2", "not"] and "issue 1" in line


def test_parse_json_after_a_banner_and_across_lines():
    assert run_all.parse_json('pybullet build time: today\n{"a": 1}\n') == {"a": 1}
    assert run_all.parse_json('{not json\n{\n "a": {"b": 2}\n}\n') == {"a": {"b": 2}}
    with pytest.raises(ValueError, match="no JSON"):
        run_all.parse_json("argparse: error\n")


def columns(table: str) -> dict[tuple[str, str], list[str]]:
    """A printed table's rows by (bench, figure): [value, target, verdict, source]."""
    found = {}
    for line in table.splitlines()[3:]:
        cells = re.split(r"\s{2,}", line)
        found[cells[0], cells[1]] = cells[2:]
    return found


def test_from_json_compares_saved_results_and_exits_0_when_a_target_is_not_met(tmp_path, capsys):
    (tmp_path / "graph.json").write_text(json.dumps({"ratio": 1.76, "same_picks": [True] * 5}))
    cell = {"episode_wall_s_median": 2.9, "sim_steps_per_pick": 921.0, "render_ms_per_frame": {"fast_160": 7.8}}
    cell["deprojection_ms_per_frame"] = {"vectorised_720x1280": 9.6}
    (tmp_path / "bench_cell.json").write_text(json.dumps(cell))  # as experiments/results names them
    (tmp_path / "summary.json").write_text(json.dumps({"cpu": "AMD EPYC"}))
    assert run_all.main(["--from-json", str(tmp_path), "--only", "graph", "cell"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "CPU: AMD EPYC"
    rows = columns(out)
    assert rows["graph", "ratio"][:3] == ["1.76", "<= 1.2", "not met"]
    assert rows["graph", "same_picks"][:3] == ["5/5 true", "all true", "met"]
    assert rows["cell", "episode_wall_s_median"][:3] == ["2.9", "<= 5", "met"]
    assert rows["cell", "sim_steps_per_pick"] == ["921", "-", "no target"]
    assert {bench for bench, _ in rows} == {"graph", "cell"}, "--only: the other benches' rows are left out"


def test_from_json_exits_1_when_a_figure_is_missing(tmp_path, capsys):
    (tmp_path / "graph.json").write_text(json.dumps({"ratio_renamed": 1.1, "same_picks": [True]}))
    assert run_all.main(["--from-json", str(tmp_path), "--only", "graph"]) == 1
    captured = capsys.readouterr()
    assert columns(captured.out)["graph", "ratio"][-2:] == ["missing", "issue 3 must-show 4; issue 20 must-show 8; README Node graph"]
    assert "graph ratio" in captured.err


def test_a_run_saves_each_json_and_exits_1_only_when_a_bench_fails(tmp_path, monkeypatch, capsys):
    """Two stand-in benches (one prints a banner then its JSON, one fails): each JSON and the
    summary land in --out, the table says not met, and the failure alone makes the exit 1."""
    (tmp_path / "good.py").write_text('print("pybullet build time: today")\nprint(\'{"ratio": 1.5}\')\n')
    (tmp_path / "bad.py").write_text('import sys\nsys.exit("bad: no cell")\n')
    monkeypatch.setattr(run_all, "BENCH_DIR", tmp_path)
    monkeypatch.setattr(run_all.signal, "signal", lambda *_: None)  # keep pytest's SIGTERM handling
    monkeypatch.setattr(run_all, "BENCHES", (run_all.Bench("good", "good.py"), run_all.Bench("bad", "bad.py")))
    monkeypatch.setattr(run_all, "TARGETS", (Target("good", "ratio", "<=", 1.2, "issue 1"), Target("bad", "ratio", "<=", 1.2, "issue 1")))
    out = tmp_path / "out"
    assert run_all.main(["--out", str(out), "--only", "good"]) == 0
    assert columns(capsys.readouterr().out)["good", "ratio"][:3] == ["1.5", "<= 1.2", "not met"]
    assert json.loads((out / "good.json").read_text()) == {"ratio": 1.5}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cpu"] and summary["runs"]["good"]["status"] == "ok" and summary["rows"][0]["verdict"] == "not met"
    assert run_all.main(["--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert columns(captured.out)["bad", "ratio"][-2:] == ["not run", "issue 1"]
    assert "bad: no cell" in captured.err and "failed: bad" in captured.err
