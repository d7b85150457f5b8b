"""Settings have one source: no observation size is written out as a literal default outside
``sim/constants.py`` (DEFAULT_OBS_SIZE_PX) and ``learning/presets.py`` (the presets' sizes).

The sources are read, not run: every default and bound (``typer.Option(min=...)``) of a parameter or option named like an
observation size, every ``Param("obs_size", ...)``, ``{"obs_size": ...}``,
``.get("obs_size", ...)`` and every module-level ``*OBS_SIZE*`` assignment must take its
value from those two modules, never from an integer literal.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("packages", "experiments", "bench")
SOURCES_OF_SIZES = {"constants.py", "presets.py"}
SIZE_NAME = re.compile(r"obs_size|size_px", re.IGNORECASE)


def _int(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _named_size(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, str) and bool(SIZE_NAME.search(node.value))


def literal_sizes(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every observation size given as an integer literal in ``tree``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            args = node.args
            positional = [*args.posonlyargs, *args.args]
            pairs = list(zip(positional[len(positional) - len(args.defaults) :], args.defaults, strict=True))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None]
            found += [(d.lineno, f"default of {a.arg} in {node.name}()") for a, d in pairs if SIZE_NAME.search(a.arg) and _int(d)]
            for a in [*positional, *args.kwonlyargs]:
                calls = [n for n in ast.walk(a.annotation) if isinstance(n, ast.Call)] if a.annotation else []
                bounds = [k for call in calls for k in call.keywords]
                found += [
                    (k.value.lineno, f"{k.arg} of {a.arg} in {node.name}()") for k in bounds if SIZE_NAME.search(a.arg) and _int(k.value)
                ]
        elif isinstance(node, ast.Call) and len(node.args) >= 2 and _named_size(node.args[0]) and _int(node.args[1]):
            found.append((node.lineno, f"{ast.unparse(node.func)}({node.args[0].value!r}, {node.args[1].value})"))
        elif isinstance(node, ast.Dict):
            found += [
                (k.lineno, f"{{{k.value!r}: {v.value}}}")
                for k, v in zip(node.keys, node.values, strict=True)
                if k is not None and _named_size(k) and _int(v)
            ]
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                names, values = (
                    (target.elts, node.value.elts)
                    if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple)
                    else ([target], [node.value])
                )
                for name, value in zip(names, values, strict=False):
                    if isinstance(name, ast.Name) and SIZE_NAME.search(name.id) and "OBS" in name.id.upper() and _int(value):
                        found.append((node.lineno, f"{name.id} = {value.value}"))
    return found


def test_no_observation_size_is_a_literal_default_outside_its_sources():
    where = []
    for folder in SOURCES:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name not in SOURCES_OF_SIZES:
                where += [f"{path.relative_to(ROOT)}:{line}: {what}" for line, what in literal_sizes(ast.parse(path.read_text()))]
    assert not where, "observation sizes written out (use constants.DEFAULT_OBS_SIZE_PX or a preset):\n" + "\n".join(where)


def test_the_check_finds_each_form_of_a_literal_size():
    """The check itself: each form it looks for, written with a literal, is found."""
    source = """
def run(obs_size=160, *, size_px: int = 64, obs_size_px: Annotated[int, typer.Option(min=16)] = C.SIZE): ...
Param("obs_size", 160, "help")
defaults = {"obs_size": 160}
meta.get("obs_size", 160)
STEPS, OBS_SIZE_PX = 3000, 64
"""
    assert sorted(line for line, _ in literal_sizes(ast.parse(source))) == [2, 2, 2, 3, 4, 5, 6]
    assert literal_sizes(ast.parse("def run(obs_size=C.DEFAULT_OBS_SIZE_PX): ...\nOBS_SIZE_PX = CPU['obs_size']")) == []
