"""The package's layers, enforced: each layer imports only the layers below it, no module imports itself back
through others (a cycle), torch is imported by the trainer alone and libsumo by the SUMO plugin alone, and an
import inside a function says why it is not at the top.

Every ``import`` statement counts, at the top of a module or inside a function. The rule is checked on the
source (``ast``), so it holds whatever a test run happens to import. ``test_checker_*`` show the checker
catches each kind of violation on a small package written for it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sumo_rlcf"

LAYERS = {"core": 0, "util": 0, "model": 1, "eval": 2, "training": 3, "sumo": 4, "sweep": 5, "": 6}
"""Rank of each subpackage; ``""``: the package's top-level modules, the commands (``python -m sumo_rlcf.X``).
A module may import a module of lower rank, or one of its own subpackage; ``core`` and ``util`` are both the
ground floor and import nothing of each other."""

ROOT_RANK = LAYERS["model"]
"""``sumo_rlcf`` itself re-exports the model API (``load_model``, ``Model``) and ``__version__``."""

PLACED: dict[str, str] = {}
"""Top-level modules that belong to a layer though their file sits at the top (none now)."""

ONLY_IN = {"torch": ("training.td3",), "stable_baselines3": ("training.peer",), "libsumo": ("sumo.",), "traci": ("sumo.",), "sumo": ("sumo.",)}
"""Third-party modules that only these modules (a prefix ending in ``.`` names a subpackage) may import."""


UNCOMMENTED_OK: set[str] = set()
"""Modules whose imports inside functions are not yet hoisted or explained: the SUMO plugin's control loop, under
rework of its own (the layer and cycle rules hold for them all the same)."""


def module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(mod: str) -> str:
    """The layer of a module named relative to the package (``""``: a command at the top)."""
    if mod in PLACED:
        return PLACED[mod]
    head = mod.split(".")[0]
    return head if head in LAYERS else ""


def imports(path: Path, package_name: str, mod: str, modules: set[str]):
    """``(lineno, target, in_function, commented)`` for each import in ``path``: ``target`` relative to the package
    for the package's own modules, else the top-level name prefixed with ``"!"``."""
    source = path.read_text()
    lines = source.splitlines()
    tree = ast.parse(source)
    inner = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                full = ".".join([package_name, *[b for b in base if b], *([node.module] if node.module else [])])
            else:
                full = node.module
            names = []
            for a in node.names:  # ``from pkg import module`` imports the module
                sub = f"{full}.{a.name}"
                rel = sub[len(package_name) + 1:] if sub.startswith(package_name + ".") else None
                names.append(sub if rel in modules else full)
        else:
            continue
        text = "\n".join(lines[node.lineno - 2: node.end_lineno])
        commented = "#" in text.split("\n", 1)[-1] or lines[node.lineno - 2].strip().startswith("#")
        for name in names:
            if name == package_name or name.startswith(package_name + "."):
                rel = name[len(package_name) + 1:]
                while rel and rel not in modules:
                    rel = rel.rpartition(".")[0]
                target = rel
            else:
                target = "!" + name.split(".")[0]
            yield node.lineno, target, id(node) in inner, commented


def check(package: Path) -> list[str]:
    """Every violation of the rule in ``package`` (a directory holding ``__init__.py``), as messages."""
    name = package.name
    files = {module_name(p, package): p for p in sorted(package.rglob("*.py"))}
    modules = set(files)
    problems, graph = [], {m: set() for m in modules}
    for mod, path in files.items():
        where = f"{name}.{mod}" if mod else name
        src_layer = layer_of(mod) if mod else None
        for lineno, target, in_function, commented in imports(path, name, mod, modules):
            if in_function and not commented and mod not in UNCOMMENTED_OK:
                problems.append(f"{where}:{lineno}: import inside a function without a comment saying why")
            if target.startswith("!"):
                third = target[1:]
                if third in ONLY_IN and not any(mod == p or (p.endswith(".") and mod.startswith(p))
                                                for p in ONLY_IN[third]):
                    problems.append(f"{where}:{lineno}: imports {third}, which only {ONLY_IN[third]} may")
                continue
            if target == mod:
                continue
            graph[mod].add(target)
            if src_layer is None:  # the package's __init__: the model API
                if target and LAYERS[layer_of(target)] > ROOT_RANK:
                    problems.append(f"{where}:{lineno}: the package root imports {name}.{target} above the model")
                continue
            dst_rank = ROOT_RANK if target == "" else LAYERS[layer_of(target)]
            dst_layer = "" if target == "" else layer_of(target)
            src_rank = LAYERS[src_layer]
            same_subpackage = src_layer == dst_layer and src_layer != "" and target != ""
            if not (same_subpackage or dst_rank < src_rank):
                problems.append(f"{where}:{lineno}: {src_layer or 'command'} layer imports "
                                f"{name}.{target or '(root)'} of the {dst_layer or ('model API' if not target else 'command')} layer")
    problems += [f"import cycle: {' -> '.join(f'{name}.{m}' if m else name for m in c)}" for c in cycles(graph)]
    return problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each as one cycle through it."""
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(_closed_path(graph, set(comp)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _closed_path(graph: dict[str, set[str]], comp: set[str]) -> list[str]:
    """One import cycle through the first module of a strongly connected component (breadth first)."""
    start = min(comp)
    prev, queue = {}, [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(graph.get(v, ())):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                return [start, *reversed(path[:-1]), start] if len(path) > 1 else [start, v, start]
            if w in comp and w not in prev:
                prev[w] = v
                queue.append(w)
    return sorted(comp)


def test_package_keeps_its_layers():
    problems = check(PACKAGE)
    assert not problems, "\n".join(problems)


def test_every_layer_exists():
    assert {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()} >= {k for k in LAYERS if k}


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in {"__init__.py": "", **{f"{k}/__init__.py": "" for k in LAYERS if k}, **files}.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_checker_accepts_a_clean_package(tmp_path):
    pkg = _package(tmp_path, {"core/a.py": "import numpy\n", "model/m.py": "from pkg.core.a import x\n",
                              "eval/e.py": "from pkg.model import m\nfrom pkg.core import a\n",
                              "run.py": "from pkg.sweep import s\n", "sweep/s.py": "import pkg.sumo.r\n",
                              "sumo/r.py": "import libsumo\n", "training/td3.py": "import torch\n"})
    assert check(pkg) == []


@pytest.mark.parametrize(
    "files, expected",
    [
        ({"core/a.py": "from pkg.model import m\n", "model/m.py": ""}, "core layer imports pkg.model.m of the model layer"),
        ({"eval/e.py": "def f():\n    from pkg.training import t  # lazily\n", "training/t.py": ""},
         "eval layer imports pkg.training.t"),
        ({"core/a.py": "from pkg.util import u\n", "util/u.py": ""}, "core layer imports pkg.util.u"),
        ({"model/m.py": "import pkg.run\n", "run.py": ""}, "model layer imports pkg.run of the command layer"),
        ({"check.py": "from pkg import run\n", "run.py": ""}, "command layer imports pkg.run"),
        ({"eval/a.py": "from pkg.eval import b\n", "eval/b.py": "def f():\n    from pkg.eval.a import x  # late\n"},
         "import cycle: pkg.eval.a -> pkg.eval.b -> pkg.eval.a"),
        ({"eval/e.py": "import torch\n"}, "imports torch, which only"),
        ({"model/m.py": "def f():\n    import libsumo  # why\n"}, "imports libsumo, which only"),
        ({"model/m.py": "def f():\n    import json\n"}, "import inside a function without a comment"),
    ],
)
def test_checker_catches(tmp_path, files, expected):
    problems = check(_package(tmp_path, files))
    assert any(expected in p for p in problems), problems
