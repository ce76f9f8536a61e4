"""The package's import graph, read from the source (AST), checked against its layers.

    python tools/depgraph.py            # the report: layers, edges, upward edges, cycles, string and deferred imports
    python tools/depgraph.py --check    # exit 1 on a problem (:func:`problems`; tests/test_layers.py checks the same)
    python tools/depgraph.py --doc docs/architecture.md   # write the layer diagram (tests/test_layers.py: up to date)

Every ``import`` and ``from ... import`` of a ``warehouse_marl`` module counts, at module level or inside a
function (an import deferred into a function still runs, so it cannot hide a cycle), under ``if TYPE_CHECKING``
too. ``from warehouse_marl.core import sim`` is an edge to ``warehouse_marl.core.sim`` when that is a module, else
to ``warehouse_marl.core``. A package's ``__init__`` importing its own modules is an edge like any other.

String imports count too, as edges from the module holding the string to the module it names: a string constant
that is a dotted ``warehouse_marl.`` module name or a ``"module:attribute"`` entry point (the root's ``_LAZY``
table, the policy registry's entry points, the Gymnasium and PettingZoo registrations' ``entry_point``), an
f-string built from such constants (``f"{_RULES}:RandomDispatch"``), and the values of a package's lazy-name table
(:data:`STRING_TABLES`: ``rl/__init__.py``'s ``_HOMES``, names relative to the package). A string that names no
module of the package, or an attribute its module does not define, is reported as dangling (``--check`` fails).
String imports are checked against the layers like any import; the cycles they close are listed apart, and allowed
only through a registry (:data:`REGISTRIES`), which names its entries by string so that an entry may use it.

The layers, lowest first: a module may import its own layer and the layers below it, never one above.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from collections import defaultdict
from pathlib import Path

PACKAGE = "warehouse_marl"

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("core", ("warehouse_marl._version", "warehouse_marl.core")),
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


STRING_TABLES = ("_LAZY", "_HOMES")
"""Module-level dicts whose values are module names, loaded on first use of a key (:pep:`562` ``__getattr__``):
``"warehouse_marl.x"`` absolute, any other value relative to the package holding the table."""

MODULE_STRING = re.compile(rf"{PACKAGE}(?:\.[A-Za-z_]\w*)+(?::[A-Za-z_]\w*)?")
"""A string constant that names a package module: ``warehouse_marl.a.b`` or the entry point ``warehouse_marl.a:attr``
(the bare ``"warehouse_marl"`` is a namespace or a caption, not a reference)."""

KINDS = ("import", "deferred", "string")
"""How a module reaches another: a module-level import, an import inside a function, a string import."""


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


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int, str]]:
    """``(imported module, line, kind)`` for every import of a package module in ``path``, string imports included.

    ``kind`` is ``"import"`` at module level, ``"deferred"`` for an import inside a function body and ``"string"``
    for a string import (:func:`string_references`, dangling ones left out).
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found = []

    def visit(node: ast.AST, deferred: bool) -> None:
        kind = "deferred" if deferred else "import"
        for child in ast.iter_child_nodes(node):
            inner = deferred or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == PACKAGE:
                        found.append((_resolve(alias.name, modules), child.lineno, kind))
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
                    found.append((target if target in modules else _resolve(base, modules), child.lineno, kind))
            visit(child, inner)

    visit(tree, False)
    found += [(target, line, "string") for _, target, line, problem in string_references(module, path, modules)
              if problem is None]
    return sorted(set(found), key=lambda e: (e[1], e[0], e[2]))


def _string_constants(tree: ast.Module, module: str) -> dict[str, str]:
    """The module-level ``NAME = "text"`` constants (and ``__name__``), for reading f-strings built from them."""
    known = {"__name__": module}
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else []
        value = getattr(node, "value", None)
        if isinstance(value, ast.Constant) and isinstance(value.value, str):
            known.update((t.id, value.value) for t in targets if isinstance(t, ast.Name))
    return known


def _string_value(node: ast.AST, known: dict[str, str]) -> str | None:
    """The text of a string constant, or of an f-string whose every field is a name in ``known``; else ``None``."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        parts = []
        for value in node.values:
            if isinstance(value, ast.Constant):
                parts.append(str(value.value))
            elif (isinstance(value, ast.FormattedValue) and isinstance(value.value, ast.Name)
                  and value.value.id in known and value.conversion == -1 and value.format_spec is None):
                parts.append(known[value.value.id])
            else:
                return None
        return "".join(parts)
    return None


def _table_values(node: ast.AST) -> list[ast.AST]:
    """The value nodes of a lazy-name table: a dict display, with ``**dict.fromkeys(names, value)`` unpacked."""
    if isinstance(node, ast.Dict):
        return [v for value in node.values for v in ([value] if not isinstance(value, (ast.Dict, ast.Call))
                                                     else _table_values(value))]
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "fromkeys"
            and len(node.args) == 2):
        return [node.args[1]]
    return [node]


def _defines(path: Path, attribute: str) -> bool:
    """Whether the module at ``path`` binds ``attribute`` at module level (or answers any name by ``__getattr__``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return attribute in names or "__getattr__" in names


def string_references(module: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, str, int, str | None]]:
    """``(text, module named, line, problem)`` for every string import in ``path``.

    A string import is a string constant (or an f-string of module-level constants) that matches
    :data:`MODULE_STRING`, or a value of a :data:`STRING_TABLES` dict. ``problem`` is ``None``, or why the string
    dangles: it names no module of the package, or an attribute that module does not define.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    known = _string_constants(tree, module)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: dict[tuple[str, int], str] = {}
    for node in ast.walk(tree):
        text = _string_value(node, known) if isinstance(node, (ast.Constant, ast.JoinedStr)) else None
        if text is not None and MODULE_STRING.fullmatch(text):
            found[(text, node.lineno)] = text
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else []
        if not any(isinstance(t, ast.Name) and t.id in STRING_TABLES for t in targets) or node.value is None:
            continue
        for value in _table_values(node.value):
            text = _string_value(value, known)
            if text is not None:
                absolute = text if text.split(".")[0] == PACKAGE else f"{package}.{text}"
                found[(text, value.lineno)] = absolute
    refs = []
    for (text, line), absolute in sorted(found.items(), key=lambda item: (item[0][1], item[0][0])):
        target, _, attribute = absolute.partition(":")
        if target not in modules:
            problem = f"no module {target}"
        elif attribute and not _defines(modules[target], attribute):
            problem = f"{target} defines no {attribute}"
        else:
            problem = None
        refs.append((text, target, line, problem))
    return refs


def dangling_strings(modules: dict[str, Path]) -> list[str]:
    """``"module, line: 'text': problem"`` for every string import that names nothing in the package."""
    return [f"{m}, line {line}: {text!r}: {problem}" for m, path in modules.items()
            for text, _, line, problem in string_references(m, path, modules) if problem is not None]


def build_graph(root: Path | None = None) -> tuple[dict[str, Path], dict[str, list[tuple[str, int, str]]]]:
    """The package's modules and, per module, its imports of other package modules (self-imports dropped).

    Each import is ``(module, line, kind)``, ``kind`` one of :data:`KINDS`; string imports are edges too.
    """
    modules = module_files(root or package_root())
    edges = {m: [e for e in imports_of(m, p, modules) if e[0] != m] for m, p in modules.items()}
    return modules, edges


def upward_edges(edges) -> list[str]:
    """``"a (layer) -> b (layer), line N"`` for every import of a higher layer than the importer's.

    A string import says so: ``", line N (string)"``.
    """
    rank = {name: i for i, (name, _) in enumerate(LAYERS)}
    bad = []
    for source, targets in edges.items():
        for target, line, kind in targets:
            if rank[layer_of(target)] > rank[layer_of(source)]:
                how = " (string)" if kind == "string" else ""
                bad.append(f"{source} ({layer_of(source)}) -> {target} ({layer_of(target)}), line {line}{how}")
    return bad


def cycles(edges, kinds: tuple[str, ...] = ("import", "deferred")) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan), each sorted.

    Args:
        edges: :func:`build_graph`'s second value.
        kinds: The kinds of edge followed (:data:`KINDS`). String imports are left out by default: the string is
            how a registry names its entries without importing them, so that an entry may use the registry
            (:func:`string_cycles` lists the cycles they close).
    """
    graph = {m: sorted({t for t, _, kind in targets if kind in kinds}) for m, targets in edges.items()}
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


REGISTRIES = ("warehouse_marl.envs.registration", "warehouse_marl.policies.registry")
"""The registries: each names its entries by string entry point, and an entry may import the registry back (the
rollout takes its base policy by name; the AEC env takes its id from the registration), a cycle by design."""


def string_cycles(edges) -> list[list[str]]:
    """The cycles that string imports close (each sorted): cycles of every kind of edge that no import makes alone."""
    plain = cycles(edges)
    return [c for c in cycles(edges, KINDS) if c not in plain]


def unregistered_string_cycles(edges) -> list[list[str]]:
    """The :func:`string_cycles` through no :data:`REGISTRIES` module: a string import hiding a real cycle."""
    return [c for c in string_cycles(edges) if not set(c) & set(REGISTRIES)]


def problems(modules, edges) -> list[str]:
    """What ``--check`` fails on: upward edges, import cycles, dangling strings, string cycles outside a registry."""
    return ([f"upward: {e}" for e in upward_edges(edges)]
            + [f"cycle: {' <-> '.join(c)}" for c in cycles(edges)]
            + [f"dangling string: {d}" for d in dangling_strings(modules)]
            + [f"string cycle outside a registry: {' <-> '.join(c)}" for c in unregistered_string_cycles(edges)])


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
    closed = string_cycles(edges)
    lines += ["", f"## Cycles closed by string imports: {len(closed)}", ""]
    lines += [f"- {' <-> '.join(c)}" + ("" if set(c) & set(REGISTRIES) else " (through no registry)") for c in closed]
    for kind, title in (("string", "String imports"), ("deferred", "Package imports inside functions")):
        chosen = sorted((s, t, line) for s, targets in edges.items() for t, line, k in targets if k == kind)
        lines += ["", f"## {title}: {len(chosen)}", ""] + [f"- {s} -> {t}, line {line}" for s, t, line in chosen]
    dangling = dangling_strings(modules)
    lines += ["", f"## Dangling string imports: {len(dangling)}", ""] + [f"- {d}" for d in dangling]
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
             "A module may import its own layer and the layers below it. String imports count as imports: the "
             "root's lazy names, the policy registry's entry points, the env registrations' entry points and "
             "`warehouse_marl.rl`'s lazy names. Lowest first:", ""]
    for name, _ in LAYERS:
        members = sorted(m for m in modules if layer_of(m) == name)
        lines.append(f"- **{name}**: {LAYER_ROLES[name]}. " + ", ".join(f"`{m}`" for m in members))
    kinds = defaultdict(set)
    for s, targets in edges.items():
        for t, _, kind in targets:
            if layer_of(s) != layer_of(t):
                kinds[(layer_of(s), layer_of(t))].add(kind)
    lines += ["", "Which layer imports which (a dotted arrow: by string imports only):", "", "```mermaid", "graph BT"]
    lines += [f"    {a} {'-.->' if kinds[(a, b)] == {'string'} else '-->'} {b}" for a, b in sorted(kinds)]
    lines += ["```", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """The command line (the module docstring); returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 on an upward edge, an import cycle, a dangling string import or a string cycle "
                        "through no registry")
    parser.add_argument("--doc", metavar="PATH", help="write the layer diagram (docs/architecture.md) to PATH")
    args = parser.parse_args(argv)
    modules, edges = build_graph()
    if args.doc:
        Path(args.doc).write_text(doc_text(modules, edges))
        return 0
    if not args.check:
        sys.stdout.write(report(modules, edges))
        return 0
    found = problems(modules, edges)
    for problem in found:
        print(problem)
    print(f"{len(modules)} modules, {sum(map(len, edges.values()))} imports: "
          + ("layers one-way, no cycle" if not found else f"{len(found)} problem(s)"))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
