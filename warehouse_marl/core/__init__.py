"""The simulator core: maps, routes, the discrete-time warehouse simulation and the rules around it.

Depends on numpy alone; the environments, policies, training, evaluation and CLI are layers on top
(``tools/depgraph.py`` draws them; ``tests/test_layers.py`` keeps them one-way). Here:

* :mod:`.config`: the simulation's rules (:class:`SimConfig`, :class:`TrafficRules`, lifelong task streams
  :class:`TaskStream` and incidents :class:`Disruption`) and the dispatching-agent view's (:class:`DispatchRules`,
  :data:`PAPER_DISPATCH`);
* :mod:`.grid`, :mod:`.routing`: maps and shortest routes; :mod:`.types`: states, decisions, task sets, metrics;
  :mod:`.request`: what a policy sees and the STD rule (:func:`std_task`); :mod:`.streams`: a replication's random
  streams, tasks, arrivals, incidents and starts; :mod:`.trace`: order logs as task streams; :mod:`.measures`: the
  lifelong measures;
* the engines behind one interface (:mod:`.replication`): :mod:`.sim` (the Python reference: the event loop, with
  :mod:`.contacts`) and :mod:`.compiled` (numba, through :mod:`.kernel` and :mod:`.std_kernel`);
* :mod:`.mission`: exact plans and lower bounds;
* :mod:`.scenarios`: the scenario registry; :mod:`.seeds`: the published seed sets and the training range;
* :mod:`.dispatch_state`, :mod:`.dispatch_episode`, :mod:`.experts`: the paper's dispatching-agent episode as
  plain numpy, with its experts (the Gymnasium env in ``warehouse_marl.envs.dispatch`` drives it).
"""

from warehouse_marl.core.config import (
    PAPER_DISPATCH,
    TRAINING_NEAR_PENALTY,
    Disruption,
    DispatchRules,
    SimConfig,
    TaskStream,
    TrafficRules,
)
from warehouse_marl.core.forks import fork_count
from warehouse_marl.core.grid import DOCK, FLOOR, GLYPHS, OBSTACLE, SHELF, MapError, WarehouseMap, load_map, parse_map
from warehouse_marl.core.kernel import jit_enabled
from warehouse_marl.core.measures import LifelongMeasures, primary_measure
from warehouse_marl.core.mission import Mission, Solution, makespan_of, mission_at, work_bound
from warehouse_marl.core.mission_solver import solve
from warehouse_marl.core.replication import Replication, open_replication
from warehouse_marl.core.request import DispatchRequest, std_task
from warehouse_marl.core.routing import RouteBudgetError, RouteTable, bfs_fields, route_table
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.streams import draw_starts, generate_tasks, replication_streams
from warehouse_marl.core.types import MAX_WAYPOINTS, AmrState, Decision, InvalidDecision, Metrics, TaskKind, TaskSet

__all__ = [
    "DOCK", "FLOOR", "GLYPHS", "MAX_WAYPOINTS", "OBSTACLE", "PAPER_DISPATCH", "SHELF", "TRAINING_NEAR_PENALTY",
    "AmrState", "Decision", "DispatchRequest", "DispatchRules", "Disruption", "InvalidDecision", "LifelongMeasures",
    "MapError", "Metrics", "Mission", "Replication", "RouteBudgetError", "RouteTable",
    "SimConfig", "Simulation", "Solution", "TaskKind", "TaskSet", "TaskStream", "TrafficRules", "WarehouseMap",
    "bfs_fields", "draw_starts", "fork_count", "generate_tasks", "jit_enabled", "load_map", "makespan_of",
    "mission_at", "open_replication", "parse_map", "primary_measure", "replication_streams", "route_table", "solve", "std_task",
    "work_bound",
]
