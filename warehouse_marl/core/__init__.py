"""The simulator core: maps, routes, the discrete-time warehouse simulation and the rules around it.

Depends on numpy alone; the environments, policies, training, evaluation and CLI are layers on top
(``tools/depgraph.py`` draws them; ``tests/test_layers.py`` keeps them one-way). Here:

* :mod:`.config`: the simulation's rules (:class:`SimConfig`, :class:`TrafficRules`) and the dispatching-agent
  view's (:class:`DispatchRules`, :data:`PAPER_DISPATCH`);
* :mod:`.grid`, :mod:`.routing`: maps and shortest routes; :mod:`.sim`: the simulation, its requests and the
  STD rule (:func:`std_task`); :mod:`.mission`: exact plans and lower bounds;
* :mod:`.scenarios`: the scenario registry; :mod:`.seeds`: the published seed sets and the training range;
* :mod:`.dispatch_state`, :mod:`.dispatch_episode`, :mod:`.experts`: the paper's dispatching-agent episode as
  plain numpy, with its experts (the Gymnasium env in ``warehouse_marl.envs.dispatch`` drives it).
"""

from warehouse_marl.core.config import PAPER_DISPATCH, TRAINING_NEAR_PENALTY, DispatchRules, SimConfig, TrafficRules
from warehouse_marl.core.grid import DOCK, FLOOR, GLYPHS, OBSTACLE, SHELF, MapError, WarehouseMap, load_map, parse_map
from warehouse_marl.core.mission import Mission, Solution, makespan_of, mission_at, solve, work_bound
from warehouse_marl.core.routing import RouteBudgetError, RouteTable, bfs_fields
from warehouse_marl.core.sim import (
    AmrState,
    Decision,
    DispatchRequest,
    InvalidDecision,
    Metrics,
    Simulation,
    TaskKind,
    TaskSet,
    draw_starts,
    fork_count,
    generate_tasks,
    replication_streams,
    route_table,
    std_task,
)

__all__ = [
    "DOCK", "FLOOR", "GLYPHS", "OBSTACLE", "PAPER_DISPATCH", "SHELF", "TRAINING_NEAR_PENALTY",
    "AmrState", "Decision", "DispatchRequest", "DispatchRules", "InvalidDecision", "MapError", "Metrics", "Mission",
    "RouteBudgetError", "RouteTable",
    "SimConfig", "Simulation", "Solution", "TaskKind", "TaskSet", "TrafficRules", "WarehouseMap",
    "bfs_fields", "draw_starts", "fork_count", "generate_tasks", "load_map", "makespan_of",
    "mission_at", "parse_map", "replication_streams", "route_table", "solve", "std_task", "work_bound",
]
