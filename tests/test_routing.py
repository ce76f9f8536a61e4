"""Route tables within a memory budget: dense for small maps, per-goal fields in an LRU cache for large ones.

Both kinds give the same distances and routes, so the simulation's results do not
depend on which one a map gets; a map too large for the budget is refused up
front with one line that says how to raise it.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from warehouse_marl.core import RouteBudgetError, RouteTable, routing
from warehouse_marl.core.scenarios import example_scenario_ids, get_scenario, maps_dir, scenario_ids
from warehouse_marl.policies import ShortestTravelDistance

ROOT = Path(__file__).resolve().parent.parent


def sparse_table(wmap, fields: int = 12) -> RouteTable:
    """A table of ``wmap`` in the on-demand mode, with room for ``fields`` fields."""
    table = RouteTable(wmap, memory_budget=fields * wmap.num_cells * routing.FIELD_BYTES_PER_CELL)
    assert not table.dense and table.target_dist is None
    return table


@pytest.mark.parametrize("name", ["S1A2", "S2A4"])
def test_on_demand_fields_give_the_dense_tables_distances_and_routes(name):
    wmap = get_scenario(name).load_map()
    dense, sparse = RouteTable(wmap), sparse_table(wmap)
    assert dense.dense
    rng = np.random.default_rng(0)
    targets = np.concatenate([wmap.shelf_cells, wmap.dock_cells])
    goals = targets[rng.integers(len(targets), size=60)]
    sources = wmap.start_cells[rng.integers(len(wmap.start_cells), size=60)]
    np.testing.assert_array_equal(dense.distances(goals, sources), sparse.distances(goals, sources))
    np.testing.assert_array_equal(dense.distances(goals, int(sources[0])), sparse.distances(goals, int(sources[0])))
    for src, goal in zip(sources.tolist(), goals.tolist()):
        assert dense.route(src, goal) == sparse.route(src, goal)
    # The cache never holds more than its budget.
    assert len(sparse._lru) * sparse._field_bytes <= sparse.memory_budget
    assert not any(f.flags.writeable for f in sparse._dist.values())


@pytest.mark.parametrize("name", ["S1A2", "S2A4"])
def test_simulation_on_demand_fields_is_identical(name):
    """Metrics and every event agree whichever kind of table the simulation uses."""
    scenario = get_scenario(name)
    wmap = scenario.load_map()
    for seed in range(3):
        a, b = scenario.simulation(seed), scenario.simulation(seed)
        b.route_table = sparse_table(wmap)  # before any route is taken (a new simulation waits at its first request)
        ma, mb = a.run(ShortestTravelDistance()), b.run(ShortestTravelDistance())
        assert a.events == b.events and ma.summary() == mb.summary()
        assert ma.delivery_times.tolist() == mb.delivery_times.tolist()
        fa, fb = scenario.simulation(seed), scenario.simulation(seed)
        fb.route_table = sparse_table(wmap, fields=9)
        assert fa.run_std().summary() == fb.run_std().summary()


def test_too_large_map_is_refused_up_front_in_one_line():
    wmap = get_scenario("S2A4").load_map()
    start = time.perf_counter()
    with pytest.raises(RouteBudgetError) as info:
        RouteTable(wmap, memory_budget=100_000)
    assert time.perf_counter() - start < 0.5  # no BFS was run
    message = str(info.value)
    assert "\n" not in message
    for part in ("'S2'", "110x110", "12,100 cells", "0.7 MB", "budget of 0.1 MB", "WAREHOUSE_MARL_ROUTE_MEMORY"):
        assert part in message


@pytest.mark.parametrize("text, expected", [("2G", 2 << 30), ("512M", 512 << 20), ("64k", 64 << 10),
                                            ("1000", 1000), ("1.5G", 3 << 29)])
def test_budget_from_the_environment(monkeypatch, text, expected):
    monkeypatch.setenv("WAREHOUSE_MARL_ROUTE_MEMORY", text)
    assert routing.memory_budget() == expected


def test_bad_budget_in_the_environment(monkeypatch):
    monkeypatch.setenv("WAREHOUSE_MARL_ROUTE_MEMORY", "lots")
    with pytest.raises(ValueError, match="WAREHOUSE_MARL_ROUTE_MEMORY must be bytes"):
        routing.memory_budget()


def test_w500_is_an_example_not_a_paper_scenario(tmp_path):
    assert example_scenario_ids() == ["W500A50-v0"] and "W500A50-v0" not in scenario_ids()
    scenario = get_scenario("W500A50")
    assert "not from the paper" in scenario.description
    assert scenario.config.num_amrs == 50 and scenario.config.num_tasks == 200
    wmap = scenario.load_map()
    assert wmap.shape == (500, 500) and len(wmap.shelf_cells) == 2000 and len(wmap.dock_cells) == 40
    assert "not from the paper" in wmap.header["source"]
    assert not RouteTable(wmap).dense  # its dense table (about 4 GB) is over the default budget
    # tools/make_maps.py regenerates every shipped map byte for byte.
    subprocess.run([sys.executable, str(ROOT / "tools" / "make_maps.py"), "--out", str(tmp_path)], check=True)
    for name in ("S1.txt", "S2.txt", "W500.txt"):
        assert hashlib.sha256((tmp_path / name).read_bytes()).digest() == \
            hashlib.sha256((maps_dir() / name).read_bytes()).digest(), name


def test_w500_simulation_dispatches_on_demand_fields():
    """W500A50 dispatches by STD on fields computed on demand (a whole replication: benchmarks/sim_scaling.py)."""
    sim = get_scenario("W500A50").simulation(1)
    table = sim.route_table
    for _ in range(5):
        request = sim.request
        task = ShortestTravelDistance()(request)
        assert request.distances_to_pickups().min() == table.distance(int(request.cells[request.amr]),
                                                                      int(sim.tasks.pickup_cells[task]))
        sim.dispatch(task)
    assert sim.assigned.tolist().count(-1) == 195 and len(table._lru) > 0
