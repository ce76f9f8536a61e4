"""The package's layers stay one-way: core <- render <- envs <- rl <- policies <- evaluation <- cli.

``tools/depgraph.py`` reads every module's imports from the source (module level and inside functions alike, and
the string imports: lazy-name tables and entry points); these tests fail on an import of a higher layer, an import
cycle or a string that names no module, and check what importing the core loads.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("gymnasium", "pettingzoo", "torch", "matplotlib", "pygame", "stable_baselines3", "sb3_contrib")


def _depgraph():
    spec = importlib.util.spec_from_file_location("depgraph", ROOT / "tools" / "depgraph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_upward_import_and_no_cycle():
    depgraph = _depgraph()
    modules, edges = depgraph.build_graph()
    assert len(modules) > 30  # the whole package was read
    assert depgraph.upward_edges(edges) == []
    assert depgraph.cycles(edges) == []
    assert depgraph.dangling_strings(modules) == []
    assert depgraph.unregistered_string_cycles(edges) == []
    assert depgraph.problems(modules, edges) == []  # what `python tools/depgraph.py --check` fails on


def _string_imports_at_runtime() -> list[tuple[str, str]]:
    """``(holder, named module)`` for every string import the running package holds, read from its objects."""
    import warehouse_marl
    import warehouse_marl.rl
    from warehouse_marl.envs import registration
    from warehouse_marl.policies import registry

    found = [("warehouse_marl", module) for module in warehouse_marl._LAZY.values()]
    found += [("warehouse_marl.rl", f"warehouse_marl.rl.{home}") for home in warehouse_marl.rl._HOMES.values()]
    found += [("warehouse_marl.policies.registry", entry.partition(":")[0])
              for entry, _ in registry._REGISTRY.values() if isinstance(entry, str)]
    found += [("warehouse_marl.envs.registration", value.partition(":")[0])
              for name, value in vars(registration).items() if name.endswith("ENTRY_POINT")]
    return sorted(set(found))


def test_string_imports_are_edges():
    depgraph = _depgraph()
    modules, edges = depgraph.build_graph()
    expected = _string_imports_at_runtime()
    assert len(expected) > 15
    for holder, named in expected:
        assert named in modules, f"{holder} names {named}, which is not a module"
        assert (named, "string") in {(t, kind) for t, _, kind in edges[holder]}, f"{holder} -> {named} not read"
    for cycle in depgraph.string_cycles(edges):  # a registry names its entries and an entry may use it
        assert set(cycle) & set(depgraph.REGISTRIES), cycle


def test_every_module_has_a_layer():
    depgraph = _depgraph()
    modules, _ = depgraph.build_graph()
    for module in modules:
        depgraph.layer_of(module)  # raises for a module outside every layer


def test_the_checker_sees_an_upward_edge_and_a_cycle(tmp_path):
    depgraph = _depgraph()
    pkg = tmp_path / "warehouse_marl"
    (pkg / "core").mkdir(parents=True)
    (pkg / "envs").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "__init__.py").write_text("")
    (pkg / "envs" / "__init__.py").write_text("")
    (pkg / "core" / "a.py").write_text("def f():\n    from warehouse_marl.envs import b  # deferred: still counts\n")
    (pkg / "envs" / "b.py").write_text("from warehouse_marl.core import a\n")
    modules, edges = depgraph.build_graph(pkg)
    assert depgraph.upward_edges(edges) == [
        "warehouse_marl.core.a (core) -> warehouse_marl.envs.b (envs), line 2"
    ]
    assert depgraph.cycles(edges) == [["warehouse_marl.core.a", "warehouse_marl.envs.b"]]


def test_the_checker_sees_string_imports(tmp_path):
    depgraph = _depgraph()
    pkg = tmp_path / "warehouse_marl"
    for layer in ("core", "envs", "policies"):
        (pkg / layer).mkdir(parents=True)
        (pkg / layer / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text('_LAZY = {"f": "warehouse_marl.policies.p"}\n')
    (pkg / "core" / "a.py").write_text('_BASE = "warehouse_marl.envs"\nENTRY = f"{_BASE}.b:make"\n'
                                       'GONE = "warehouse_marl.envs.missing:make"\n')
    (pkg / "envs" / "b.py").write_text("def make():\n    pass\n")
    (pkg / "policies" / "__init__.py").write_text('_HOMES = {**dict.fromkeys(("f", "g"), "p"), "h": "q"}\n')
    (pkg / "policies" / "p.py").write_text('WRONG = "warehouse_marl.envs.b:nothing"\n')
    modules, edges = depgraph.build_graph(pkg)
    assert ("warehouse_marl.policies.p", 1, "string") in edges["warehouse_marl"]
    assert ("warehouse_marl.policies.p", 1, "string") in edges["warehouse_marl.policies"]
    assert depgraph.upward_edges(edges) == [  # the f-string of a constant, and the constant itself
        "warehouse_marl.core.a (core) -> warehouse_marl.envs (envs), line 1 (string)",
        "warehouse_marl.core.a (core) -> warehouse_marl.envs.b (envs), line 2 (string)",
    ]
    assert depgraph.dangling_strings(modules) == [
        "warehouse_marl.core.a, line 3: 'warehouse_marl.envs.missing:make': no module warehouse_marl.envs.missing",
        "warehouse_marl.policies, line 1: 'q': no module warehouse_marl.policies.q",
        "warehouse_marl.policies.p, line 1: 'warehouse_marl.envs.b:nothing': warehouse_marl.envs.b defines no nothing",
    ]


def _loaded_after(statement: str) -> tuple[list[str], list[str]]:
    code = (
        f"import sys\n{statement}\n"
        "print(','.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
        "print(','.join(sorted(m for m in sys.modules if m.startswith('warehouse_marl'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    return out[0].split(","), out[1].split(",")


def test_importing_the_core_loads_numpy_alone():
    top, own = _loaded_after("import warehouse_marl.core")
    assert not set(HEAVY) & set(top), sorted(set(HEAVY) & set(top))
    assert all(m == "warehouse_marl" or m.startswith(("warehouse_marl.core", "warehouse_marl._version")) for m in own), own


@pytest.mark.parametrize("statement", ["import warehouse_marl", "from warehouse_marl import get_scenario, make_policy"])
def test_the_root_loads_its_layers_on_first_use(statement):
    top, _ = _loaded_after(statement)
    assert not set(HEAVY) & set(top), sorted(set(HEAVY) & set(top))


def test_the_planner_dispatches_without_gymnasium():
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'pettingzoo', 'gymnasium', 'pygame', 'torch', 'matplotlib'}:
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
from warehouse_marl import get_scenario, make_policy
print(get_scenario('S2A3').run(make_policy('planner-traffic'), 1).delivered)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "20"


def test_the_architecture_doc_is_up_to_date():
    depgraph = _depgraph()
    modules, edges = depgraph.build_graph()
    expected = depgraph.doc_text(modules, edges)
    assert (ROOT / "docs" / "architecture.md").read_text() == expected, (
        "docs/architecture.md is stale: run python tools/depgraph.py --doc docs/architecture.md"
    )
