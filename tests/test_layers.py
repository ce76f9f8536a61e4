"""The package's layers stay one-way: core <- render <- envs <- rl <- policies <- evaluation <- cli.

``tools/depgraph.py`` reads every module's imports from the source (module level and inside functions alike);
these tests fail on an import of a higher layer or an import cycle, and check what importing the core loads.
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
