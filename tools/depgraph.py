"""The package's import graph, read from the source (AST), checked against its layers.

    python tools/depgraph.py            # the report: layers, package edges, upward edges, cycles, deferred imports
    python tools/depgraph.py --check    # exit 1 on an upward edge or a cycle (tests/test_layers.py runs this check)
    python tools/depgraph.py --doc docs/architecture.md   # write the layer diagram (tests/test_layers.py: up to date)

Every ``import`` and ``from ... import`` of a ``warehouse_marl`` module counts, at module level or inside a
function (an import deferred into a function still runs, so it cannot hide a cycle), under ``if TYPE_CHECKING``
too. ``from warehouse_marl.core import sim`` is an edge to ``warehouse_marl.core.sim`` when that is a module, else
to ``warehouse_marl.core``. A package's ``__init__`` importing its own modules is an edge like any other.

The layers, lowest first: a module may import its own layer and the layers below it, never one above.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

PACKAGE = "warehouse_marl"

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("core", ("warehouse_marl._version", "warehouse_marl.core", "warehouse_marl.scenarios")),
    ("render", ("warehouse_marl.render",)),
    ("envs", ("warehouse_marl.envs",)),
    ("rl", ("warehouse_marl.rl",)),
    ("policies", ("warehouse_marl.policies",)),
    ("evaluation", ("warehouse_marl.evaluation",)),
    ("cli", ("warehouse_marl.cli", "warehouse_marl.__main__")),
    ("facade", ("warehouse_marl",)),
)
"""Each layer and the module prefixes in it (the longest matching prefix decides); ``facade`` is the root
``__init__``, which re-exports the public names."""


def package_root() -> Path:
    """The ``warehouse_marl`` folder next to this script's repository root."""
    return Path(__file__).resolve().parent.parent / PACKAGE


def module_files(root: Path) -> dict[str, Path]:
    """``{dotted module name: file}`` for every ``.py`` file of the package."""
    modules = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def layer_of(module: str) -> str:
    """The layer of a dotted module name (the longest prefix in :data:`LAYERS`)."""
    best, best_len = None, -1
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = name, len(prefix)
    if best is None:
        raise ValueError(f"module {module} is in no layer of tools/depgraph.py LAYERS")
    return best


def _resolve(name: str, modules: dict[str, Path]) -> str:
    """The module an imported dotted name refers to: itself if it is a module, else its longest module prefix."""
    while name not in modules:
        name = name.rpartition(".")[0]
    return name


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """``(imported module, line, deferred)`` for every import of a package module in ``path``.

    ``deferred`` is True for an import inside a function body.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found = []

    def visit(node: ast.AST, deferred: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = deferred or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == PACKAGE:
                        found.append((_resolve(alias.name, modules), child.lineno, deferred))
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:  # relative: from the module's package, up level - 1
                    anchor = module.split(".") if is_package else module.split(".")[:-1]
                    anchor = anchor[: len(anchor) - (child.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                if base.split(".")[0] != PACKAGE:
                    continue
                for alias in child.names:
                    target = f"{base}.{alias.name}"
                    found.append((target if target in modules else _resolve(base, modules), child.lineno, deferred))
            visit(child, inner)

    visit(tree, False)
    return sorted(set(found), key=lambda e: (e[1], e[0]))


def build_graph(root: Path | None = None) -> tuple[dict[str, Path], dict[str, list[tuple[str, int, bool]]]]:
    """The package's modules and, per module, its imports of other package modules (self-imports dropped)."""
    modules = module_files(root or package_root())
    edges = {m: [e for e in imports_of(m, p, modules) if e[0] != m] for m, p in modules.items()}
    return modules, edges


def upward_edges(edges) -> list[str]:
    """``"a -> b (file line)"`` for every import of a higher layer than the importer's."""
    rank = {name: i for i, (name, _) in enumerate(LAYERS)}
    bad = []
    for source, targets in edges.items():
        for target, line, _ in targets:
            if rank[layer_of(target)] > rank[layer_of(source)]:
                bad.append(f"{source} ({layer_of(source)}) -> {target} ({layer_of(target)}), line {line}")
    return bad


def cycles(edges) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan), each sorted."""
    graph = {m: sorted({t for t, _, _ in targets}) for m, targets in edges.items()}
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = [0]

    def strongconnect(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in graph:
        if v not in index:
            strongconnect(v)
    return sorted(found)


def report(modules, edges) -> str:
    """The markdown report (module docstring)."""
    lines = ["# Import graph of warehouse_marl", "", "Generated by `python tools/depgraph.py`.", ""]
    lines += ["## Layers (lowest first)", "", "| layer | modules | lines |", "|---|---:|---:|"]
    counts = defaultdict(lambda: [0, 0])
    for m, path in modules.items():
        counts[layer_of(m)][0] += 1
        counts[layer_of(m)][1] += len(path.read_text().splitlines())
    for name, _ in LAYERS:
        lines.append(f"| {name} | {counts[name][0]} | {counts[name][1]} |")
    pairs = defaultdict(int)
    for source, targets in edges.items():
        for target, _, _ in targets:
            a, b = layer_of(source), layer_of(target)
            if a != b:
                pairs[(a, b)] += 1
    lines += ["", "## Imports between layers", "", "```mermaid", "graph BT"]
    lines += [f"    {a} -->|{n}| {b}" for (a, b), n in sorted(pairs.items())]
    lines += ["```"]
    up = upward_edges(edges)
    lines += ["", f"## Upward edges: {len(up)}", ""] + [f"- {e}" for e in up]
    found = cycles(edges)
    lines += ["", f"## Cycles: {len(found)}", ""] + [f"- {' <-> '.join(c)}" for c in found]
    deferred = [(s, t, line) for s, targets in edges.items() for t, line, d in targets if d]
    lines += ["", f"## Package imports inside functions: {len(deferred)}", ""]
    lines += [f"- {s} -> {t}, line {line}" for s, t, line in sorted(deferred)]
    return "\n".join(lines) + "\n"


LAYER_ROLES = {
    "core": "numpy only: maps, routes, the simulation, the STD rule, scenarios, seeds, exact plans and bounds, "
            "the dispatching-agent episode and its experts",
    "render": "frames as numpy arrays; the pygame window and video files load their libraries lazily",
    "envs": "thin adapters: the PettingZoo AEC env and the Gymnasium dispatching-agent env, their observation "
            "encoders and the registration of every id",
    "rl": "the paper's QR-DQN (dueling, double Q, prioritized replay) and its training",
    "policies": "the dispatchers (STD, random, the paper's DQN, planner, rollout, plan) and their registry",
    "evaluation": "seeded replications, statistics, bounds, the leaderboard and the submission harness",
    "cli": "the `warehouse-marl` command",
    "facade": "the root `warehouse_marl` module: the public names, each loaded on first use",
}
"""What each layer holds, for the generated doc."""


def doc_text(modules, edges) -> str:
    """``docs/architecture.md``: the layers, their modules and which layer imports which (no counts)."""
    lines = ["# Architecture: one-way layers", "",
             "Generated by `python tools/depgraph.py --doc docs/architecture.md` from the source; "
             "`tests/test_layers.py` fails when it is out of date, on an import of a higher layer, or on an "
             "import cycle.", "",
             "A module may import its own layer and the layers below it. Lowest first:", ""]
    for name, _ in LAYERS:
        members = sorted(m for m in modules if layer_of(m) == name)
        lines.append(f"- **{name}**: {LAYER_ROLES[name]}. " + ", ".join(f"`{m}`" for m in members))
    pairs = sorted({(layer_of(s), layer_of(t)) for s, targets in edges.items() for t, _, _ in targets
                    if layer_of(s) != layer_of(t)})
    lines += ["", "Which layer imports which:", "", "```mermaid", "graph BT"]
    lines += [f"    {a} --> {b}" for a, b in pairs]
    lines += ["```", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 on an upward edge or an import cycle")
    parser.add_argument("--doc", metavar="PATH", help="write the layer diagram (docs/architecture.md) to PATH")
    args = parser.parse_args(argv)
    modules, edges = build_graph()
    if args.doc:
        Path(args.doc).write_text(doc_text(modules, edges))
        return 0
    if not args.check:
        sys.stdout.write(report(modules, edges))
        return 0
    problems = [f"upward: {e}" for e in upward_edges(edges)] + [f"cycle: {' <-> '.join(c)}" for c in cycles(edges)]
    for problem in problems:
        print(problem)
    print(f"{len(modules)} modules, {sum(map(len, edges.values()))} imports: "
          + ("layers one-way, no cycle" if not problems else f"{len(problems)} problem(s)"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
